"""Exceptions of the catchds client. Every one derives from :class:`CatchdsError` and from
the built-in exception a caller would expect (``ValueError`` for bad input,
``TimeoutError`` for a timeout, ...)."""

from __future__ import annotations


class CatchdsError(Exception):
    """Base class of every catchds client error."""


class ServerNotFoundError(CatchdsError, ConnectionError):
    """No catchds gym server answered (nothing listening at the endpoint, or no env)."""


class QueryTimeoutError(CatchdsError, TimeoutError):
    """The server did not answer a query in time."""


class UnknownEnvError(CatchdsError, LookupError):
    """A gym server is reachable, but it has no env with that id."""


class ServerLostError(CatchdsError, ConnectionError):
    """A server of a :class:`catchds.CatchVectorEnv` spread over several stopped answering
    mid-run. ``server`` names it (several, comma-separated, if more went in the same
    step), ``envs`` are the vector env's indices they held, and
    ``partial`` is the step's (or reset's) result for every env: the other servers' envs
    moved on as usual, the lost ones ended truncated with ``infos["reason"]`` starting
    ``"server lost: "``. The vector env goes on with the other servers' envs; the lost ones
    stay truncated."""

    def __init__(self, server: str, envs: list[int], cause: str, partial: tuple | None = None) -> None:
        super().__init__(f"server {server} lost (vector envs {envs}): {cause}")
        self.server = server
        self.envs = envs
        self.cause = cause
        self.partial = partial


class InvalidArgumentError(CatchdsError, ValueError):
    """A bad argument caught before anything is sent: an env id that is not a key segment
    (1 to 64 of ``A-Z a-z 0-9 _ -``, so never ``*``), an unknown reset option."""


class ProtocolError(CatchdsError):
    """A reply could not be decoded (another protocol version, or not a catchds server)."""


class ServiceError(CatchdsError):
    """The server refused a request; ``kind`` is its typed error kind."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(f"{kind}: {message}")
        self.kind = kind
        self.message = message


class BadRequestError(ServiceError, ValueError):
    """The server refused a malformed request (``bad_request``)."""


class InvalidActionError(BadRequestError):
    """An action of the wrong shape or with NaN/infinite entries (found by the client before
    sending, or by the server)."""

    def __init__(self, message: str, kind: str = "bad_request") -> None:
        super().__init__(kind, message)


class BadSeedError(BadRequestError):
    """A seed that is not an integer in [0, 2**64)."""

    def __init__(self, message: str, kind: str = "bad_request") -> None:
        super().__init__(kind, message)


class UnknownScenarioError(ServiceError, ValueError):
    """The reset named a scenario the server does not know (``unknown_scenario``)."""


class WrongModeError(ServiceError, RuntimeError):
    """The request does not apply now (``wrong_mode``): a step before a reset or after the
    episode ended, or ``expert``/``residual`` on a server without models."""


class EnvInUseError(ServiceError, RuntimeError):
    """Another client holds the env (``unavailable``); it is freed when that client closes
    it or after the server's idle timeout."""


class ServerFaultError(ServiceError, RuntimeError):
    """The server's physics failed (``fault``); reset the env."""


_BY_KIND: dict[str, type[ServiceError]] = {
    "bad_request": BadRequestError,
    "unknown_scenario": UnknownScenarioError,
    "wrong_mode": WrongModeError,
    "unavailable": EnvInUseError,
    "fault": ServerFaultError,
}


def service_error(kind: str, message: str) -> ServiceError:
    """The exception for a server's ``ServiceError`` reply."""
    if kind == "bad_request" and ("action" in message or "entries" in message):
        return InvalidActionError(message, kind)
    if kind == "bad_request" and "seed" in message:
        return BadSeedError(message, kind)
    return _BY_KIND.get(kind, ServiceError)(kind, message)
