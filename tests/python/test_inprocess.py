"""The env in this process (the native module ``catchds._native``) against a real
``catchds gym`` server: the same spec, and the same observations, rewards, flags and infos
bit for bit for the same seeds and actions, single and vector, expert included; gymnasium's
checker with no warnings; typed errors; and ``import catchds`` without the binary."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import warnings
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import catchds
from catchds import _client
from catchds.testing import GymServer, repo_root

MODELS = str(repo_root() / "target" / "models")


@pytest.fixture(scope="module")
def server() -> Iterator[GymServer]:
    # The server trains target/models if they are missing: the in-process expert loads them.
    with GymServer(envs=4, args=["--seed", "0"]) as s:
        yield s


def episode_log(env: Any, seed: int, scenario: str, acts: np.ndarray, expert: bool = False) -> list[Any]:
    """Every transition of one episode (and the next reset), exactly as the env gave it."""
    obs, info = env.reset(seed=seed, options={"scenario": scenario, "expert": expert})
    log: list[Any] = [(obs.tobytes(), info)]
    for a in acts:
        if expert:
            a = info["expert_action"]
        obs, r, term, trunc, info = env.step(a)
        log.append((obs.tobytes(), r, term, trunc, info))  # as given: types compared too
        if term or trunc:
            break
    return log


def same_info(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        if type(a[k]) is not type(b[k]):
            return False
        if isinstance(a[k], np.ndarray):
            if a[k].dtype != b[k].dtype or a[k].tobytes() != b[k].tobytes():
                return False
        elif a[k] != b[k]:
            return False
    return True


def same_log(a: list[Any], b: list[Any]) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if len(x) != len(y) or not same_info(x[-1], y[-1]) or x[:-1] != y[:-1]:
            return False
        if [type(v) for v in x[:-1]] != [type(v) for v in y[:-1]]:
            return False
    return True


def test_neither_connect_nor_config_is_the_env_in_this_process(server: GymServer) -> None:
    local = gym.make(catchds.ENV_ID)
    remote = gym.make(catchds.ENV_ID, connect=server.endpoint, env_id="1")
    assert isinstance(local.unwrapped._client, _client.InProcess)
    assert isinstance(remote.unwrapped._client, _client.Client)
    a, b = local.unwrapped.server_spec, remote.unwrapped.server_spec
    for k in ("observation", "actions", "reward", "control_dt_s", "scenarios", "max_episode_steps"):
        assert a[k] == b[k], k
    assert local.observation_space == remote.observation_space
    assert local.action_space == remote.action_space
    local.close()
    remote.close()


def test_the_same_seeds_and_actions_give_the_same_transitions_bit_for_bit(server: GymServer) -> None:
    local = catchds.CatchEnv()
    remote = catchds.CatchEnv(connect=server.endpoint, env_id="0")
    rng = np.random.default_rng(5)
    compared = 0
    for scenario in ("throw", "slope", "wire"):
        for seed in (1, 2, 9):
            acts = rng.uniform(-1, 1, size=(120, 16)).astype(np.float32)
            want = episode_log(remote, seed, scenario, acts)
            got = episode_log(local, seed, scenario, acts)
            assert same_log(got, want), f"{scenario} seed {seed}: the in-process episode differs"
            compared += len(got)
    assert compared > 9 * 20
    local.close()
    remote.close()


def test_the_expert_is_the_servers_too(server: GymServer) -> None:
    local = catchds.CatchEnv(models=MODELS)
    remote = catchds.CatchEnv(connect=server.endpoint, env_id="2")
    none = np.zeros((400, 16), np.float32)
    want = episode_log(remote, 4, "throw", none, expert=True)
    got = episode_log(local, 4, "throw", none, expert=True)
    assert "expert_action" in got[0][-1]
    assert same_log(got, want)
    local.close()
    remote.close()


def test_the_vector_env_in_this_process_steps_as_its_single_envs() -> None:
    # The batch, spread over two threads, against one in-process env per seed.
    n = 4
    vec = gym.make_vec(catchds.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", threads=2)
    assert isinstance(vec.unwrapped, catchds.CatchVectorEnv)
    assert isinstance(vec.unwrapped._client, _client.InProcess)
    singles = [catchds.CatchEnv() for _ in range(n)]
    obs, _ = vec.reset(seed=[10 + i for i in range(n)])
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=10 + i)
        assert o.tobytes() == obs[i].tobytes()
    acts = np.random.default_rng(2).uniform(-1, 1, size=(60, n, 16)).astype(np.float32)
    live = set(range(n))  # an env that ended autoresets from a drawn seed: compared no further
    compared = 0
    for a in acts:
        obs, rew, term, trunc, _ = vec.step(a)
        for i in sorted(live):
            o, r, te, tr, _ = singles[i].step(a[i])
            assert o.tobytes() == obs[i].tobytes(), f"env {i}"
            assert (r, te, tr) == (rew[i], term[i], trunc[i]), f"env {i}"
            compared += 1
            if te or tr:
                live.discard(i)
    assert compared >= n * 20
    vec.close()
    for e in singles:
        e.close()


def same_infos(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert list(a) == list(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.dtype == y.dtype and x.shape == y.shape, k
        if x.dtype == object:
            assert x.tolist() == y.tolist(), k
        else:
            assert x.tobytes() == y.tobytes(), k


def test_the_in_process_vector_env_writes_what_a_servers_batch_replies_bit_for_bit(server: GymServer) -> None:
    n = 3
    local = catchds.CatchVectorEnv(num_envs=n, models=MODELS, threads=2)
    remote = catchds.CatchVectorEnv(connect=server.endpoint, env_ids=["1", "2", "3"])
    assert local._fast and not remote._fast
    rng = np.random.default_rng(11)
    ended, saw_expert = 0, False
    for opts, seed in (({}, 30), ({"expert": True, "scenario": "slope"}, 31)):
        got, want = local.reset(seed=seed, options=opts), remote.reset(seed=seed, options=opts)
        assert got[0].tobytes() == want[0].tobytes()
        same_infos(got[1], want[1])
        for _ in range(150):
            a = rng.uniform(-1, 1, size=(n, 16)).astype(np.float32)
            got, want = local.step(a), remote.step(a)
            for x, y in zip(got[:4], want[:4]):
                assert x.dtype == y.dtype and x.tobytes() == y.tobytes()
            same_infos(got[4], want[4])
            ended += int(np.sum(got[2] | got[3]))
            saw_expert = saw_expert or "expert_action" in got[4]
        # A partial reset, one seed drawn.
        mask = {"reset_mask": np.array([True, False, True])}
        got = local.reset(seed=[5, None, None], options=mask)
        want = remote.reset(seed=[5, None, None], options=mask)
        assert got[0].tobytes() == want[0].tobytes()
        same_infos(got[1], want[1])
    assert ended >= 3  # autoresets were part of it
    assert saw_expert  # and the expert's columns
    local.close()
    remote.close()
    # The task mode's expert actions are 7 wide.
    local = catchds.CatchVectorEnv(num_envs=2, models=MODELS, action_mode="task")
    remote = catchds.CatchVectorEnv(connect=server.endpoint, env_ids=["1", "2"], action_mode="task")
    opts = {"expert": True, "scenario": "throw"}  # the server's envs 1 and 2 were on the slope
    got, want = local.reset(seed=7, options=opts), remote.reset(seed=7, options=opts)
    same_infos(got[1], want[1])
    for _ in range(15):
        a = rng.uniform(-1, 1, size=(2, 7)).astype(np.float32)
        got, want = local.step(a), remote.step(a)
        assert got[0].tobytes() == want[0].tobytes()
        same_infos(got[4], want[4])
    assert got[4]["expert_action"].shape == (2, 7)
    local.close()
    remote.close()


def test_check_env_passes_in_process_with_no_warnings() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(catchds.ENV_ID, render_mode="ansi")
        check_env(env.unwrapped)
        env.reset(seed=3)
        text = env.render()
        env.close()
    assert [str(w.message) for w in caught] == []
    assert isinstance(text, str) and "seed 3" in text


def test_bad_input_in_process_gets_the_servers_typed_errors() -> None:
    env = catchds.CatchEnv()
    with pytest.raises(catchds.WrongModeError):
        env.step(np.zeros(16, np.float32))
    env.reset(seed=1)
    with pytest.raises(catchds.InvalidActionError):
        env.step(np.full(16, np.nan, np.float32))
    with pytest.raises(catchds.UnknownScenarioError):
        env.reset(seed=1, options={"scenario": "moon"})
    with pytest.raises(catchds.WrongModeError):
        env.reset(seed=1, options={"expert": True})  # no models given
    # Nothing already accepted is lost: the episode goes on.
    obs, _, _, _, info = env.step(np.zeros(16, np.float32))
    assert obs.shape == (38,) and info["steps"] == 1
    with pytest.raises(catchds.UnknownEnvError):
        catchds.CatchEnv(env_id="3")
    with pytest.raises(catchds.InvalidArgumentError):
        catchds.CatchEnv(scenario="/nonexistent/scene.toml")
    with pytest.raises(catchds.InvalidArgumentError):
        catchds.CatchEnv(models="/nonexistent/models")
    with pytest.raises(catchds.InvalidArgumentError):
        catchds.CatchEnv(client_id=-1)
    with pytest.raises(catchds.InvalidArgumentError):
        catchds.CatchVectorEnv(num_envs=2, client_id=2**64)
    env.close()


def test_two_threads_stepping_one_env_get_the_steps_one_after_the_other() -> None:
    """The native host serialises the steps of one env; each thread gets its own
    observation, the one a single thread would have seen at that step."""
    zero = np.zeros(16, np.float32)
    env = catchds.CatchEnv()
    assert env._host is not None, "a native module without step_into: nothing to test"
    env.reset(seed=1)  # the ball hits the ground at step 41: 30 steps stay in the episode
    alone = {info["steps"]: obs for obs, _, _, _, info in (env.step(zero) for _ in range(30))}
    env.reset(seed=1)
    seen: list[tuple[int, np.ndarray]] = []
    errors: list[BaseException] = []
    start = threading.Barrier(2)

    def run() -> None:
        try:
            start.wait(timeout=30)
            for _ in range(15):
                obs, _, _, _, info = env.step(zero)
                seen.append((info["steps"], obs))
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    env.close()
    assert not any(t.is_alive() for t in threads)
    assert errors == []
    assert sorted(k for k, _ in seen) == list(range(1, 31))
    for k, obs in seen:
        np.testing.assert_array_equal(obs, alone[k])


def test_a_scenario_file_runs_in_process_under_its_name(tmp_path: Any) -> None:
    scene = tmp_path / "gentle_wire.toml"
    scene.write_text('[scene]\nkind = "wire"\namplitude_m = [0.01, 0.02]\n')
    env = catchds.CatchEnv(scenario=str(scene))
    _, info = env.reset(seed=2)
    assert info["scenario"] == "gentle_wire"
    _, _, _, _, info = env.step(np.zeros(16, np.float32))
    assert info["scenario"] == "gentle_wire" and info["steps"] == 1
    env.close()
    with pytest.raises(catchds.InvalidArgumentError):
        catchds.CatchVectorEnv(env_ids=["0", "2"])
    with pytest.raises(catchds.InvalidArgumentError):
        catchds.CatchEnv(connect="tcp/127.0.0.1:1", models=MODELS)


def test_import_and_version_need_no_binary(tmp_path: Any) -> None:
    env = {k: v for k, v in os.environ.items() if k != "CATCHDS_BIN"}
    env["PATH"] = os.path.dirname(sys.executable)
    out = subprocess.run(
        [sys.executable, "-c", "import catchds; print(catchds.__version__); catchds.CatchEnv().reset(seed=1)"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "0.1.0"


def test_send_and_recv_of_every_env_are_the_synchronous_step() -> None:
    n = 4
    sync = catchds.CatchVectorEnv(num_envs=n, threads=2)
    pool = catchds.CatchVectorEnv(num_envs=n, threads=2)
    want, _ = sync.reset(seed=40)
    pool.async_reset(seed=40)
    obs, rew, term, trunc, info = pool.recv()
    order = np.argsort(info["env_id"])
    assert info["env_id"][order].tolist() == list(range(n))
    assert obs[order].tobytes() == want.tobytes()
    rng = np.random.default_rng(4)
    ended = 0
    for k in range(120):
        a = rng.uniform(-1, 1, size=(n, 16)).astype(np.float32)
        if k % 2:
            a = np.asfortranarray(a.astype(np.float64))  # not C-contiguous: copied, not refused
        w = sync.step(a)
        pool.send(a)
        obs, rew, term, trunc, info = pool.recv()
        order = np.argsort(info["env_id"])
        assert obs[order].tobytes() == w[0].tobytes()
        assert rew[order].tobytes() == w[1].tobytes()
        assert (term[order] == w[2]).all() and (trunc[order] == w[3]).all()
        assert info["steps"][order].tolist() == w[4]["steps"].tolist()
        ended += int(np.sum(term | trunc))
    assert ended >= 2  # autoresets in between
    sync.close()
    pool.close()


def test_recv_returns_a_batch_of_ready_envs_while_the_others_step() -> None:
    n, batch = 4, 2
    pool = catchds.CatchVectorEnv(num_envs=n, batch_size=batch, threads=2)
    singles = [catchds.CatchEnv() for _ in range(n)]
    firsts = [e.reset(seed=60 + i)[0] for i, e in enumerate(singles)]
    pool.async_reset(seed=60)
    # Each env's actions come from its own generator, so its episode does not depend on
    # which envs were ready with it.
    rngs = [np.random.default_rng(100 + i) for i in range(n)]
    steps = [0] * n
    live = set(range(n))
    last: dict[int, np.ndarray] = {}  # each env's action in flight
    seen_batches = compared = 0
    for _ in range(100):
        obs, rew, term, trunc, info = pool.recv()
        ids = info["env_id"]
        assert len(ids) == batch
        seen_batches += 1
        acts = []
        for j, i in enumerate(ids.tolist()):
            if steps[i] == 0:
                assert obs[j].tobytes() == firsts[i].tobytes()
            elif i in live:
                o, r, te, tr, _ = singles[i].step(last[i])
                assert obs[j].tobytes() == o.tobytes() and rew[j] == r and (term[j], trunc[j]) == (te, tr)
                compared += 1
                if te or tr:
                    live.discard(i)
            steps[i] += 1
            last[i] = rngs[i].uniform(-1, 1, 16).astype(np.float32)
            acts.append(last[i])
        pool.send(np.stack(acts), ids)
    assert seen_batches == 100 and min(steps) >= 10  # every env took turns
    assert compared >= 40
    with pytest.raises(catchds.InvalidArgumentError):
        pool.send(np.zeros((1, 16), np.float32), [9])
    with pytest.raises(catchds.InvalidActionError):
        pool.send(np.full((1, 16), np.nan, np.float32), [0])
    pool.close()
    remote_only = catchds.CatchVectorEnv(num_envs=2)
    remote_only._fast = False  # as a server's vector env is
    with pytest.raises(catchds.InvalidArgumentError):
        remote_only.async_reset(seed=1)
    remote_only.close()


def test_sync_and_async_calls_do_not_mix() -> None:
    vec = catchds.CatchVectorEnv(num_envs=2, batch_size=1)
    with pytest.raises(RuntimeError, match="nothing sent"):
        vec.recv()
    with pytest.raises(catchds.UnknownScenarioError):
        vec.async_reset(seed=1, options={"scenario": "moon"})
    with pytest.raises(catchds.WrongModeError):
        vec.async_reset(seed=1, options={"expert": True})
    vec.async_reset(seed=1)
    with pytest.raises(RuntimeError, match="recv"):
        vec.step(np.zeros((2, 16), np.float32))
    with pytest.raises(RuntimeError, match="recv"):
        vec.reset(seed=2)
    with pytest.raises(catchds.InvalidArgumentError, match="not received"):
        vec.send(np.zeros((1, 16), np.float32), [0])
    got = {int(vec.recv()[4]["env_id"][0]), int(vec.recv()[4]["env_id"][0])}
    assert got == {0, 1}
    obs, *_ = vec.step(np.zeros((2, 16), np.float32))  # nothing in flight: fine again
    assert obs.shape == (2, 38)
    vec.close()
