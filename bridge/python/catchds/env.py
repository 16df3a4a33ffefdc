"""``CatchEnv``: one env of a ``catchds gym`` server as a ``gymnasium.Env``."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _client
from .errors import BadSeedError, InvalidActionError, InvalidArgumentError, ProtocolError, service_error

#: The action modes (see ``bridge/src/spec.rs``).
ACTION_MODES = ("joint", "task", "residual")


def check_seed(seed: Any) -> None:
    """Raises :class:`BadSeedError` unless ``seed`` is ``None`` or an int in [0, 2**64)."""
    if seed is None:
        return
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**64:
        raise BadSeedError(f"seed {seed!r}: give None or an integer in [0, 2**64)")


def check_action(action: Any, shape: tuple[int, ...], mode: str) -> np.ndarray:
    """The action as float64, or :class:`InvalidActionError` for a wrong shape or NaN/inf."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidActionError(f"the action is not numeric: {e}") from e
    if a.shape != shape:
        raise InvalidActionError(
            f"action of shape {a.shape}; the `{mode}` action mode takes shape {shape}"
        )
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.argwhere(bad)[0].tolist()
        raise InvalidActionError(
            f"action{idx} is {a[tuple(idx)]}: every entry must be a finite number in [-1, 1]"
        )
    return a


def box(spec: dict[str, Any]) -> spaces.Box:
    """A gymnasium ``Box`` from a server ``BoxSpec``."""
    dtype = np.dtype(spec["dtype"])
    return spaces.Box(
        low=np.asarray(spec["low"], dtype=dtype),
        high=np.asarray(spec["high"], dtype=dtype),
        dtype=dtype,
    )


def action_box(spec: dict[str, Any], mode: str) -> spaces.Box:
    """The action space of ``mode`` from a server ``GymSpec``."""
    for a in spec["actions"]:
        if a["mode"] == mode:
            return box(a["space"])
    raise ValueError(f"the server has no action mode {mode!r}")


def info_of(raw: dict[str, Any]) -> dict[str, Any]:
    """The gymnasium ``info`` dict of a server ``GymInfo`` (expert arrays as float32)."""
    info = dict(raw)
    for k in ("expert_action", "expert_command"):
        v = info.get(k)
        if v is None:
            info.pop(k, None)
        else:
            info[k] = np.asarray(v, dtype=np.float32 if k == "expert_action" else np.float64)
    for k in ("outcome", "reason", "expert_phase"):
        if info.get(k) is None:
            info.pop(k, None)
    return info


class CatchEnv(gym.Env[np.ndarray, np.ndarray]):
    """The iCub catching a ball: in this process (the default), or served by ``catchds gym``
    on any machine, over Zenoh (with ``connect`` or ``zenoh_config``). Both give the same
    spaces, observations, rewards and infos for the same seeds and actions.

    One step is one 20 ms control period of the server's physics (20 physics steps at
    1 kHz). Observation: 16 joint positions and 16 velocities, the latest ball observation,
    a detected flag and its age, and the episode time (float32, bounds from the server).
    Reward: shaped approach + catch bonus − effort (``server_spec["reward"]["doc"]``).
    ``terminated`` when the ball is caught or missed, ``truncated`` at the scenario's time
    limit.

    Args:
        connect: Zenoh endpoint(s) of the server, e.g. ``"tcp/127.0.0.1:7447"``; with
            neither this nor ``zenoh_config`` the env runs in this process.
        zenoh_config: A zenoh json5 configuration file (``connect`` adds to it).
        env_id: Which env of the server (``"0"`` .. ``"N-1"``; in-process: ``"0"``).
        action_mode: ``"joint"``, ``"task"`` or ``"residual"``.
        render_mode: ``None`` or ``"ansi"`` (a one-line text status).
        scenario: Scenario of the resets (``throw``, ``slope``, ``wire``); ``None`` keeps the
            server's.
        expert: Put the catcher's action for the next step in ``info["expert_action"]``.
        timeout: Seconds to wait for the server and for each reply.
        client_id: The id the server knows this client by (default: one per process).
        models: In-process only: a model directory (as ``catchds gym --models``) whose
            catcher is the env's expert (``expert=True``, the ``residual`` mode).
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 50}

    def __init__(
        self,
        connect: str | Sequence[str] | None = None,
        zenoh_config: str | os.PathLike[str] | None = None,
        env_id: str | int = "0",
        action_mode: str = "joint",
        render_mode: str | None = None,
        scenario: str | None = None,
        expert: bool = False,
        timeout: float = 10.0,
        client_id: int | None = None,
        models: str | os.PathLike[str] | None = None,
    ) -> None:
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode {action_mode!r}: use one of {', '.join(ACTION_MODES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: use None or 'ansi'")
        self.env_id = _client.check_env_id(env_id)
        self.action_mode = action_mode
        self.render_mode = render_mode
        self.scenario = scenario
        self.expert = bool(expert)
        self.timeout = float(timeout)
        self.client_id = _client.PROCESS_CLIENT_ID if client_id is None else int(client_id)
        if not 0 <= self.client_id < 2**64:
            raise InvalidArgumentError(f"client_id {client_id!r}: give an integer in [0, 2**64)")
        self._client = _client.transport(connect, zenoh_config, envs=1, scenario=scenario, models=models)
        if isinstance(self._client, _client.InProcess) and scenario is not None:
            self.scenario = self._client.scenario  # a file's scenario goes by its name
        self._client.wait_for_env(self.env_id, self.timeout)
        self.server_spec: dict[str, Any] = self.spec_query()
        self.observation_space = box(self.server_spec["observation"])
        self.action_space = action_box(self.server_spec, action_mode)
        #: Server-side timing of the last reply: ``physics_us``, ``env_us``, ``server_us``.
        self.last_timing: dict[str, float] = {}
        self._last: tuple[np.ndarray, dict[str, Any]] | None = None
        self._closed = False
        self._k_reset = _client.key_reset(self.env_id)
        self._k_step = _client.key_step(self.env_id)
        # In this process a step skips the request and reply a server's would need: the
        # native host writes the observation into a new array (the same values, bit for bit).
        host = self._client.host if isinstance(self._client, _client.InProcess) else None
        self._host = host if hasattr(host, "step_into") else None  # else a module built before it

    def spec_query(self) -> dict[str, Any]:
        """The server's ``GymSpec`` of this env (spaces, reward, limits, live status)."""
        return self._client.query(_client.key_spec(self.env_id), None, self.timeout)

    def _params(self, seed: int, options: dict[str, Any] | None) -> dict[str, Any]:
        opts = dict(options or {})
        scenario = opts.pop("scenario", self.scenario)
        expert = bool(opts.pop("expert", self.expert))
        if opts:
            raise InvalidArgumentError(f"unknown reset options {sorted(opts)}: use `scenario`, `expert`")
        return _client.reset_params(seed, scenario, self.action_mode, expert)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode. ``reset(seed=s)`` runs the server's episode with seed ``s`` (the
        same episode as ``catchds demo --seed s``); without a seed the server seed is drawn
        from ``self.np_random``. Options: ``scenario``, ``expert``."""
        check_seed(seed)
        # gymnasium's seeding takes Python ints only (a numpy integer is a valid seed here).
        seed = None if seed is None else int(seed)
        super().reset(seed=seed)
        server_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**63))
        msg = _client.reset_message(self.client_id, self._params(server_seed, options))
        t = self._client.query(self._k_reset, _client.pack(msg), self.timeout)
        obs, _, _, _, info = self._transition(t)
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """One 20 ms control period with ``action`` (entries outside [-1, 1] are clipped)."""
        a = check_action(action, self.action_space.shape, self.action_mode)
        if self._host is not None:
            return self._step_in_process(a)
        msg = _client.step_message(self.client_id, a.tolist())
        t = self._client.query(self._k_step, _client.pack(msg), self.timeout)
        return self._transition(t)

    def _step_in_process(self, a: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """:meth:`step` in this process: the transition :meth:`_transition` makes of a
        server's reply, with no reply to decode."""
        if not a.flags.aligned:
            a = a.copy()
        # A new array each step, not a buffer kept by the env: as cheap as the copy it
        # replaces, and two threads stepping this env at once each get their own.
        obs = np.empty(self.observation_space.shape, dtype=np.float32)
        ok, r = self._host.step_into(self.env_id, self.client_id, a, obs)
        if not ok:
            err = _client.unpack(r)
            raise service_error(str(err["kind"]), str(err["message"]))
        reward, terminated, truncated, info, timing = r
        self.last_timing = timing
        self._last = (obs.copy(), dict(info))
        return obs, reward, terminated, truncated, info

    def _transition(self, t: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """A ``Transition`` reply as gymnasium's tuple, or :class:`ProtocolError` for a reply
        that is not one (forged, or from another server)."""
        try:
            obs = np.asarray(t["obs"], dtype=np.float32)
            if obs.shape != self.observation_space.shape:
                raise ValueError(f"obs of shape {obs.shape}, expected {self.observation_space.shape}")
            info = info_of(t["info"])
            out = (obs, float(t["reward"]), bool(t["terminated"]), bool(t["truncated"]), info)
            timing = dict(t["timing"])
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise ProtocolError(f"env {self.env_id}: not a Transition reply ({type(e).__name__}: {e})") from e
        self.last_timing = timing
        self._last = (obs.copy(), dict(info))
        return out

    def render(self) -> str | None:
        """``ansi``: a one-line status (time, ball, distance, outcome)."""
        if self.render_mode != "ansi":
            return None
        if self._last is None:
            return f"catchds env {self.env_id}: not reset"
        obs, info = self._last
        ball = "ball not seen yet" if obs[36] >= self.observation_space.high[36] else (
            f"ball ({obs[32]:+.2f}, {obs[33]:+.2f}, {obs[34]:+.2f}) m, {obs[36] * 1000:.0f} ms old"
        )
        end = info.get("outcome") or ("truncated" if info.get("reason") else "running")
        return (
            f"catchds env {self.env_id} [{info.get('scenario')} seed {info.get('seed')}] "
            f"t={info.get('time_s', 0.0):.2f} s  {ball}  palm-ball {info.get('distance_m', 0.0):.2f} m  {end}\n"
        )

    def close(self) -> None:
        """Gives the env back to the server (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._client.release(self.env_id, self.client_id, min(self.timeout, 2.0))
        super().close()


class CheckedEnv(gym.wrappers.PassiveEnvChecker):
    """gymnasium's passive env checker around a :class:`CatchEnv`, as ``gym.make`` puts one,
    except that a first ``reset`` that raises (a bad seed, an env another client holds)
    leaves the checker waiting for the first reset that succeeds. gymnasium's own marks the
    reset checked before it runs, and after a failed first reset every ``step`` raised
    ``TypeError: cannot unpack non-iterable NoneType``. ``gym.make("catchds/ICubCatch-v0")``
    uses this one in place of gymnasium's (the id is registered with
    ``disable_env_checker=True``)."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        first = not self.checked_reset
        try:
            return super().reset(seed=seed, options=options)
        except BaseException:
            if first:
                self.checked_reset = False
            raise


def make_checked(**kwargs: Any) -> CheckedEnv:
    """The entry point of ``catchds/ICubCatch-v0``: a :class:`CatchEnv` in a :class:`CheckedEnv`."""
    return CheckedEnv(CatchEnv(**kwargs))


# gym.make reads the entry point's metadata for the render modes.
make_checked.metadata = CatchEnv.metadata  # type: ignore[attr-defined]
