"""An RL client against the secured deployment (deploy/secured/): `catchds router` from the
shipped `router.json5`, `catchds gym` logged in as one user, the Python env as another,
both from copies of the shipped `client.json5`. The agent resets and steps; the observer
user is refused (its queries are denied), and so is a client without credentials."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import catchds
from catchds.testing import find_binary, free_port, repo_root

ROOT = repo_root()
USERS = {"gym": "g-secret", "agent": "a-secret", "observer": "o-secret", "physics": "p-secret"}


def login(tmp: Path, user: str, password: str) -> Path:
    """A copy of the shipped client configuration with this user name and password."""
    text = (ROOT / "deploy" / "secured" / "client.json5").read_text()
    for old, new in (('user: "controller"', f"user: {json.dumps(user)}"),
                     ('password: "change-me-controller"', f"password: {json.dumps(password)}")):
        assert old in text, f"the shipped client.json5 no longer has {old}"
        text = text.replace(old, new)
    path = tmp / f"{user}.json5"
    path.write_text(text)
    return path


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def wait_listening(port: int, proc: subprocess.Popen[bytes], log: Path, timeout: float = 30.0) -> None:
    """Waits until something accepts TCP connections on 127.0.0.1:`port`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"catchds router exited with {proc.returncode}: {log.read_text()[-2000:]}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.1)
    raise TimeoutError(f"catchds router not listening on {port} within {timeout} s: {log.read_text()[-2000:]}")


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, str]]:
    tmp = tmp_path_factory.mktemp("secured")
    (tmp / "deploy" / "secured").mkdir(parents=True)
    (tmp / "deploy" / "secured" / "credentials.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    binary = str(find_binary())
    # The router reads its credentials file relative to its working directory.
    router = subprocess.Popen(
        [binary, "router", "--zenoh-config", str(ROOT / "deploy" / "secured" / "router.json5"),
         "--listen", endpoint, "--log", "warn"],
        cwd=tmp, stdout=subprocess.DEVNULL, stderr=open(tmp / "router.log", "wb"),  # noqa: SIM115
    )
    wait_listening(port, router, tmp / "router.log")
    gym = subprocess.Popen(
        [binary, "gym", "--envs", "1", "--zenoh-config", str(login(tmp, "gym", USERS["gym"])),
         "--connect", endpoint, "--log", "warn"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(tmp / "gym.log", "wb"),  # noqa: SIM115
    )
    try:
        yield tmp, endpoint
        assert router.poll() is None, (tmp / "router.log").read_text()[-2000:]
        assert gym.poll() is None, (tmp / "gym.log").read_text()[-2000:]
    finally:
        stop(gym)
        stop(router)


def test_an_agent_with_its_own_login_resets_and_steps(secured: tuple[Path, str]) -> None:
    tmp, endpoint = secured
    # The first start may train the catcher's models: wait for the server generously.
    env = catchds.CatchEnv(connect=endpoint, zenoh_config=login(tmp, "agent", USERS["agent"]), timeout=300)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    for _ in range(5):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    env.close()


def test_the_observer_cannot_run_an_episode(secured: tuple[Path, str]) -> None:
    tmp, endpoint = secured
    with pytest.raises(catchds.CatchdsError):
        env = catchds.CatchEnv(connect=endpoint, zenoh_config=login(tmp, "observer", USERS["observer"]), timeout=3)
        env.reset(seed=3)


def test_a_client_without_a_login_gets_no_session(secured: tuple[Path, str]) -> None:
    tmp, endpoint = secured
    plain = ROOT / "deploy" / "client.json5"
    with pytest.raises(catchds.CatchdsError):
        catchds.CatchEnv(connect=endpoint, zenoh_config=plain, timeout=3)


def test_the_observer_watches_a_running_physics_with_view(secured: tuple[Path, str]) -> None:
    """`catchds view` only subscribes: as the observer it records what the physics service,
    logged in as `physics`, publishes through the secured router."""
    tmp, endpoint = secured
    binary = str(find_binary())
    physics = subprocess.Popen(
        [binary, "physics", "--clock", "realtime", "--auto-reset", "0.2",
         "--zenoh-config", str(login(tmp, "physics", USERS["physics"])), "--connect", endpoint, "--log", "warn"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(tmp / "physics.log", "wb"),  # noqa: SIM115
    )
    try:
        view = subprocess.run(
            [binary, "view", "--zenoh-config", str(login(tmp, "observer", USERS["observer"])), "--connect", endpoint,
             "--record", str(tmp / "observer.rrd"), "--duration", "4", "--log", "warn"],
            cwd=ROOT, capture_output=True, text=True, timeout=120,
        )
    finally:
        stop(physics)
    if "--features rerun" in view.stderr and not os.environ.get("CATCHDS_REQUIRE_RERUN"):
        pytest.skip("catchds built without the rerun feature")
    assert view.returncode == 0, view.stderr[-2000:]
    stats = json.loads(view.stdout.strip().splitlines()[-1])
    states, _commands, balls, _plans, _predictions, _events = stats["received"]
    assert states > 100 and balls > 0, stats
    assert stats["dropped"] == 0 and stats["undecodable"] == 0, stats
    assert (tmp / "observer.rrd").stat().st_size > 10_000
