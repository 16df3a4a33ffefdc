"""One ``CatchVectorEnv`` over two ``catchds gym`` server processes: it finds their envs by
their liveliness tokens, sends each its batch at once, and steps exactly as one host of the
same seeds does; when one server is killed mid-episode, the step raises
``ServerLostError`` naming it, and the other server's envs go on."""

from __future__ import annotations

import numpy as np
import pytest

import catchds
from catchds.testing import GymServer


def same(got: tuple, want: tuple, idx: list[int]) -> None:
    obs, rew, term, trunc = got[:4]
    w_obs, w_rew, w_term, w_trunc = want[:4]
    for i in idx:
        assert obs[i].tobytes() == w_obs[i].tobytes(), f"env {i}"
        assert (rew[i], term[i], trunc[i]) == (w_rew[i], w_term[i], w_trunc[i]), f"env {i}"


def test_a_vector_env_over_two_servers_steps_as_one_host_and_outlives_one_of_them() -> None:
    args = ["--no-expert", "--seed", "0"]
    with GymServer(envs=2, args=args) as a, GymServer(envs=2, args=args) as b:
        vec = catchds.CatchVectorEnv(num_envs=4, servers=[a.endpoint, b.endpoint], timeout=5.0)
        # One from each server in turn.
        assert vec.env_ids == ["0", "0", "1", "1"]
        assert [h.where for h in vec._hosts] == [a.endpoint, b.endpoint]
        # The reference: four envs in one host (this process; bit for bit a server's).
        ref = catchds.CatchVectorEnv(num_envs=4)
        obs, _ = vec.reset(seed=20)
        want, _ = ref.reset(seed=20)
        assert obs.tobytes() == want.tobytes()
        acts = np.random.default_rng(8).uniform(-1, 1, size=(120, 4, 16)).astype(np.float32)
        ended = 0
        for k in range(90):
            got = vec.step(acts[k])
            w = ref.step(acts[k])
            same(got, w, [0, 1, 2, 3])
            ended += int(np.sum(got[2] | got[3]))
        # Autoresets inside the batches were compared too (their seeds come from the same
        # seeded generator).
        assert ended >= 1

        # Fresh episodes everywhere, then server b dies mid-episode (SIGKILL: no goodbye).
        obs, _ = vec.reset(seed=50)
        want, _ = ref.reset(seed=50)
        assert obs.tobytes() == want.tobytes()
        for k in range(3):
            same(vec.step(acts[k]), ref.step(acts[k]), [0, 1, 2, 3])
        assert b.proc is not None
        b.proc.kill()
        b.proc.wait(10)
        with pytest.raises(catchds.ServerLostError) as lost:
            vec.step(acts[90])
        err = lost.value
        assert err.server == b.endpoint and b.endpoint in str(err)
        assert err.envs == [1, 3]
        assert err.partial is not None
        w = ref.step(acts[90])
        same(err.partial, w, [0, 2])
        _, _, _, trunc, infos = err.partial
        assert trunc[1] and trunc[3]
        assert infos["reason"][1].startswith(f"server lost: {b.endpoint}")

        # The other server's envs go on (as the reference's until an autoreset draws a seed
        # the reference draws for its envs 1 and 3 as well); the lost ones stay truncated.
        in_step, compared = True, 0
        for k in range(91, 120):
            before = vec._autoreset.copy()
            in_step = in_step and not before[[0, 2]].any() and not ref._autoreset.any()
            got = vec.step(acts[k])
            w = ref.step(acts[k])
            if in_step:
                same(got, w, [0, 2])
                compared += 1
            infos = got[4]
            assert all(infos["steps"][i] >= 1 or before[i] for i in (0, 2))
            assert got[3][1] and got[3][3] and got[1][1] == 0.0 and got[1][3] == 0.0
        assert compared >= 3
        vec.close()
        ref.close()


def test_servers_are_checked_before_anything_is_sent() -> None:
    with pytest.raises(catchds.InvalidArgumentError):
        catchds.CatchVectorEnv(servers=[])
    with pytest.raises(catchds.InvalidArgumentError):
        catchds.CatchVectorEnv(servers=["tcp/127.0.0.1:1"], connect="tcp/127.0.0.1:2")
    with GymServer(envs=1, args=["--no-expert"]) as a:
        with pytest.raises(catchds.UnknownEnvError, match="2 envs asked"):
            catchds.CatchVectorEnv(num_envs=2, servers=[a.endpoint], timeout=3.0)
        with pytest.raises(catchds.InvalidArgumentError):
            catchds.CatchVectorEnv(servers=[a.endpoint], env_ids=[("tcp/127.0.0.1:9", "0")], timeout=3.0)
        vec = catchds.CatchVectorEnv(servers=[a.endpoint], env_ids=[(a.endpoint, "0")], timeout=3.0)
        obs, _ = vec.reset(seed=1)
        assert obs.shape == (1, 38)
        vec.close()
