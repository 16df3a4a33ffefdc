"""The vector env over the batch step (`catchds/gym/batch/step`) against a real
`catchds gym` process: it steps, autoresets (gymnasium's NEXT_STEP mode), matches the
single-env API step for step, refuses bad input with typed errors, and gives its envs back
on close."""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import catchds
from catchds import _client
from catchds.testing import GymServer


@pytest.fixture(scope="module")
def server() -> Iterator[GymServer]:
    with GymServer(envs=12, args=["--idle-timeout", "30"]) as s:
        yield s
        assert s.proc is not None and s.proc.poll() is None, "the server died:\n" + s.log()[-3000:]


def test_the_vector_env_steps_autoresets_and_closes(server: GymServer) -> None:
    vec = catchds.CatchVectorEnv(num_envs=4, connect=server.endpoint)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.observation_space.shape == (4, 38) and vec.action_space.shape == (4, 16)
    obs, infos = vec.reset(seed=10)
    assert obs.shape == (4, 38) and obs.dtype == np.float32
    assert list(infos["seed"]) == [10, 11, 12, 13]
    vec.action_space.seed(0)
    ended_at: dict[int, int] = {}
    resets_seen = 0
    prev_done = np.zeros(4, dtype=bool)
    for k in range(400):
        obs, rew, term, trunc, infos = vec.step(vec.action_space.sample())
        assert obs in vec.observation_space
        # NEXT_STEP: an env that ended last step comes back reset, reward 0, steps 0.
        for i in np.flatnonzero(prev_done):
            assert rew[i] == 0.0 and not term[i] and not trunc[i]
            assert infos["steps"][i] == 0
            resets_seen += 1
        done = term | trunc
        for i in np.flatnonzero(done):
            ended_at.setdefault(int(i), k)
        prev_done = done
    assert len(ended_at) == 4 and resets_seen >= 4, (ended_at, resets_seen)
    assert vec.last_timing["threads"] in (1, 2) and vec.last_timing["physics_us"] > 0
    vec.close()
    # Closed: the envs are free for another client at once.
    other = catchds.CatchEnv(connect=server.endpoint, env_id="2", client_id=77)
    assert other.spec_query()["status"]["claimed"] is False
    other.reset(seed=1)
    other.close()


def test_a_batch_gives_the_same_transitions_as_single_envs(server: GymServer) -> None:
    acts = np.random.default_rng(3).uniform(-1, 1, size=(40, 3, 16)).astype(np.float32)
    vec = catchds.CatchVectorEnv(connect=server.endpoint, env_ids=["4", "5", "6"])
    vobs, _ = vec.reset(seed=[30, 31, 32])
    vrows = [vobs]
    for a in acts:
        o, r, te, tr, _ = vec.step(a)
        vrows.append((o, r, te, tr))
    vec.close()
    for i, s in enumerate([30, 31, 32]):
        env = catchds.CatchEnv(connect=server.endpoint, env_id="7")
        o, _ = env.reset(seed=s)
        np.testing.assert_array_equal(o, vrows[0][i])
        for k, a in enumerate(acts):
            o, r, te, tr, _ = env.step(a[i])
            vo, vr, vte, vtr = vrows[k + 1]
            np.testing.assert_array_equal(o, vo[i])
            assert (r, te, tr) == (vr[i], vte[i], vtr[i])
            if te or tr:
                break
        env.close()


def test_make_vec_uses_the_batch_env(server: GymServer) -> None:
    vec = gym.make_vec(
        catchds.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", connect=server.endpoint
    )
    assert isinstance(vec.unwrapped, catchds.CatchVectorEnv)
    vec.reset(seed=1)
    vec.step(np.zeros((3, 16), np.float32))
    vec.close()


def test_bad_batches_are_refused_and_the_server_keeps_serving(server: GymServer) -> None:
    vec = catchds.CatchVectorEnv(connect=server.endpoint, env_ids=["8", "9"])
    vec.reset(seed=1)
    with pytest.raises(catchds.InvalidActionError, match="shape"):
        vec.step(np.zeros((2, 7), np.float32))
    bad = np.zeros((2, 16), np.float32)
    bad[1, 3] = np.inf
    with pytest.raises(catchds.InvalidActionError):
        vec.step(bad)
    c = vec._client
    batch = lambda items: c.query(  # noqa: E731
        _client.KEY_BATCH, _client.pack({"version": 1, "client": vec.client_id, "items": items}), 5.0
    )
    zero = [0.0] * 16
    with pytest.raises(catchds.BadRequestError, match="no env"):
        batch([{"env": "8", "action": zero, "reset": None}, {"env": "55", "action": zero, "reset": None}])
    with pytest.raises(catchds.BadRequestError, match="twice"):
        batch([{"env": "8", "action": zero, "reset": None}, {"env": "8", "action": zero, "reset": None}])
    with pytest.raises(catchds.InvalidActionError, match="16 entries, got 3"):
        batch([{"env": "8", "action": zero, "reset": None}, {"env": "9", "action": [0.0] * 3, "reset": None}])
    with pytest.raises(catchds.BadRequestError, match="send 1"):
        batch([])
    # All or nothing: env 8 was not stepped by the refused batches.
    obs, rew, term, trunc, infos = vec.step(np.zeros((2, 16), np.float32))
    assert list(infos["steps"]) == [1, 1]
    vec.close()
