"""The gym bridge's `keys` backend against real processes: `catchds physics --clock
realtime` (the robot's keys at 50 Hz wall clock) and `catchds gym --backend keys` driving
it. Episodes end with the physics service's `sim/events`, steps follow the robot's clock
(20 ms of its time per step, more when the agent falls behind it), bad input is refused
while the env goes on, and the batch step (embedded only) is refused with a typed
error."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import catchds
from catchds import _client
from catchds.testing import GymServer, find_binary, free_port, repo_root


@pytest.fixture(scope="module")
def physics() -> Iterator[str]:
    """A `catchds physics --clock realtime` on a loopback port; yields its endpoint."""
    root = repo_root()
    port = free_port()
    log = open(root / "target" / "tmp" / f"physics-{port}.log", "wb")  # noqa: SIM115
    proc = subprocess.Popen(
        [str(find_binary()), "physics", "--clock", "realtime", "--auto-reset=-1",
         "--zenoh-config", str(root / "deploy" / "peer-loopback.json5"), "--listen", f"tcp/127.0.0.1:{port}"],
        cwd=root, stdout=log, stderr=subprocess.STDOUT,
    )
    try:
        try:
            proc.wait(0.5)
            raise RuntimeError(f"catchds physics exited with {proc.returncode}; see {log.name}")
        except subprocess.TimeoutExpired:
            pass  # still running, as it should
        yield f"tcp/127.0.0.1:{port}"
        assert proc.poll() is None, f"catchds physics stopped; see {log.name}"
    finally:
        proc.terminate()
        proc.wait(10)
        log.close()


@pytest.fixture(scope="module")
def server(physics: str) -> Iterator[GymServer]:
    with GymServer(envs=1, args=["--backend", "keys", "--connect", physics], ready_timeout=120) as s:
        yield s
        assert s.proc is not None and s.proc.poll() is None, s.log()[-3000:]


def test_the_keys_backend_runs_episodes_on_the_realtime_physics(server: GymServer) -> None:
    env = catchds.CatchEnv(connect=server.endpoint, env_id="0", expert=True)
    assert env.server_spec["backend"] == "keys"
    outcomes = []
    for seed in (1, 2):
        obs, info = env.reset(seed=seed)
        assert obs in env.observation_space and info["seed"] == seed
        t_prev = info["time_s"]
        done = False
        n = 0
        dts = []
        while not done:
            obs, r, term, trunc, info = env.step(info["expert_action"])
            assert obs in env.observation_space and np.isfinite(r)
            dts.append(info["time_s"] - t_prev)
            t_prev = info["time_s"]
            n += 1
            done = term or trunc
            assert n < 200
        # A step takes the robot's next 20 ms period, never the same one twice. The robot's
        # clock does not wait for the agent: a step sent after the next state already came
        # gets the newest (40 ms on a loaded host), so most steps, not all, are one period.
        assert min(dts) > 0.015, dts
        one_period = sum(abs(dt - 0.02) < 0.005 for dt in dts)
        assert one_period >= 0.8 * len(dts), dts
        outcomes.append(info.get("outcome", "truncated"))
    assert all(o in ("caught", "missed") for o in outcomes), outcomes
    with pytest.raises(catchds.WrongModeError, match="ended"):
        env.step(np.zeros(16, np.float32))
    env.reset(seed=3)
    with pytest.raises(catchds.InvalidActionError):
        _client.client(server.endpoint).query(
            _client.key_step("0"), _client.pack({"version": 1, "client": env.client_id, "action": [0.0] * 5}), 5.0
        )
    with pytest.raises(catchds.WrongModeError, match="batch"):
        _client.client(server.endpoint).query(
            _client.KEY_BATCH, _client.pack({"version": 1, "client": env.client_id, "items": []}), 5.0
        )
    obs, r, term, trunc, info = env.step(np.zeros(16, np.float32))
    assert info["steps"] == 1
    env.close()


def test_a_reset_the_physics_service_refuses_raises_its_own_error_kind(physics: str, tmp_path: Path) -> None:
    # A scene only the gym knows: the physics service refuses the reset as
    # `unknown_scenario`, and the keys backend passes that on as it was said, and leaves
    # the env free.
    scene = tmp_path / "only_the_gym_knows.toml"
    scene.write_text('[scene]\nkind = "throw"\n')
    args = ["--backend", "keys", "--connect", physics, "--scenario", str(scene)]
    with GymServer(envs=1, args=args, ready_timeout=120) as s:
        env = catchds.CatchEnv(connect=s.endpoint, env_id="0", client_id=101)
        with pytest.raises(catchds.UnknownScenarioError, match="only_the_gym_knows"):
            env.reset(seed=1)
        # The refused reset claimed nothing: another client resets the env at once.
        other = catchds.CatchEnv(connect=s.endpoint, env_id="0", scenario="throw", client_id=102)
        obs, info = other.reset(seed=2)
        assert obs in other.observation_space and info["scenario"] == "throw"
        other.close()
        env.close()
        assert s.proc is not None and s.proc.poll() is None, s.log()[-3000:]
