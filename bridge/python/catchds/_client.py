"""The wire side of the client: the catchds gym keys, MessagePack encoding, typed errors, and
the two transports that answer them: one Zenoh session per process and endpoint to a
``catchds gym`` server (:class:`Client`), or the envs inside this process
(:class:`InProcess`, the native module ``catchds._native``), which answer a request with the
same bytes a server would.

Keys (the same as the Rust ``catchds_schemas::keys``):

- ``catchds/gym/{env}/reset``, ``catchds/gym/{env}/step``, ``catchds/gym/{env}/spec``
- ``catchds/gym/batch/step``
- ``catchds/@alive/{robot}/gym-{env}`` (liveliness token of each env)
"""

from __future__ import annotations

import atexit
import json
import os
import secrets
import threading
import time
from collections.abc import Sequence
from typing import Any

import msgpack
import zenoh

from .errors import (
    InvalidArgumentError,
    ProtocolError,
    QueryTimeoutError,
    ServerNotFoundError,
    UnknownEnvError,
    service_error,
)

#: Wire protocol version (``catchds_schemas::PROTOCOL_VERSION``).
PROTOCOL_VERSION = 1

#: The client id of this process: an env serves one client id at a time.
PROCESS_CLIENT_ID = secrets.randbits(63)


def check_env_id(env: Any) -> str:
    """``env`` as an env id, or :class:`InvalidArgumentError`: the server's ids are key
    segments of 1 to 64 ASCII letters, digits, ``_`` and ``-`` (as ``catchds_schemas::keys``
    checks them), so a wildcard such as ``*`` can never name one."""
    s = str(env)
    if not (1 <= len(s) <= 64 and all(c.isascii() and (c.isalnum() or c in "_-") for c in s)):
        raise InvalidArgumentError(
            f"env id {s!r}: give 1 to 64 ASCII letters, digits, '_' or '-' (the server's ids are 0, 1, ...)"
        )
    return s


def key_reset(env: str) -> str:
    """``catchds/gym/{env}/reset``."""
    return f"catchds/gym/{env}/reset"


def key_step(env: str) -> str:
    """``catchds/gym/{env}/step``."""
    return f"catchds/gym/{env}/step"


def key_spec(env: str) -> str:
    """``catchds/gym/{env}/spec``."""
    return f"catchds/gym/{env}/spec"


KEY_BATCH = "catchds/gym/batch/step"


def key_alive(env: str) -> str:
    """The liveliness token of env ``env`` on any robot."""
    return f"catchds/@alive/*/gym-{env}"


KEY_ALIVE_ALL = "catchds/@alive/*/gym-$*"


def reset_params(seed: int | None, scenario: str | None, action_mode: str, expert: bool) -> dict[str, Any]:
    """A ``ResetParams``, fields in the Rust struct's order (so the bytes match its golden
    vectors, ``schemas/golden/*.hex``)."""
    return {"seed": seed, "scenario": scenario, "action_mode": action_mode, "expert": bool(expert)}


def reset_message(client: int, params: dict[str, Any], release: bool = False) -> dict[str, Any]:
    """A ``GymReset`` request (``catchds/gym/{env}/reset``)."""
    return {"version": PROTOCOL_VERSION, "client": int(client), "params": params, "release": bool(release)}


def step_message(client: int, action: Sequence[float]) -> dict[str, Any]:
    """A ``GymStep`` request (``catchds/gym/{env}/step``)."""
    return {"version": PROTOCOL_VERSION, "client": int(client), "action": [float(a) for a in action]}


def batch_message(client: int, items: list[dict[str, Any]]) -> dict[str, Any]:
    """A ``BatchStep`` request (``catchds/gym/batch/step``); each item is
    ``{"env", "action", "reset"}``."""
    return {"version": PROTOCOL_VERSION, "client": int(client), "items": items}


def pack(obj: Any) -> bytes:
    """MessagePack with named fields (what the Rust codec expects)."""
    return msgpack.packb(obj, use_bin_type=True)


def unpack(data: bytes) -> Any:
    """Decodes a reply."""
    try:
        return msgpack.unpackb(data, raw=False)
    except Exception as e:  # noqa: BLE001 - any decoding failure is a protocol error
        raise ProtocolError(f"undecodable reply ({len(data)} bytes): {e}") from e


def _endpoints(connect: str | Sequence[str] | None) -> list[str]:
    if connect is None:
        return []
    if isinstance(connect, str):
        return [connect]
    return [str(c) for c in connect]


def _config(connect: list[str], zenoh_config: str | os.PathLike[str] | None) -> zenoh.Config:
    if zenoh_config is not None:
        config = zenoh.Config.from_file(str(zenoh_config))
    else:
        config = zenoh.Config()
        if connect:
            # A plain client of the server: no scouting, no listener of its own.
            config.insert_json5("mode", '"client"')
            config.insert_json5("scouting/multicast/enabled", "false")
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    return config


class Transport:
    """What answers the gym keys: :class:`Client` (a server over Zenoh) or
    :class:`InProcess`. Subclasses give ``query``."""

    def send(self, key: str, payload: bytes | None, timeout: float) -> Any:
        """Sends a request without waiting for its reply; :meth:`receive` takes the reply."""
        raise NotImplementedError

    def receive(self, pending: Any) -> Any:
        """The decoded reply of a :meth:`send`, or the typed error."""
        raise NotImplementedError

    def query(self, key: str, payload: bytes | None, timeout: float) -> Any:
        """One request and its decoded reply, or the typed error."""
        return self.receive(self.send(key, payload, timeout))

    def release(self, env: str, client_id: int, timeout: float) -> None:
        """Gives env ``env`` back (a ``GymReset`` with ``release``). Errors are swallowed: a
        server may be gone, and its idle timeout frees the env anyway."""
        msg = reset_message(client_id, reset_params(None, None, "joint", False), release=True)
        try:
            self.query(key_reset(env), pack(msg), timeout)
        except Exception:  # noqa: BLE001 - see the docstring
            pass


class Client(Transport):
    """A Zenoh session to a catchds gym server, shared by every env of the process that uses
    the same endpoints (see :func:`client`)."""

    def __init__(
        self,
        connect: str | Sequence[str] | None = None,
        zenoh_config: str | os.PathLike[str] | None = None,
    ) -> None:
        self.endpoints = _endpoints(connect)
        self.zenoh_config = zenoh_config
        where = ", ".join(self.endpoints) or (str(zenoh_config) if zenoh_config else "scouting")
        self.where = where
        try:
            self.session = zenoh.open(_config(self.endpoints, zenoh_config))
        except Exception as e:  # zenoh raises ZError, which has no public class
            raise ServerNotFoundError(
                f"cannot open a zenoh session to {where}: {e}; is `catchds gym --listen {where}` running?"
            ) from e
        self._queriers: dict[tuple[str, float], Any] = {}
        self._lock = threading.Lock()
        self.closed = False

    def close(self) -> None:
        """Closes the session (every env using it stops working)."""
        if self.closed:
            return
        self.closed = True
        for q in self._queriers.values():
            try:
                q.undeclare()
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        self._queriers.clear()
        try:
            self.session.close()
        except Exception:  # noqa: BLE001
            pass

    def _querier(self, key: str, timeout: float) -> Any:
        k = (key, timeout)
        q = self._queriers.get(k)
        if q is None:
            with self._lock:
                q = self._queriers.get(k)
                if q is None:
                    q = self.session.declare_querier(key, timeout=timeout)
                    self._queriers[k] = q
        return q

    def alive_envs(self, timeout: float = 1.0) -> list[str]:
        """The env ids whose liveliness tokens are visible."""
        replies = self.session.liveliness().get(KEY_ALIVE_ALL, timeout=timeout)
        envs = []
        for r in replies:
            if r.ok is not None:
                envs.append(str(r.ok.key_expr).rsplit("/gym-", 1)[-1])
        return sorted(set(envs), key=lambda e: (len(e), e))

    def wait_for_env(self, env: str, timeout: float) -> None:
        """Waits until env ``env`` announces itself; raises :class:`ServerNotFoundError` or
        :class:`UnknownEnvError` if it does not within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            replies = self.session.liveliness().get(key_alive(env), timeout=max(0.05, min(left, 0.5)))
            if any(r.ok is not None for r in replies):
                return
            if time.monotonic() >= deadline:
                break
            time.sleep(0.02)
        others = self.alive_envs(0.5)
        if others:
            raise UnknownEnvError(
                f"the gym server at {self.where} has no env {env!r}; it has envs {', '.join(others)}"
            )
        raise ServerNotFoundError(
            f"no catchds gym server answered at {self.where} within {timeout:g} s; "
            f"start one with `catchds gym --listen {self.endpoints[0] if self.endpoints else 'tcp/0.0.0.0:7447'}`"
        )

    def send(self, key: str, payload: bytes | None, timeout: float) -> Any:
        """Sends one query; the replies come in behind it (see :meth:`receive`)."""
        started = time.monotonic()
        querier = self._querier(key, timeout)
        replies = querier.get(payload=payload) if payload is not None else querier.get()
        return key, timeout, started, replies

    def receive(self, pending: Any) -> Any:
        """The decoded reply of a :meth:`send`, or the typed error."""
        key, timeout, started, replies = pending
        for reply in replies:
            ok = reply.ok
            if ok is not None:
                return unpack(ok.payload.to_bytes())
            raw = reply.err.payload.to_bytes()
            if raw == b"Timeout":  # zenoh's own error reply when the query times out
                raise QueryTimeoutError(f"{key}: no reply within {timeout:g} s (the server is busy or gone)")
            body = unpack(raw)
            if isinstance(body, dict) and "kind" in body and "message" in body:
                raise service_error(str(body["kind"]), str(body["message"]))
            raise ProtocolError(f"{key}: error reply without a ServiceError: {body!r}")
        elapsed = time.monotonic() - started
        if elapsed >= 0.9 * timeout:
            raise QueryTimeoutError(f"{key}: no reply within {timeout:g} s (the server is busy or gone)")
        if self.alive_envs(0.5):
            raise UnknownEnvError(f"{key}: nothing answers this key on {self.where}; check the env id")
        raise ServerNotFoundError(f"{key}: no catchds gym server answers on {self.where}")


class InProcess(Transport):
    """The envs of one in-process host (``catchds._native.Host``: the Rust envs of
    ``catchds gym``, no server, no network), behind the same ``query`` as :class:`Client`.

    Args:
        envs: How many envs (ids ``"0"`` .. ``str(envs - 1)``).
        scenario: Scenario of resets that name none (``throw``, ``slope``, ``wire`` or a TOML
            file), as ``catchds gym --scenario``.
        threads: OS threads a batch is spread over (default: the CPUs of this machine).
        models: A model directory (as ``catchds gym --models``): the envs get the catcher
            as their expert. Without one, ``expert`` and the ``residual`` mode are refused.
    """

    where = "this process"

    def __init__(
        self,
        envs: int = 1,
        scenario: str | None = None,
        threads: int | None = None,
        models: str | os.PathLike[str] | None = None,
    ) -> None:
        from . import _native

        try:
            self.host = _native.Host(
                envs=int(envs),
                scenario=scenario or "throw",
                threads=int(threads or os.cpu_count() or 1),
                models=None if models is None else str(models),
            )
        except ValueError as e:
            raise InvalidArgumentError(str(e)) from e
        #: The name resets go by for ``scenario`` (a TOML file's scenario is named after its stem).
        self.scenario: str = self.host.scenario()
        self.endpoints: list[str] = []
        self.closed = False
        self._verbs = {"reset": self.host.reset, "step": self.host.step}

    def close(self) -> None:
        """Drops nothing: the envs go with this object."""
        self.closed = True

    def alive_envs(self, timeout: float = 1.0) -> list[str]:
        """The env ids."""
        return list(self.host.env_ids())

    def wait_for_env(self, env: str, timeout: float) -> None:
        """Raises :class:`UnknownEnvError` unless ``env`` is one of this host's envs."""
        ids = self.host.env_ids()
        if env not in ids:
            raise UnknownEnvError(f"the in-process envs are {', '.join(ids)}: there is no env {env!r}")

    def send(self, key: str, payload: bytes | None, timeout: float) -> Any:
        """Answers the request a server would answer on ``key`` (at once, in this thread)."""
        if key == KEY_BATCH:
            ok, body = self.host.batch(payload or b"")
        else:
            _, _, env, verb = key.split("/", 3)
            if verb == "spec":
                ok, body = self.host.spec(env)
            else:
                ok, body = self._verbs[verb](env, payload or b"")
        return ok, body

    def receive(self, pending: Any) -> Any:
        """The decoded reply of a :meth:`send`, or the typed error."""
        ok, body = pending
        if ok:
            return unpack(body)
        err = unpack(body)
        raise service_error(str(err["kind"]), str(err["message"]))


def transport(
    connect: str | Sequence[str] | None,
    zenoh_config: str | os.PathLike[str] | None,
    **in_process: Any,
) -> Client | InProcess:
    """The server at ``connect`` and/or ``zenoh_config`` (the process's shared
    :class:`Client`), or, with neither, envs of their own in this process
    (:class:`InProcess` with ``in_process``)."""
    if connect is None and zenoh_config is None:
        return InProcess(**in_process)
    local = sorted(k for k in ("models", "threads") if in_process.get(k) is not None)
    if local:
        raise InvalidArgumentError(
            f"{', '.join(local)}: in-process settings; a server has its own (catchds gym --models, --threads)"
        )
    return client(connect, zenoh_config)


_CLIENTS: dict[tuple[tuple[str, ...], str | None], Client] = {}
_CLIENTS_LOCK = threading.Lock()


def client(
    connect: str | Sequence[str] | None = None,
    zenoh_config: str | os.PathLike[str] | None = None,
) -> Client:
    """The process's shared :class:`Client` for these endpoints (opened on first use)."""
    k = (tuple(_endpoints(connect)), None if zenoh_config is None else str(zenoh_config))
    with _CLIENTS_LOCK:
        c = _CLIENTS.get(k)
        if c is None or c.closed:
            c = Client(connect, zenoh_config)
            _CLIENTS[k] = c
        return c


@atexit.register
def _close_all() -> None:
    for c in list(_CLIENTS.values()):
        c.close()
    _CLIENTS.clear()
