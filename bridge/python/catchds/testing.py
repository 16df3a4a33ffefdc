"""Starting a ``catchds gym`` process for tests, benchmarks and notebooks.

::

    with GymServer(envs=4) as server:
        env = catchds.CatchEnv(connect=server.endpoint)

The binary is ``$CATCHDS_BIN`` if set, else ``target/debug/catchds`` if it exists (what
``make test`` builds with ``cargo test``), else ``target/release/catchds``, under the
repository root (found from this file, or ``$CATCHDS_ROOT``). The server runs with the
loopback zenoh configuration (``deploy/peer-loopback.json5``: no scouting, so parallel test
runs on one machine never see each other), on a free port of 127.0.0.1.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

from . import _client
from .errors import ServerNotFoundError


def repo_root() -> Path:
    """The catchds repository (``$CATCHDS_ROOT``, or three levels above this file)."""
    env = os.environ.get("CATCHDS_ROOT")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3]


def find_binary(prefer: str = "debug") -> Path:
    """The ``catchds`` binary (see the module docs); ``prefer="release"`` tries release
    first."""
    env = os.environ.get("CATCHDS_BIN")
    if env:
        return Path(env)
    root = repo_root()
    order = ["debug", "release"] if prefer == "debug" else ["release", "debug"]
    for profile in order:
        p = root / "target" / profile / "catchds"
        if p.exists():
            return p
    raise FileNotFoundError(
        f"no catchds binary under {root}/target/{{debug,release}}: run `cargo build` (or set CATCHDS_BIN)"
    )


def free_port() -> int:
    """A TCP port of 127.0.0.1 that is free right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class GymServer:
    """A ``catchds gym`` child process on ``tcp/127.0.0.1:PORT``, stopped on exit.

    Args:
        envs: ``--envs``.
        args: More command-line arguments (e.g. ``["--idle-timeout", "2"]``).
        binary: The binary (default :func:`find_binary`).
        ready_timeout: Seconds to wait for every env's liveliness token (the first run
            trains the catcher's models, which takes a while).
        log: File the server's stderr goes to (default: a file under ``target/tmp``).
    """

    def __init__(
        self,
        envs: int = 1,
        args: Sequence[str] = (),
        binary: Path | str | None = None,
        ready_timeout: float = 600.0,
        log: Path | str | None = None,
        prefer: str = "debug",
    ) -> None:
        self.envs = envs
        self.binary = Path(binary) if binary is not None else find_binary(prefer)
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        root = repo_root()
        self.log_path = Path(log) if log is not None else root / "target" / "tmp" / f"gym-{self.port}.log"
        self.cmd = [
            str(self.binary),
            "gym",
            "--envs",
            str(envs),
            "--zenoh-config",
            str(root / "deploy" / "peer-loopback.json5"),
            "--listen",
            self.endpoint,
            *args,
        ]
        self.ready_timeout = ready_timeout
        self.proc: subprocess.Popen[bytes] | None = None
        self._root = root

    def start(self) -> GymServer:
        """Starts the process and waits until its envs are up."""
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(self.cmd, cwd=self._root, stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + self.ready_timeout
        c = None
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"`{' '.join(self.cmd)}` exited with {self.proc.returncode}; see {self.log_path}:\n"
                    + self.log_path.read_text(errors="replace")[-2000:]
                )
            try:
                if c is None:
                    c = _client.client(self.endpoint)
                c.wait_for_env(str(self.envs - 1), 1.0)
                c.wait_for_env("0", 1.0)
                return self
            except ServerNotFoundError:
                if c is not None and c.closed:
                    c = None
                time.sleep(0.2)
        self.stop()
        raise TimeoutError(f"`{' '.join(self.cmd)}` was not up within {self.ready_timeout} s; see {self.log_path}")

    def stop(self) -> int | None:
        """Stops the process (SIGTERM, then SIGKILL after 10 s); returns its exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._log.close()
        return self.proc.returncode

    def log(self) -> str:
        """What the server wrote so far."""
        return self.log_path.read_text(errors="replace")

    def __enter__(self) -> GymServer:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
