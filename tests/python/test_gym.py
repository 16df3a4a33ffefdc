"""The gym bridge from Python against a real `catchds gym` process: gymnasium's
env checker, seeded determinism, typed errors for bad input while the server keeps
serving, the spec's bounds over 10,000 random steps, two clients at once, the idle reclaim
of a vanished client's env, and the expert's catch rate against `catchds demo`.

The server binary is target/debug/catchds (built by `cargo test` in `make test`), else
target/release/catchds, or $CATCHDS_BIN (see catchds.testing)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import catchds
from catchds import _client
from catchds.testing import GymServer, find_binary, free_port, repo_root

IDLE_TIMEOUT_S = 2.0


@pytest.fixture(scope="module")
def server() -> Iterator[GymServer]:
    with GymServer(envs=16, args=["--idle-timeout", str(IDLE_TIMEOUT_S), "--seed", "0"]) as s:
        yield s
        assert s.proc is not None and s.proc.poll() is None, "the server died during the tests:\n" + s.log()[-3000:]


def make(server: GymServer, env_id: str, **kw: object) -> catchds.CatchEnv:
    return catchds.CatchEnv(connect=server.endpoint, env_id=env_id, **kw)  # type: ignore[arg-type]


def actions(n: int, dim: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, dim)).astype(np.float32)


def trajectory(env: catchds.CatchEnv, seed: int, acts: np.ndarray) -> list[tuple[np.ndarray, float, bool, bool]]:
    obs, _ = env.reset(seed=seed)
    out = [(obs, 0.0, False, False)]
    for a in acts:
        obs, r, term, trunc, _ = env.step(a)
        out.append((obs, float(r), term, trunc))
        if term or trunc:
            break
    return out


def test_check_env_passes_with_no_warnings(server: GymServer) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(catchds.ENV_ID, connect=server.endpoint, env_id="0", render_mode="ansi")
        check_env(env.unwrapped)
        env.reset(seed=3)
        text = env.render()
        env.close()
    ours = [str(w.message) for w in caught]
    assert ours == [], ours
    assert isinstance(text, str) and "seed 3" in text


def test_steps_work_after_a_first_reset_that_failed(server: GymServer) -> None:
    """Regression: gymnasium's passive checker marks the first reset checked before it runs,
    so after a failed first reset every step raised its TypeError; catchds registers its
    own checker (catchds.CheckedEnv)."""
    env = gym.make(catchds.ENV_ID, connect=server.endpoint, env_id="13")
    chain = []
    e = env
    while isinstance(e, gym.Wrapper):
        chain.append(type(e))
        e = e.env
    assert catchds.CheckedEnv in chain and gym.wrappers.PassiveEnvChecker not in chain, chain
    with pytest.raises(catchds.BadSeedError):
        env.reset(seed=-1)
    obs, _ = env.reset(seed=2)
    assert env.observation_space.contains(obs)
    for _ in range(5):
        obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
    assert env.observation_space.contains(obs)
    env.close()


def test_seeded_resets_repeat_the_episode_and_other_seeds_do_not(server: GymServer) -> None:
    env = make(server, "1")
    acts = actions(60, 16, 0)
    a = trajectory(env, 7, acts)
    b = trajectory(env, 7, acts)
    c = trajectory(env, 8, acts)
    env.close()
    assert len(a) == len(b) > 20
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]
    # The ball is seen by then, and another seed throws it elsewhere.
    assert a[20][0][35] == 1.0 or a[20][0][36] < 1.0
    assert not np.array_equal(a[20][0], c[20][0])


def test_bad_inputs_raise_the_documented_errors_and_the_server_keeps_serving(server: GymServer) -> None:
    env = make(server, "2")
    other = make(server, "3", client_id=12345)
    env.reset(seed=1)
    other.reset(seed=1)
    c = env._client
    # Client-side checks.
    with pytest.raises(catchds.InvalidActionError, match="shape"):
        env.step(np.zeros(7, np.float32))
    bad = np.zeros(16, np.float32)
    bad[5] = np.nan
    with pytest.raises(catchds.InvalidActionError, match="finite"):
        env.step(bad)
    with pytest.raises(catchds.BadSeedError):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="action_mode"):
        make(server, "2", action_mode="fly")
    # The same mistakes sent raw reach the server, which answers typed errors.
    raw = lambda key, msg: c.query(key, _client.pack(msg), 5.0)  # noqa: E731
    step_key = _client.key_step("2")
    with pytest.raises(catchds.InvalidActionError, match="16 entries, got 7"):
        raw(step_key, {"version": 1, "client": env.client_id, "action": [0.0] * 7})
    with pytest.raises(catchds.InvalidActionError, match="not finite"):
        raw(step_key, {"version": 1, "client": env.client_id, "action": [0.0] * 15 + [float("inf")]})
    with pytest.raises(catchds.BadRequestError, match="seed"):
        raw(
            _client.key_reset("2"),
            {
                "version": 1,
                "client": env.client_id,
                "params": {"seed": -5, "scenario": None, "action_mode": "joint", "expert": False},
                "release": False,
            },
        )
    with pytest.raises(catchds.BadRequestError, match="protocol version"):
        raw(step_key, {"version": 99, "client": env.client_id, "action": [0.0] * 16})
    with pytest.raises(catchds.BadRequestError):
        c.query(step_key, b"\xc1 not msgpack", 5.0)
    with pytest.raises(catchds.UnknownScenarioError, match="throw"):
        env.reset(options={"scenario": "moon"})
    with pytest.raises(catchds.EnvInUseError, match="another client"):
        raw(step_key, {"version": 1, "client": 999, "action": [0.0] * 16})
    fresh = make(server, "4")
    with pytest.raises(catchds.WrongModeError, match="reset"):
        fresh.step(np.zeros(16, np.float32))
    with pytest.raises(catchds.UnknownEnvError, match="no env '99'"):
        make(server, "99", timeout=1.0)
    with pytest.raises(catchds.UnknownEnvError):
        c.query(_client.key_step("99"), _client.pack({"version": 1}), 2.0)
    # Nothing of that changed the episode: both envs step on from where they were.
    obs, _, _, _, info = env.step(np.zeros(16, np.float32))
    assert info["steps"] == 1
    obs2, _, _, _, info2 = other.step(np.zeros(16, np.float32))
    assert info2["steps"] == 1
    np.testing.assert_array_equal(obs, obs2)
    assert env.spec_query()["status"]["refused"] >= 7
    for e in (env, other, fresh):
        e.close()


def test_an_absent_server_and_a_silent_one_are_clear_errors() -> None:
    t0 = time.monotonic()
    with pytest.raises(catchds.ServerNotFoundError, match="catchds gym"):
        catchds.CatchEnv(connect=f"tcp/127.0.0.1:{free_port()}", timeout=2.0)
    assert time.monotonic() - t0 < 10
    # A queryable that never answers: the client gives up after its timeout.
    import zenoh

    port = free_port()
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    silent = zenoh.open(cfg)
    held: list[object] = []
    q = silent.declare_queryable("catchds/gym/7/step", lambda query: held.append(query))
    try:
        c = _client.Client(f"tcp/127.0.0.1:{port}")
        time.sleep(0.3)
        with pytest.raises(catchds.QueryTimeoutError, match="no reply within"):
            c.query("catchds/gym/7/step", b"", 0.5)
        c.close()
    finally:
        held.clear()
        q.undeclare()
        silent.close()


def test_the_spec_bounds_hold_for_10000_random_steps(server: GymServer) -> None:
    spec = None
    for mode, env_id, n in (("joint", "5", 7000), ("task", "6", 3000)):
        env = make(server, env_id, action_mode=mode)
        spec = env.server_spec
        space = env.observation_space
        assert space.shape == (38,) and space.dtype == np.float32
        assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
        env.action_space.seed(1)
        obs, _ = env.reset(seed=100)
        lo, hi = space.low, space.high
        episodes, detected, ends = 1, 0, set()
        for k in range(n):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            assert obs.dtype == np.float32 and obs in space, (k, obs[(obs < lo) | (obs > hi)])
            assert np.isfinite(r)
            detected += int(obs[35])
            if term or trunc:
                ends.add(info.get("outcome", "truncated"))
                obs, _ = env.reset()
                assert obs in space
                episodes += 1
        env.close()
        assert episodes > 10 and detected > 100, (episodes, detected)
        assert "missed" in ends
    assert spec is not None
    assert spec["max_episode_steps"] == 150  # throw: 3 s of 20 ms steps
    assert [a["mode"] for a in spec["actions"]] == ["joint", "task", "residual"]
    assert "d_prev - d" in spec["reward"]["doc"]


def test_two_clients_at_once_do_not_disturb_each_other(server: GymServer) -> None:
    acts = actions(80, 16, 4)
    solo = make(server, "7")
    ref = trajectory(solo, 21, acts)
    solo.close()
    results: dict[str, list[tuple[np.ndarray, float, bool, bool]]] = {}
    errors: list[BaseException] = []

    def worker(env_id: str, client_id: int) -> None:
        try:
            env = make(server, env_id, client_id=client_id)
            results[env_id] = trajectory(env, 21, acts)
            env.close()
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=worker, args=(e, 1000 + i)) for i, e in enumerate(["8", "9"])]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors
    for env_id in ("8", "9"):
        got = results[env_id]
        assert len(got) == len(ref)
        for x, y in zip(got, ref):
            np.testing.assert_array_equal(x[0], y[0])
            assert x[1:] == y[1:]
    holder = make(server, "10", client_id=1)
    holder.reset(seed=1)
    intruder = make(server, "10", client_id=2)
    with pytest.raises(catchds.EnvInUseError):
        intruder.reset(seed=1)
    holder.step(np.zeros(16, np.float32))
    holder.close()
    intruder.reset(seed=1)  # free once the holder closed it
    intruder.close()


CHILD = """
import os, sys, numpy as np, catchds
env = catchds.CatchEnv(connect=sys.argv[1], env_id="11")
env.reset(seed=5)
for _ in range(5):
    env.step(np.zeros(16, np.float32))
print("stepping", flush=True)
os._exit(0)  # vanish: no close(), no release
"""


def test_a_vanished_clients_env_is_reclaimed_after_the_idle_timeout(server: GymServer) -> None:
    out = subprocess.run([sys.executable, "-c", CHILD, server.endpoint], capture_output=True, timeout=120)
    assert b"stepping" in out.stdout, out.stderr.decode()
    env = make(server, "11")
    status = env.spec_query()["status"]
    assert status["claimed"] is True
    with pytest.raises(catchds.EnvInUseError, match=f"after {IDLE_TIMEOUT_S:g} s"):
        env.reset(seed=1)
    deadline = time.monotonic() + 10 * IDLE_TIMEOUT_S
    while env.spec_query()["status"]["claimed"] and time.monotonic() < deadline:
        time.sleep(0.1)
    status = env.spec_query()["status"]
    assert status["claimed"] is False and status["reclaimed"] >= 1, status
    obs, info = env.reset(seed=1)
    assert info["steps"] == 0
    env.close()


def test_action_modes_and_the_expert(server: GymServer) -> None:
    for mode, dim in (("joint", 16), ("task", 7), ("residual", 16)):
        env = make(server, "12", action_mode=mode, expert=True)
        assert env.action_space.shape == (dim,)
        obs, info = env.reset(seed=2)
        assert info["expert_action"].shape == (dim,)
        for _ in range(30):
            obs, r, term, trunc, info = env.step(info["expert_action"])
            assert obs in env.observation_space
            assert info["expert_action"].shape == (dim,) and info["expert_command"].shape == (16,)
            assert np.all(np.abs(info["expert_action"]) <= 1.0)
        if mode == "residual":
            assert not np.any(info["expert_action"])
        env.close()


def test_the_expert_through_the_gym_catches_at_the_rate_of_catchds_demo(server: GymServer, tmp_path) -> None:
    trials, seed = 10, 1
    demo = subprocess.run(
        [str(find_binary()), "demo", "--scenario", "throw", "--trials", str(trials), "--seed", str(seed),
         "--json", "--out", str(tmp_path)],
        cwd=repo_root(),
        capture_output=True,
        timeout=1200,
    )
    assert demo.returncode == 0, demo.stderr.decode()[-2000:]
    summary = json.loads(demo.stdout)["scenarios"]["throw"]
    with open(tmp_path / "trials.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    demo_attempted = {int(r["seed"]) for r in rows if r["attempted"] == "true"}
    sys.path.insert(0, str(repo_root() / "bridge" / "python" / "examples"))
    from expert_catch_rate import run

    got = run(server.endpoint, trials, seed, "throw", "13", "joint")
    assert got["episodes"] == trials
    gym_attempted = {e["seed"] for e in got["per_episode"] if e["attempted"]}
    # Same seeds, same catcher, same physics: it tries the same throws ...
    assert gym_attempted == demo_attempted, (gym_attempted, demo_attempted)
    assert 0 < len(gym_attempted) < trials
    # ... and catches as many within noise (demo's own count varies from run to run by a
    # trial or two: its commands cross Zenoh).
    assert abs(got["outcomes"].get("caught", 0) - summary["caught"]) <= 2, (got, summary)
