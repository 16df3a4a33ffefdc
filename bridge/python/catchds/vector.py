"""``CatchVectorEnv``: many envs stepped by one batch per step (``catchds/gym/batch/step``):
in this process, on one ``catchds gym`` server, or spread over several servers (one batch
to each, all sent at once). Each host spreads its batch over its cores."""

from __future__ import annotations

import os
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _client
from .env import ACTION_MODES, action_box, box, check_action, check_seed
from .errors import (
    CatchdsError,
    InvalidActionError,
    InvalidArgumentError,
    ProtocolError,
    QueryTimeoutError,
    ServerLostError,
    ServerNotFoundError,
    UnknownEnvError,
    UnknownScenarioError,
    WrongModeError,
    service_error,
)

#: What a lost server looks like from the client: no answer, nothing answering, no env.
_LOST = (QueryTimeoutError, ServerNotFoundError, UnknownEnvError)


class _Host:
    """One host of a vector env's envs: a server (or this process), the vector indices it
    holds and its env ids for them, and why it was lost, once it is."""

    def __init__(self, where: str, transport: _client.Transport, index: list[int], env_ids: list[str]) -> None:
        self.where = where
        self.transport = transport
        self.index = index
        self.env_ids = env_ids
        self.lost: str | None = None


#: ``info`` columns that every item has, with their numpy dtypes (``scenario`` is a string).
_ALWAYS = {
    "seed": np.uint64,
    "steps": np.int64,
    "time_s": np.float64,
    "distance_m": np.float64,
    "reward_approach": np.float64,
    "reward_catch": np.float64,
    "reward_effort": np.float64,
    "action_clipped": np.bool_,
}
#: ``info`` columns whose entries may be ``None`` (absent for that env): arrays of a fixed
#: length, or (``None`` dtype) Python strings.
_OPTIONAL = {"outcome": None, "reason": None, "expert_phase": None, "expert_action": np.float32, "expert_command": np.float64}


def batch_infos(n: int, idx: np.ndarray, cols: dict[str, list[Any]]) -> dict[str, Any]:
    """The vector ``infos`` of a batch reply's ``info`` columns for the envs ``idx``, laid out
    as gymnasium's ``VectorEnv._add_info`` does (an array per key, and a ``_key`` mask of the
    envs that have it); a key no env has is left out, like a ``None`` in a single env's info."""
    have = np.zeros(n, dtype=np.bool_)
    have[idx] = True
    out: dict[str, Any] = {}
    for k, dtype in _ALWAYS.items():
        arr = np.zeros(n, dtype=dtype)
        arr[idx] = cols[k]
        out[k] = arr
        out[f"_{k}"] = have.copy()
    scen = np.full(n, None, dtype=object)
    scen[idx] = cols["scenario"]
    out["scenario"], out["_scenario"] = scen, have.copy()
    for k, dtype in _OPTIONAL.items():
        col = cols[k]
        present = [j for j, v in enumerate(col) if v is not None]
        if not present:
            continue
        mask = np.zeros(n, dtype=np.bool_)
        if dtype is None:
            arr = np.full(n, None, dtype=object)
        else:
            arr = np.zeros((n, len(col[present[0]])), dtype=dtype)
        for j in present:
            arr[idx[j]] = col[j]
            mask[idx[j]] = True
        out[k], out[f"_{k}"] = arr, mask
    return out


class CatchVectorEnv(VectorEnv):
    """``num_envs`` envs as one ``gymnasium.vector.VectorEnv``: in this process, stepped in
    Rust on a thread pool with the GIL released (the default), or those of a ``catchds gym``
    server (with ``connect`` or ``zenoh_config``), one batch query per step.

    Autoreset: ``AutoresetMode.NEXT_STEP`` (gymnasium's default): the step after an env
    terminated or truncated resets it (its action is ignored, its reward is 0) inside the
    same batch query. An env whose physics faults on a step ends its episode truncated, with
    ``infos["reason"]`` starting ``"physics fault: "``; the other envs' results stand.

    Args:
        num_envs: How many envs (ignored if ``env_ids`` is given).
        connect: Zenoh endpoint(s) of the server; with neither this nor ``zenoh_config``
            (nor ``servers``) the envs run in this process.
        servers: Several ``catchds gym`` servers, one endpoint each (each gets its own Zenoh
            session, so their env ids may repeat). The envs are found by the servers'
            liveliness tokens and taken in turn, one from each server, until there are
            ``num_envs``; or ``env_ids`` lists ``(endpoint, env id)`` pairs. Each step
            sends every server its batch at once. A server that stops answering raises
            :class:`catchds.ServerLostError` naming it, and the other servers' envs go on.
        zenoh_config: A zenoh json5 configuration file.
        env_ids: The server's env ids to use (default ``"0"`` .. ``str(num_envs - 1)``).
        action_mode: ``"joint"``, ``"task"`` or ``"residual"``.
        scenario: Scenario of the resets; ``None`` keeps the server's.
        expert: Put the catcher's actions in ``infos["expert_action"]``.
        timeout: Seconds to wait for the server and for each reply.
        client_id: The id the server knows this client by (default: one per process).
        threads: In-process only: OS threads a step is spread over (default: the CPUs).
        batch_size: In-process only: how many envs :meth:`recv` returns (EnvPool's
            asynchronous interface: :meth:`async_reset`, :meth:`send`, :meth:`recv`;
            default ``num_envs``).
        models: In-process only: a model directory whose catcher is the envs' expert.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        connect: str | Sequence[str] | None = None,
        zenoh_config: str | os.PathLike[str] | None = None,
        env_ids: Sequence[str | int | tuple[str, str | int]] | None = None,
        action_mode: str = "joint",
        scenario: str | None = None,
        expert: bool = False,
        timeout: float = 30.0,
        client_id: int | None = None,
        render_mode: str | None = None,
        threads: int | None = None,
        models: str | os.PathLike[str] | None = None,
        servers: Sequence[str] | None = None,
        batch_size: int | None = None,
    ) -> None:
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode {action_mode!r}: use one of {', '.join(ACTION_MODES)}")
        if render_mode is not None:
            raise ValueError("CatchVectorEnv renders nothing: use render_mode=None")
        self.timeout = float(timeout)
        if servers is not None:
            if connect is not None or threads is not None or models is not None:
                raise InvalidArgumentError("servers: give the endpoints there, not connect, threads or models")
            self._hosts = self._spread(list(servers), zenoh_config, num_envs, env_ids)
        else:
            ids = [_client.check_env_id(e) for e in env_ids] if env_ids is not None else [str(i) for i in range(num_envs)]  # type: ignore[arg-type]
            if not ids or len(set(ids)) != len(ids):
                raise ValueError(f"env_ids {ids}: give at least one, each once")
            in_process = connect is None and zenoh_config is None
            if in_process and env_ids is not None and ids != [str(i) for i in range(len(ids))]:
                raise InvalidArgumentError(f"env_ids {ids}: the in-process envs are 0 .. N-1, in order")
            t = _client.transport(connect, zenoh_config, envs=len(ids), scenario=scenario, threads=threads, models=models)
            if isinstance(t, _client.InProcess) and scenario is not None:
                scenario = t.scenario  # a file's scenario goes by its name
            for e in ids:
                t.wait_for_env(e, self.timeout)
            self._hosts = [_Host(t.where, t, list(range(len(ids))), ids)]
        self.env_ids = [""] * sum(len(h.index) for h in self._hosts)
        for h in self._hosts:
            for i, e in zip(h.index, h.env_ids):
                self.env_ids[i] = e
        self._client = self._hosts[0].transport
        self.num_envs = len(self.env_ids)
        self.action_mode = action_mode
        self.scenario = scenario
        self.expert = bool(expert)
        self.render_mode = None
        self.client_id = _client.PROCESS_CLIENT_ID if client_id is None else int(client_id)
        if not 0 <= self.client_id < 2**64:
            raise InvalidArgumentError(f"client_id {client_id!r}: give an integer in [0, 2**64)")
        self.server_spec: dict[str, Any] = self._client.query(
            _client.key_spec(self._hosts[0].env_ids[0]), None, self.timeout
        )
        self.single_observation_space = box(self.server_spec["observation"])
        self.single_action_space = action_box(self.server_spec, action_mode)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._is_reset = False
        # In this process the batch skips the wire: Rust writes its results into these.
        self._fast = len(self._hosts) == 1 and isinstance(self._client, _client.InProcess)
        self.batch_size = self.num_envs if batch_size is None else int(batch_size)
        if not 1 <= self.batch_size <= self.num_envs:
            raise InvalidArgumentError(f"batch_size {batch_size}: give 1 .. {self.num_envs}")
        self._sent_reset = np.zeros(self.num_envs, dtype=np.bool_)
        self._refused: tuple[_Host, CatchdsError] | None = None
        #: Envs sent (send/async_reset) and not received yet.
        self._in_flight = np.zeros(self.num_envs, dtype=np.bool_)
        # One call at a time writes self._out and the episode bookkeeping.
        self._lock = threading.RLock()
        self._obs = np.zeros((self.num_envs, self.single_observation_space.shape[0]), np.float32)
        n, dim = self.num_envs, self.single_observation_space.shape[0]
        self._out = {
            "obs": np.zeros((n, dim), np.float32),
            "reward": np.zeros(n),
            "terminated": np.zeros(n, np.bool_),
            "truncated": np.zeros(n, np.bool_),
            "floats": np.zeros((n, 5)),
            "ints": np.zeros((n, 2), np.uint64),
            "action_clipped": np.zeros(n, np.bool_),
            "expert_action": np.zeros((n, self.single_action_space.shape[0]), np.float32),
            "expert_command": np.zeros((n, 16)),
            "has_expert_action": np.zeros(n, np.bool_),
            "has_expert_command": np.zeros(n, np.bool_),
        }
        #: Server-side timing of the last batch: ``server_us`` (whole batch), ``threads``,
        #: and per-env sums ``physics_us``, ``env_us``.
        self.last_timing: dict[str, float] = {}
        self.closed = False

    def _params(self, seed: int, options: dict[str, Any]) -> dict[str, Any]:
        return _client.reset_params(
            seed, options.get("scenario", self.scenario), self.action_mode, bool(options.get("expert", self.expert))
        )

    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        """Each env's seed of a reset: ``s + i`` for ``seed=s`` (which also seeds the
        generator the unseeded ones draw from), a list's own, or ``None`` (drawn later)."""
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            check_seed(seed)
            self._np_random, self._np_random_seed = seeding.np_random(int(seed) % 2**63)
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        return seeds

    def _draw_seed(self) -> int:
        return int(self.np_random.integers(0, 2**63))

    def _spread(
        self,
        servers: list[str],
        zenoh_config: str | os.PathLike[str] | None,
        num_envs: int,
        env_ids: Sequence[Any] | None,
    ) -> list[_Host]:
        """The hosts of ``servers``: their envs from ``env_ids`` pairs, or found by their
        liveliness tokens and taken one from each server in turn."""
        if not servers or len(set(servers)) != len(servers):
            raise InvalidArgumentError(f"servers {servers}: give at least one endpoint, each once")
        transports = {s: _client.client(s, zenoh_config) for s in servers}
        if env_ids is not None:
            pairs = []
            for p in env_ids:
                if not (isinstance(p, (tuple, list)) and len(p) == 2 and p[0] in transports):
                    raise InvalidArgumentError(f"env_ids entry {p!r}: give (endpoint, env id) with an endpoint of servers")
                pairs.append((str(p[0]), _client.check_env_id(p[1])))
            if not pairs or len(set(pairs)) != len(pairs):
                raise ValueError(f"env_ids {pairs}: give at least one, each once")
        else:
            alive = {}
            for s, t in transports.items():
                t.wait_for_env("0", self.timeout)
                alive[s] = t.alive_envs(min(self.timeout, 2.0))
            pairs = []
            depth = 0
            while len(pairs) < num_envs and any(depth < len(v) for v in alive.values()):
                pairs.extend((s, alive[s][depth]) for s in servers if depth < len(alive[s]))
                depth += 1
            if len(pairs) < num_envs:
                raise UnknownEnvError(f"{num_envs} envs asked; the servers {', '.join(servers)} have {len(pairs)}")
            pairs = pairs[:num_envs]
        hosts = []
        for s in servers:
            index = [i for i, p in enumerate(pairs) if p[0] == s]
            if index:
                ids = [pairs[i][1] for i in index]
                for e in ids:
                    transports[s].wait_for_env(e, self.timeout)
                hosts.append(_Host(s, transports[s], index, ids))
        return hosts

    def _batch(self, pos: list[int], items: list[dict[str, Any]]) -> tuple[dict[str, Any], np.ndarray, list[_Host]]:
        """One batch per host for the envs at vector indices ``pos`` (``items`` in the same
        order), all sent before any reply is awaited. Returns the reply columns and the
        observations in that order, and the hosts lost on the way: their envs' entries are
        a truncated end (reward 0, the last observation, ``reason`` "server lost: …")."""
        at = {p: j for j, p in enumerate(pos)}
        sent = []
        for h in self._hosts:
            mine = [at[i] for i in h.index if i in at]
            if not mine or h.lost is not None:
                continue
            msg = _client.batch_message(self.client_id, [items[j] for j in mine])
            try:
                sent.append((h, mine, h.transport.send(_client.KEY_BATCH, _client.pack(msg), self.timeout)))
            except _LOST as e:
                h.lost = str(e)
                sent.append((h, mine, None))
        n, dim = len(pos), self.single_observation_space.shape[0]
        obs = self._obs[pos].copy() if self._is_reset else np.zeros((n, dim), np.float32)
        cols: dict[str, Any] = {"reward": [0.0] * n, "terminated": [False] * n, "truncated": [True] * n}
        info: dict[str, list[Any]] = {k: [0] * n for k in _ALWAYS}
        info.update({k: [None] * n for k in (*_OPTIONAL, "scenario")})
        timing = {"server_us": 0.0, "threads": 0, "physics_us": 0.0, "env_us": 0.0}
        newly_lost = []
        for h, mine, pending in sent:
            reply = None
            if pending is not None:
                try:
                    reply = h.transport.receive(pending)
                except _LOST as e:
                    h.lost = str(e)
                except CatchdsError as e:  # refused: none of its items ran; the others' did
                    self._refused = self._refused or (h, e)
                    continue
            if reply is None:
                newly_lost.append(h)
                continue
            try:
                rows = np.frombuffer(reply["obs"], dtype="<f4").reshape(len(reply["env"]), int(reply["obs_dim"]))
                for k in ("reward", "terminated", "truncated"):
                    for j, v in zip(mine, reply[k]):
                        cols[k][j] = v
                for k, col in reply["info"].items():
                    if k in info:
                        for j, v in zip(mine, col):
                            info[k][j] = v
                obs[mine] = rows
                timing["server_us"] = max(timing["server_us"], float(reply["server_us"]))
                timing["threads"] += int(reply["threads"])
                timing["physics_us"] += float(sum(reply["physics_us"]))
                timing["env_us"] += float(sum(reply["env_us"]))
            except (KeyError, TypeError, ValueError, AttributeError) as e:
                raise ProtocolError(f"batch step: not a BatchReply from {h.where} ({type(e).__name__}: {e})") from e
        for h in self._hosts:
            if h.lost is not None:
                for i in h.index:
                    if i in at:
                        info["reason"][at[i]] = f"server lost: {h.where}: {h.lost}"
        cols["info"] = info
        self.last_timing = timing
        return cols, obs, newly_lost

    def _fast_batch(
        self, run: np.ndarray, resets: np.ndarray, actions: np.ndarray, seeds: np.ndarray, opts: dict[str, Any]
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """The in-process batch: env ``i`` of ``run`` is reset with ``seeds[i]`` where
        ``resets[i]``, else stepped with ``actions[i]``; the results land in ``self._out``.
        Returns the observations (a copy) and the infos of the rows run, laid out as
        :func:`batch_infos` lays out a server's reply."""
        ok, extra = self._client.host.batch_into(
            self.client_id,
            np.ascontiguousarray(run, dtype=np.bool_),
            np.ascontiguousarray(resets, dtype=np.bool_),
            np.ascontiguousarray(actions, dtype=np.float64),
            seeds,
            opts.get("scenario", self.scenario),
            self.action_mode,
            bool(opts.get("expert", self.expert)),
            self._out,
        )
        if not ok:
            err = _client.unpack(extra)
            raise service_error(str(err["kind"]), str(err["message"]))
        server_us, threads, physics_us, env_us, scenarios, strings = extra
        self.last_timing = {"server_us": server_us, "threads": threads, "physics_us": physics_us, "env_us": env_us}
        idx = np.flatnonzero(run)
        infos = self._out_infos(self.num_envs, idx, scenarios, strings)
        return self._out["obs"][idx].copy(), infos

    def _out_infos(self, n: int, idx: np.ndarray, scenarios: list[str], strings: list[Any]) -> dict[str, Any]:
        """The infos of rows ``idx`` of ``self._out`` (``scenarios`` and ``strings`` in the
        same order) in arrays of ``n``, at the same rows, as :func:`batch_infos` lays out."""
        o = self._out
        full = len(idx) == n  # every row (a step): slices, not fancy indexing
        have = np.ones(n, dtype=np.bool_) if full else np.zeros(n, dtype=np.bool_)
        if not full:
            have[idx] = True
        columns = {
            "seed": o["ints"][:n, 0],
            "steps": o["ints"][:n, 1],
            "time_s": o["floats"][:n, 0],
            "distance_m": o["floats"][:n, 1],
            "reward_approach": o["floats"][:n, 2],
            "reward_catch": o["floats"][:n, 3],
            "reward_effort": o["floats"][:n, 4],
            "action_clipped": o["action_clipped"][:n],
        }
        infos: dict[str, Any] = {}
        for k, dtype in _ALWAYS.items():
            if full:
                arr = columns[k].astype(dtype)
            else:
                arr = np.zeros(n, dtype=dtype)
                arr[idx] = columns[k][idx]
            infos[k], infos[f"_{k}"] = arr, have.copy()
        scen = np.full(n, None, dtype=object)
        scen[idx] = scenarios
        infos["scenario"], infos["_scenario"] = scen, have.copy()
        if strings:
            for k, col in zip(("outcome", "reason", "expert_phase"), zip(*strings)):
                if any(v is not None for v in col):
                    arr = np.full(n, None, dtype=object)
                    arr[idx] = col
                    infos[k], infos[f"_{k}"] = arr, np.not_equal(arr, None)
        for k in ("expert_action", "expert_command"):
            mask = np.zeros(n, dtype=np.bool_)
            mask[idx] = o[f"has_{k}"][idx]
            if mask.any():
                arr = np.zeros((n, o[k].shape[1]), dtype=o[k].dtype)
                arr[mask] = o[k][:n][mask]
                infos[k], infos[f"_{k}"] = arr, mask
        return infos

    # EnvPool's asynchronous interface (in this process).

    def _async(self) -> Any:
        if not self._fast:
            raise InvalidArgumentError(
                "send/recv run in this process only: make the vector env without connect, zenoh_config or servers"
            )
        return self._client.host

    def _none_in_flight(self, what: str) -> None:
        if self._in_flight.any():
            raise RuntimeError(
                f"{what} with envs {np.flatnonzero(self._in_flight).tolist()} sent and not received: recv() them first"
            )

    def async_reset(self, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None) -> None:
        """Queues a reset of every env (seeds as :meth:`reset` takes them) and returns at
        once; :meth:`recv` returns the new episodes' first observations as they are ready."""
        host = self._async()
        self._none_in_flight("async_reset()")
        opts = dict(options or {})
        unknown = set(opts) - {"scenario", "expert"}
        if unknown:
            raise InvalidArgumentError(f"unknown reset options {sorted(unknown)}: use scenario, expert")
        # Refused here, not once per env in recv().
        scenario = opts.get("scenario", self.scenario)
        if scenario is not None and scenario not in self.server_spec["scenarios"]:
            raise UnknownScenarioError(
                "unknown_scenario", f"no scenario {scenario!r}: these envs know {', '.join(self.server_spec['scenarios'])}"
            )
        if (bool(opts.get("expert", self.expert)) or self.action_mode == "residual") and not self.server_spec[
            "expert_available"
        ]:
            raise WrongModeError("wrong_mode", "no expert: these envs were made without models")
        seeds = self._seeds(seed)
        drawn = np.zeros(self.num_envs, dtype=np.uint64)
        for i, s in enumerate(seeds):
            check_seed(s)
            drawn[i] = int(s) if s is not None else self._draw_seed()
        ids = np.arange(self.num_envs, dtype=np.uint64)
        every = np.ones(self.num_envs, dtype=np.bool_)
        none = np.zeros(self.action_space.shape, dtype=np.float64)
        with self._lock:
            self._sent_reset[:] = True
            self._autoreset[:] = False
            self._in_flight[:] = True
            host.send(
                self.client_id, ids, every, none, drawn,
                scenario, self.action_mode, bool(opts.get("expert", self.expert)),
            )  # fmt: skip
            self._is_reset = True

    def send(self, actions: np.ndarray, env_id: np.ndarray | Sequence[int] | None = None) -> None:
        """Queues a step of the envs ``env_id`` (default: all, in order) with the rows of
        ``actions`` and returns at once; an env whose episode ended is reset instead (its
        action ignored), as :meth:`step` autoresets. :meth:`recv` takes the results."""
        host = self._async()
        if not self._is_reset:
            raise RuntimeError("call async_reset() (or reset()) before send()")
        ids = np.arange(self.num_envs) if env_id is None else np.asarray(env_id, dtype=np.int64).reshape(-1)
        if ids.size == 0 or len(set(ids.tolist())) != ids.size or ids.min() < 0 or ids.max() >= self.num_envs:
            raise InvalidArgumentError(f"env_id {ids.tolist()}: give distinct envs of 0 .. {self.num_envs - 1}")
        a = check_action(actions, (ids.size, *self.single_action_space.shape), self.action_mode)
        with self._lock:
            busy = ids[self._in_flight[ids]]
            if busy.size:
                raise InvalidArgumentError(f"env_id {busy.tolist()}: sent already and not received yet")
            resets = self._autoreset[ids].copy()
            seeds = np.zeros(ids.size, dtype=np.uint64)
            for j in np.flatnonzero(resets):
                seeds[j] = self._draw_seed()
            self._sent_reset[ids] = resets
            self._in_flight[ids] = True
            host.send(
                self.client_id, ids.astype(np.uint64), resets, np.ascontiguousarray(a), seeds,
                self.scenario, self.action_mode, self.expert,
            )  # fmt: skip

    def recv(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """The first ``batch_size`` envs whose :meth:`send` (or :meth:`async_reset`) is done
        (fewer if fewer are pending), while the others still step: observations, rewards,
        terminations, truncations and infos, one row per env, ``infos["env_id"]`` naming
        them. Waits at most ``timeout`` seconds."""
        host = self._async()
        with self._lock:
            if not self._in_flight.any():
                raise RuntimeError("recv() with nothing sent: send() or async_reset() first")
            ok, extra = host.recv(self.batch_size, self.timeout, self._out)
            if not ok:
                err = _client.unpack(extra)
                raise service_error(str(err["kind"]), str(err["message"]))
            return self._received(*extra)

    def _received(
        self, indices: list[int], physics_us: float, env_us: float, scenarios: list[str], strings: list[Any]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        k = len(indices)
        if k == 0:
            raise QueryTimeoutError(f"recv: nothing was ready within {self.timeout:g} s")
        idx = np.asarray(indices, dtype=np.int64)
        self._in_flight[idx] = False
        rows = np.arange(k)
        o = self._out
        stepped = ~self._sent_reset[idx]
        rewards = np.where(stepped, o["reward"][:k], 0.0)
        terminations = stepped & o["terminated"][:k]
        truncations = stepped & o["truncated"][:k]
        self._autoreset[idx] = terminations | truncations
        obs = o["obs"][:k].copy()
        self._obs[idx] = obs
        infos = self._out_infos(k, rows, scenarios, strings)
        infos["env_id"] = idx
        self.last_timing = {"physics_us": physics_us, "env_us": env_us}
        return obs, rewards, terminations, truncations, infos

    def _settle(self, lost: list[_Host], partial: tuple, before: tuple[np.ndarray, np.ndarray]) -> None:
        """After a batch: a host that refused its part leaves its envs as they were (their
        last observation and autoreset flag) and its error is raised; then hosts lost on
        the way raise :class:`ServerLostError`, all of them in one."""
        refused, self._refused = self._refused, None
        if refused is not None:
            h, e = refused
            self._obs[h.index], self._autoreset[h.index] = before[0][h.index], before[1][h.index]
            raise e
        if lost:
            envs = sorted(i for h in lost for i in h.index)
            raise ServerLostError(
                ", ".join(h.where for h in lost), envs, "; ".join(h.lost or "no reply" for h in lost), partial
            )

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Resets the envs: ``seed=s`` gives env i the seed ``s + i``; a list gives each its own.
        Options: ``scenario``, ``expert``, ``reset_mask`` (reset only these envs)."""
        opts = dict(options or {})
        mask = np.asarray(opts.pop("reset_mask", np.ones(self.num_envs, dtype=np.bool_)), dtype=np.bool_)
        unknown = set(opts) - {"scenario", "expert"}
        if unknown:
            raise InvalidArgumentError(f"unknown reset options {sorted(unknown)}: use scenario, expert, reset_mask")
        if mask.shape != (self.num_envs,):
            raise InvalidArgumentError(f"reset_mask of shape {mask.shape}; expected ({self.num_envs},)")
        self._none_in_flight("reset()")
        seeds = self._seeds(seed)
        for s in seeds:
            check_seed(s)
        for h in self._hosts:
            if h.lost is not None:
                mask[h.index] = False  # gone: nothing to reset, no seed drawn
        before = (self._obs.copy(), self._autoreset.copy())
        items = []
        drawn = np.zeros(self.num_envs, dtype=np.uint64)
        for i, e in enumerate(self.env_ids):
            if mask[i]:
                s = seeds[i] if seeds[i] is not None else self._draw_seed()
                drawn[i] = int(s)
                items.append({"env": e, "action": None, "reset": self._params(int(s), opts)})
        obs = np.zeros(self.observation_space.shape, dtype=np.float32) if not self._is_reset else self._obs.copy()
        idx = np.flatnonzero(mask)
        infos: dict[str, Any] = {}
        lost: list[_Host] = []
        if items and self._fast:
            none = np.zeros(self.action_space.shape, dtype=np.float64)
            with self._lock:
                obs[idx], infos = self._fast_batch(mask, mask, none, drawn, opts)
        elif items:
            reply, rows, lost = self._batch(idx.tolist(), items)
            obs[idx] = rows
            infos = batch_infos(self.num_envs, idx, reply["info"])
        self._autoreset[idx] = False
        self._obs = obs.copy()
        self._is_reset = True
        self._settle(lost, (obs, infos), before)
        return obs, infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Steps every env with its row of ``actions`` (autoresetting those that ended)."""
        if not self._is_reset:
            raise RuntimeError("call reset() before step()")
        a = check_action(actions, self.action_space.shape, self.action_mode)
        self._none_in_flight("step()")
        if self._fast:
            with self._lock:
                return self._fast_step(a)
        before = (self._obs.copy(), self._autoreset.copy())
        gone = np.zeros(self.num_envs, dtype=np.bool_)
        for h in self._hosts:
            if h.lost is not None:
                gone[h.index] = True
        items = []
        for i, e in enumerate(self.env_ids):
            if gone[i]:
                items.append({"env": e, "action": None, "reset": None})  # not sent: no seed drawn
            elif self._autoreset[i]:
                items.append({"env": e, "action": None, "reset": self._params(self._draw_seed(), {})})
            else:
                items.append({"env": e, "action": a[i].tolist(), "reset": None})
        reply, rows, lost = self._batch(list(range(self.num_envs)), items)
        obs = rows.copy()
        for h in lost:
            gone[h.index] = True
        stepped = ~self._autoreset | gone
        rewards = np.where(stepped, np.asarray(reply["reward"], dtype=np.float64), 0.0)
        terminations = stepped & np.asarray(reply["terminated"], dtype=np.bool_)
        truncations = stepped & np.asarray(reply["truncated"], dtype=np.bool_)
        infos = batch_infos(self.num_envs, np.arange(self.num_envs), reply["info"])
        self._autoreset = terminations | truncations
        self._obs = obs.copy()
        self._settle(lost, (obs, rewards, terminations, truncations, infos), before)
        return obs, rewards, terminations, truncations, infos

    def _fast_step(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """:meth:`step` in this process: the same batch, the results written by Rust."""
        resets = self._autoreset.copy()
        seeds = np.zeros(self.num_envs, dtype=np.uint64)
        for i in np.flatnonzero(resets):
            seeds[i] = self._draw_seed()
        run = np.ones(self.num_envs, dtype=np.bool_)
        obs, infos = self._fast_batch(run, resets, a, seeds, {})
        o, stepped = self._out, ~resets
        rewards = np.where(stepped, o["reward"], 0.0)
        terminations = stepped & o["terminated"]
        truncations = stepped & o["truncated"]
        self._autoreset = terminations | truncations
        self._obs = obs.copy()
        return obs, rewards, terminations, truncations, infos

    def close_extras(self, **kwargs: Any) -> None:
        """Gives the envs back to their servers (those not lost)."""
        for h in self._hosts:
            if h.lost is None:
                for e in h.env_ids:
                    h.transport.release(e, self.client_id, min(self.timeout, 2.0))


__all__ = ["CatchVectorEnv", "InvalidActionError"]
