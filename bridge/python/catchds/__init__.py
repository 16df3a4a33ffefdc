"""catchds: the gymnasium env of catchds (an iCub learns to catch a ball). The envs run in
this process (the Rust envs, through the native module ``catchds._native``), or on a
``catchds gym`` server on this machine or another, over Zenoh.

Importing the package registers ``catchds/ICubCatch-v0`` with gymnasium::

    import gymnasium as gym
    import catchds

    env = gym.make("catchds/ICubCatch-v0")                                # in this process
    vec = gym.make_vec("catchds/ICubCatch-v0", num_envs=8, vectorization_mode="vector_entry_point")
    remote = gym.make("catchds/ICubCatch-v0", connect="tcp/127.0.0.1:7447")  # a server
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from ._client import PROTOCOL_VERSION, Client, InProcess, client
from ._native import __version__
from .env import ACTION_MODES, CatchEnv, CheckedEnv
from .errors import (
    BadRequestError,
    BadSeedError,
    CatchdsError,
    EnvInUseError,
    InvalidActionError,
    InvalidArgumentError,
    ProtocolError,
    QueryTimeoutError,
    ServerFaultError,
    ServerLostError,
    ServerNotFoundError,
    ServiceError,
    UnknownEnvError,
    UnknownScenarioError,
    WrongModeError,
)
from .vector import CatchVectorEnv

ENV_ID = "catchds/ICubCatch-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        # gymnasium's passive checker, fixed for a first reset that fails (env.CheckedEnv).
        entry_point="catchds.env:make_checked",
        disable_env_checker=True,
        vector_entry_point="catchds.vector:CatchVectorEnv",
        nondeterministic=False,
    )

__all__ = [
    "ACTION_MODES",
    "ENV_ID",
    "PROTOCOL_VERSION",
    "BadRequestError",
    "BadSeedError",
    "CatchEnv",
    "CheckedEnv",
    "CatchVectorEnv",
    "CatchdsError",
    "Client",
    "InProcess",
    "EnvInUseError",
    "InvalidActionError",
    "InvalidArgumentError",
    "ProtocolError",
    "QueryTimeoutError",
    "ServerFaultError",
    "ServerLostError",
    "ServerNotFoundError",
    "ServiceError",
    "UnknownEnvError",
    "UnknownScenarioError",
    "WrongModeError",
    "__version__",
    "client",
]
