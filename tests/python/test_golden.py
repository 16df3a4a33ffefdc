"""The Python client against the gym protocol's golden vectors (``schemas/golden/*.hex``,
written and checked by ``schemas/tests/gym_golden.rs``): the requests it builds are those
bytes exactly, and the replies in them decode to what the Rust side encoded."""

from __future__ import annotations

from catchds import _client
from catchds.testing import repo_root

GOLDEN = repo_root() / "schemas" / "golden"


def golden(name: str) -> bytes:
    return bytes.fromhex((GOLDEN / f"{name}.hex").read_text().strip())


def test_requests_are_the_golden_bytes() -> None:
    params = _client.reset_params(3, "throw", "task", True)
    assert _client.pack(_client.reset_message(7, params)) == golden("gym_reset")
    nothing = _client.reset_params(None, None, "joint", False)
    assert _client.pack(_client.reset_message(7, nothing, release=True)) == golden("gym_reset_release")
    step = _client.step_message(7, [0.5, -0.25, 0.0, 1.0, -1.0, 0.125, 0.75])
    assert _client.pack(step) == golden("gym_step")
    items = [
        {"env": "0", "action": [0.5] * 16, "reset": None},
        {"env": "1", "action": None, "reset": _client.reset_params(11, None, "joint", False)},
    ]
    assert _client.pack(_client.batch_message(9, items)) == golden("batch_step")


def test_replies_decode_from_the_golden_bytes() -> None:
    t = _client.unpack(golden("transition"))
    assert t["version"] == _client.PROTOCOL_VERSION
    assert (t["env"], t["episode"], t["obs"]) == ("0", 2, [0.0, 0.5, -1.25, 2.0])
    assert (t["reward"], t["terminated"], t["truncated"]) == (-0.5, False, True)
    assert t["info"]["scenario"] == "throw" and t["info"]["steps"] == 12
    assert t["info"]["outcome"] is None and t["info"]["reward_approach"] == -0.5
    assert t["timing"] == {"physics_us": 250.0, "env_us": 300.0, "server_us": 350.0}
    assert _client.unpack(golden("released")) == {"version": _client.PROTOCOL_VERSION, "env": "0", "episodes": 4}
    # What the client sends decodes back to what it built.
    assert _client.unpack(golden("gym_step"))["action"] == [0.5, -0.25, 0.0, 1.0, -1.0, 0.125, 0.75]


def test_a_reply_that_is_no_transition_is_a_protocol_error() -> None:
    import numpy as np
    import pytest
    from gymnasium import spaces

    from catchds import CatchEnv, ProtocolError

    env = CatchEnv.__new__(CatchEnv)  # no server: only the reply's parsing is tried
    env.env_id = "1"
    env.observation_space = spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32)
    good = _client.unpack(golden("transition"))
    obs, reward, terminated, truncated, info = env._transition(good)
    assert obs.dtype == np.float32 and reward == -0.5 and truncated and not terminated
    assert info["steps"] == 12
    for forged in ({"version": 1}, {**good, "obs": "x"}, {**good, "obs": [0.0] * 3}, [1, 2], None):
        with pytest.raises(ProtocolError):
            env._transition(forged)


def test_bad_client_side_arguments_raise_the_package_s_exceptions() -> None:
    import pytest

    from catchds import InvalidArgumentError
    from catchds.env import check_seed

    for bad in ("*", "**", "a/b", "", "x" * 65, "é"):
        with pytest.raises(InvalidArgumentError):
            _client.check_env_id(bad)
    assert _client.check_env_id(3) == "3"
    assert issubclass(InvalidArgumentError, ValueError)
    import numpy as np

    check_seed(np.uint64(2**64 - 1))  # a numpy seed is a seed
