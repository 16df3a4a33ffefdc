"""The chaos run: the whole stack on loopback while a seeded schedule kills and
stops its services, and a monitor checks what the arm is told and what the agent keeps.

Started by ``deploy/chaos.sh`` (which picks the venv's Python and the binary). The stack:
``catchds router``, ``physics --clock realtime`` (the arm, on ``catchds/icubSim``),
``controller`` (the catcher driving it), ``gym --envs 1`` (the embedded backend) and an
RL client (``chaos.py agent``, a seeded random policy through the ``catchds`` package), all
clients of the router (``deploy/client.json5``).

The schedule (``random.Random(seed)``): one fault at a time, first every (service, fault)
pair once in a shuffled order, then drawn with the controller weighted 3. A fault is
``kill`` (SIGKILL, restarted 0.2–1.5 s later) or ``stop`` (SIGSTOP, SIGCONT 0.2–3 s later).
After each fault the run waits until the system is back: every liveliness token visible,
commands flowing again, and the agent completing an episode that started after the fault;
then 1–4 s until the next fault.

What is checked:

- **Commands.** The monitor subscribes to ``right_arm/command`` and ``right_arm/state``:
  every command must have 16 finite values within the board limits (``catchds kin limits``).
- **Hold.** For each fault that cuts the controller off the physics (controller or router
  killed or stopped): the delay from the signal to the physics holding the arm (0 if it
  already held). A hold starts at the physics log's ``the arm holds its position`` line or
  at an episode's start (a reset stands the arm at its initial pose, that pose commanded),
  and ends at the first command seen after it. It must be ≤ 100 ms.
- **Recovery.** Every fault must be recovered from within ``--recover-timeout`` seconds.
- **Episodes.** The agent appends ``start``, ``done`` and ``interrupted`` records. Every
  ``start`` must end in ``done`` or ``interrupted``, except one per agent kill (the episode it
  was in). After the run every ``done`` episode is replayed from its seed and actions on the
  gym server and must give the same steps, return and outcome, bit for bit.

The report (``report.json`` in ``--out``) has every fault and figure; the exit status is 1 if
a check failed, 2 if the stack could not start.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
ROBOT = "icubSim"
KEY_COMMAND = f"catchds/{ROBOT}/right_arm/command"
KEY_STATE = f"catchds/{ROBOT}/right_arm/state"
TOKENS = {
    "physics": f"catchds/@alive/{ROBOT}/physics",
    "controller": f"catchds/@alive/{ROBOT}/controller",
    "gym": f"catchds/@alive/{ROBOT}/gym-0",
}
SERVICES = ("router", "physics", "controller", "gym", "agent")
KINDS = ("kill", "stop")
HOLD_LIMIT_MS = 100.0
REPLAY_ENVS = 2
LIMIT_TOL_RAD = 1e-9


def log(msg: str) -> None:
    print(f"chaos: {msg}", file=sys.stderr, flush=True)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def percentile(values: list[float], p: float) -> float | None:
    if not values:
        return None
    v = sorted(values)
    return v[min(len(v) - 1, max(0, math.ceil(p / 100 * len(v)) - 1))]


# ---------------------------------------------------------------- the RL client (agent)


def episode_actions(seed: int, dim: int, steps: int) -> Any:
    """The agent's actions for episode ``seed``: uniform in [-1, 1], from the seed alone, so
    a replay can draw them again."""
    import numpy as np

    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, dim)).astype(np.float32)


def run_episode(env: Any, seed: int, max_steps: int) -> dict[str, Any]:
    """One episode: reset with ``seed``, the seeded actions until it ends."""
    env.reset(seed=seed)
    actions = episode_actions(seed, env.action_space.shape[0], max_steps)
    total, steps, outcome = 0.0, 0, None
    for a in actions:
        _, r, terminated, truncated, info = env.step(a)
        total += float(r)
        steps += 1
        if terminated or truncated:
            outcome = info.get("outcome", "truncated" if truncated else None)
            break
    return {"steps": steps, "return": total, "outcome": outcome}


def agent(args: argparse.Namespace) -> int:
    import catchds

    out = Path(args.out)
    done = {r["episode"] for r in agent_records(out) if r.get("event") == "done"}
    episode = max(done) + 1 if done else 0
    f = out.open("a", buffering=1)
    if out.stat().st_size and not out.read_bytes().endswith(b"\n"):
        f.write("\n")  # a line a kill cut short stays apart from the next record

    def record(**r: Any) -> None:
        f.write(json.dumps({**r, "t": time.time()}) + "\n")
        f.flush()

    env = None
    while True:
        seed = args.seed * 1_000_000 + episode
        if env is None:
            try:
                env = catchds.CatchEnv(connect=args.connect, zenoh_config=args.zenoh_config, timeout=args.timeout,
                                       client_id=args.client_id)
            except catchds.CatchdsError:
                time.sleep(0.2)  # no server yet: no episode started
                continue
        try:
            record(event="start", episode=episode, seed=seed)
            r = run_episode(env, seed, env.server_spec["max_episode_steps"])
            record(event="done", episode=episode, seed=seed, **r)
            episode += 1
        except catchds.CatchdsError as e:
            # The episode is run again from its seed once the server answers.
            record(event="interrupted", episode=episode, seed=seed, error=f"{type(e).__name__}: {e}")
            time.sleep(0.2)


# ---------------------------------------------------------------- the stack


class Service:
    """One process of the stack, its stderr appended to ``log``."""

    def __init__(self, name: str, argv: list[str], log_path: Path) -> None:
        self.name, self.argv, self.log_path = name, argv, log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0

    def start(self) -> None:
        env = {**os.environ, "NO_COLOR": "1"}
        with self.log_path.open("ab") as err:
            self.proc = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                                         env=env, cwd=ROOT, start_new_session=True)
        self.starts += 1

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        assert self.proc is not None
        os.kill(self.proc.pid, sig)

    def kill(self) -> None:
        self.signal(signal.SIGKILL)
        assert self.proc is not None
        self.proc.wait()

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        try:
            os.kill(self.proc.pid, signal.SIGCONT)
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)


class Monitor:
    """Watches ``right_arm/command`` and ``right_arm/state`` through the router."""

    def __init__(self, session: Any, limits: list[tuple[float, float]]) -> None:
        self.limits = limits
        self.lock = threading.Lock()
        self.commands = 0
        self.states = 0
        self.bad: list[dict[str, Any]] = []
        self.bad_count = 0
        self.last_command_wall = 0.0
        self.last_fresh_command_wall = 0.0
        self.command_times: list[float] = []
        # Commands answering a state more than 100 ms older than the newest one seen (a
        # controller catching up after a stop; the physics refuses them).
        self.stale = 0
        self.newest_state_s = -math.inf
        self.subs = [session.declare_subscriber(KEY_COMMAND, self.on_command),
                     session.declare_subscriber(KEY_STATE, self.on_state)]

    def check(self, q: Any) -> str | None:
        if not isinstance(q, list) or len(q) != len(self.limits):
            return f"q is not a list of {len(self.limits)}: {q!r}"[:200]
        for i, (v, (lo, hi)) in enumerate(zip(q, self.limits)):
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                return f"q[{i}] = {v!r} is not finite"
            if v < lo - LIMIT_TOL_RAD or v > hi + LIMIT_TOL_RAD:
                return f"q[{i}] = {v} outside [{lo}, {hi}]"
        return None

    def on_command(self, sample: Any) -> None:
        import msgpack

        now = time.time()
        m = None
        try:
            m = msgpack.unpackb(sample.payload.to_bytes(), raw=False)
            why = self.check(m.get("q") if isinstance(m, dict) else None)
        except Exception as e:  # noqa: BLE001 - an undecodable command is a bad command
            why = f"undecodable: {e}"
        stamp = m.get("stamp_s") if isinstance(m, dict) else None
        with self.lock:
            self.commands += 1
            self.last_command_wall = now
            self.command_times.append(now)
            if isinstance(stamp, float) and 0.1 < self.newest_state_s - stamp < 5.0:
                self.stale += 1
            elif isinstance(stamp, float) and abs(self.newest_state_s - stamp) <= 0.1:
                # An answer to a current state: one the physics takes.
                self.last_fresh_command_wall = now
            if why is not None:
                self.bad_count += 1
                if len(self.bad) < 20:
                    self.bad.append({"t": now, "why": why})

    def on_state(self, sample: Any) -> None:
        import msgpack

        try:
            stamp = msgpack.unpackb(sample.payload.to_bytes(), raw=False).get("stamp_s")
        except Exception:  # noqa: BLE001 - counted only
            stamp = None
        with self.lock:
            self.states += 1
            if isinstance(stamp, float):
                self.newest_state_s = stamp


def parse_ts(line: str) -> float | None:
    try:
        return datetime.fromisoformat(line.split(" ", 1)[0].replace("Z", "+00:00")).timestamp()
    except ValueError:
        return None


def hold_intervals(physics_log: Path, command_times: list[float]) -> list[tuple[float, float]]:
    """The intervals in which the physics held the arm, from its log and the commands seen.

    A hold starts at a `holds its position` line (the watchdog), or at a reset (`next
    episode`, `reset`: the new episode's arm stands at its initial pose with that pose
    commanded). It ends at the physics' `watchdog released` line, at its restart, or at the
    first command the monitor saw after the start, whichever is first (a command seen may
    still be refused, so this end is never late)."""
    import bisect

    events: list[tuple[float, str]] = []
    for line in physics_log.read_text(errors="replace").splitlines():
        ts = parse_ts(line)
        if ts is None or "catchds_physics" not in line:
            continue
        if "the arm holds its position" in line or "next episode" in line or "service: reset " in line:
            events.append((ts, "start"))
        elif "watchdog released" in line or "physics service up" in line:
            events.append((ts, "end"))
    cmds = sorted(command_times)
    out: list[list[float]] = []
    for ts, kind in sorted(events):
        held = bool(out) and out[-1][0] <= ts < out[-1][1]
        if kind == "start" and not held:
            i = bisect.bisect_right(cmds, ts)
            out.append([ts, cmds[i] if i < len(cmds) else math.inf])
        elif kind == "end" and held:
            out[-1][1] = ts
    return [(a, b) for a, b in out]


def hold_delay_ms(intervals: list[tuple[float, float]], t: float) -> float | None:
    """Delay from `t` to the arm held: 0 if a hold covers `t`, else to the next hold."""
    for a, b in intervals:
        if a <= t < b:
            return 0.0
        if a >= t:
            return (a - t) * 1000.0
    return None


def agent_records(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass  # the last line of a killed agent may be cut
    return out


class Chaos:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.out = Path(args.out).resolve()
        self.out.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.client_cfg = ROOT / "deploy" / "client.json5"
        router_cfg = self.out / "router.json5"
        router_cfg.write_text('{ mode: "router", scouting: { multicast: { enabled: false } } }\n')
        self.agent_log = self.out / "agent.jsonl"
        for p in self.out.glob("*.log"):
            p.unlink()
        if self.agent_log.exists():
            self.agent_log.unlink()
        b = [str(Path(args.bin).resolve())]
        net = ["--zenoh-config", str(self.client_cfg), "--connect", self.endpoint]
        models = ["--models", str(Path(args.models).resolve())]
        self.services = {
            "router": Service("router", b + ["router", "--zenoh-config", str(router_cfg), "--listen", self.endpoint],
                              self.out / "router.log"),
            "physics": Service("physics", b + ["physics", *net, "--clock", "realtime", "--scenario", args.scenario,
                                               "--seed", str(args.seed), "--auto-reset", "0.5", "--log", "info"],
                               self.out / "physics.log"),
            "controller": Service("controller", b + ["controller", *net, *models, "--log", "info"],
                                  self.out / "controller.log"),
            # Env 0 is the agent's; 1 and 2 replay its episodes after the run.
            "gym": Service("gym", b + ["gym", *net, *models, "--envs", str(1 + REPLAY_ENVS), "--no-expert", "--log", "info"],
                           self.out / "gym.log"),
            "agent": Service("agent", [sys.executable, str(Path(__file__).resolve()), "agent", "--connect", self.endpoint,
                                       "--zenoh-config", str(self.client_cfg), "--out", str(self.agent_log),
                                       "--seed", str(args.seed), "--client-id", str(1000 + args.seed)],
                             self.out / "agent.log"),
        }
        self.faults: list[dict[str, Any]] = []
        self.failures: list[str] = []

    # -- the stack -------------------------------------------------------------------------

    def limits(self) -> list[tuple[float, float]]:
        out = subprocess.run([self.args.bin, "kin", "limits", "--json"], check=True, capture_output=True, text=True)
        return [(j["min_rad"], j["max_rad"]) for j in json.loads(out.stdout)["joints"]]

    def session(self) -> Any:
        import zenoh

        conf = zenoh.Config.from_file(str(self.client_cfg))
        conf.insert_json5("connect/endpoints", json.dumps([self.endpoint]))
        return zenoh.open(conf)

    def tokens(self) -> set[str]:
        try:
            return {str(r.ok.key_expr) for r in self.zsession.liveliness().get("catchds/@alive/**", timeout=1.0)
                    if r.ok is not None}
        except Exception:  # noqa: BLE001 - the router may be down
            return set()

    def done_after(self, t: float) -> bool:
        return any(r.get("event") == "done" and r.get("start_t", 0) >= t for r in self.episodes())

    def episodes(self) -> list[dict[str, Any]]:
        """`done` records with the time their episode started (`start_t`)."""
        starts: dict[int, float] = {}
        out = []
        for r in agent_records(self.agent_log):
            if r.get("event") == "start":
                starts[r["episode"]] = r["t"]
            elif r.get("event") == "done":
                out.append({**r, "start_t": starts.get(r["episode"], 0.0)})
        return out

    def wait_back(self, since: float, timeout: float, starting: bool = False) -> float | None:
        """Seconds until every token is visible, a command answering a current state has
        arrived after `since` and the agent has completed an episode started after `since`;
        None on timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for s in self.services.values():
                if not s.running() and starting:
                    tail = s.log_path.read_text(errors="replace")[-1500:]
                    raise RuntimeError(f"{s.name} exited with status {s.proc.returncode if s.proc else None}: {tail}")
                if not s.running():
                    self.failures.append(f"{s.name} exited by itself (status {s.proc.returncode if s.proc else None})")
                    s.start()
            ok = (set(TOKENS.values()) <= self.tokens() and self.monitor.last_fresh_command_wall > since
                  and self.done_after(since))
            if ok:
                return time.time() - since
            time.sleep(0.1)
        return None

    def start(self) -> None:
        self.services["router"].start()
        deadline = time.monotonic() + 30
        while True:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the router is not listening on {self.port}") from None
                time.sleep(0.1)
        self.zsession = self.session()
        self.monitor = Monitor(self.zsession, self.limits())
        for name in ("physics", "controller", "gym", "agent"):
            self.services[name].start()
        t0 = time.time()
        if self.wait_back(t0, self.args.start_timeout, starting=True) is None:
            raise RuntimeError(f"the stack did not come up within {self.args.start_timeout} s "
                               f"(tokens {sorted(self.tokens())}, commands {self.monitor.commands}); logs in {self.out}")
        log(f"stack up in {time.time() - t0:.1f} s on {self.endpoint}")

    def stop_all(self) -> None:
        for name in ("agent", "gym", "controller", "physics", "router"):
            self.services[name].stop()

    # -- the schedule ----------------------------------------------------------------------

    def schedule(self, rng: random.Random) -> Any:
        first = [(s, k) for s in SERVICES for k in KINDS]
        rng.shuffle(first)
        yield from first
        weighted = ["controller"] * 3 + [s for s in SERVICES if s != "controller"]
        while True:
            yield rng.choice(weighted), rng.choice(KINDS)

    def fault(self, service: str, kind: str, rng: random.Random) -> dict[str, Any]:
        s = self.services[service]
        pause = rng.uniform(0.2, 1.5) if kind == "kill" else rng.uniform(0.2, 3.0)
        t = time.time()
        if kind == "kill":
            s.kill()
            time.sleep(pause)
            s.start()
        else:
            s.signal(signal.SIGSTOP)
            time.sleep(pause)
            s.signal(signal.SIGCONT)
        return {"t": t, "resumed": time.time(), "service": service, "kind": kind, "pause_s": round(pause, 3)}

    def run(self) -> dict[str, Any]:
        rng = random.Random(self.args.seed)
        self.start()
        t_end = time.monotonic() + self.args.duration
        for service, kind in self.schedule(rng):
            if time.monotonic() >= t_end:
                break
            f = self.fault(service, kind, rng)
            # Back: what happens after the restart or SIGCONT (a command in flight at the
            # signal, or a woken controller's stale answers, does not count).
            back = self.wait_back(f["resumed"], self.args.recover_timeout)
            back = None if back is None else back + (f["resumed"] - f["t"])
            f["recovered_s"] = None if back is None else round(back, 3)
            if back is None:
                self.failures.append(f"{service} {kind} at {f['t']:.3f}: not back within {self.args.recover_timeout} s")
            self.faults.append(f)
            log(f"{len(self.faults):3} {kind:4} {service:10} paused {f['pause_s']:.2f} s, back in "
                f"{'-' if back is None else f'{back:.1f}'} s")
            time.sleep(rng.uniform(1.0, 4.0))
        self.services["agent"].stop()
        return self.report()

    # -- the figures -----------------------------------------------------------------------

    def report(self) -> dict[str, Any]:
        with self.monitor.lock:
            command_times = list(self.monitor.command_times)
        intervals = hold_intervals(self.out / "physics.log", command_times)
        holds = []
        for f in self.faults:
            if f["service"] in ("controller", "router"):
                d = hold_delay_ms(intervals, f["t"])
                f["hold_ms"] = None if d is None else round(d, 3)
                if d is None or d > HOLD_LIMIT_MS:
                    self.failures.append(f"{f['service']} {f['kind']} at {f['t']:.3f}: hold after {d} ms")
                if d is not None:
                    holds.append(d)
        if self.monitor.bad_count:
            self.failures.append(f"{self.monitor.bad_count} bad commands, e.g. {self.monitor.bad[:3]}")
        if self.monitor.commands == 0:
            self.failures.append("the monitor saw no command")
        episodes = self.account()
        return {
            "seed": self.args.seed,
            "duration_s": self.args.duration,
            "scenario": self.args.scenario,
            "faults": len(self.faults),
            "faults_by_kind": {f"{s} {k}": sum(1 for f in self.faults if (f["service"], f["kind"]) == (s, k))
                               for s in SERVICES for k in KINDS},
            "recovered_s_p50": percentile([f["recovered_s"] for f in self.faults if f["recovered_s"] is not None], 50),
            "recovered_s_p100": percentile([f["recovered_s"] for f in self.faults if f["recovered_s"] is not None], 100),
            "commands": {"seen": self.monitor.commands, "bad": self.monitor.bad_count, "examples": self.monitor.bad,
                         "states_seen": self.monitor.states, "stale_on_the_wire": self.monitor.stale},
            "hold_ms": {"count": len(holds), "p50": percentile(holds, 50), "p100": percentile(holds, 100),
                        "limit": HOLD_LIMIT_MS},
            "episodes": episodes,
            "fault_log": self.faults,
            "failures": self.failures,
            "pass": not self.failures,
        }

    def account(self) -> dict[str, Any]:
        import catchds

        records = agent_records(self.agent_log)
        open_starts: dict[int, dict[str, Any]] = {}
        started = interrupted = 0
        unended = []
        for r in records:
            ev = r.get("event")
            if ev == "start":
                if r["episode"] in open_starts:
                    unended.append(open_starts[r["episode"]])
                started += 1
                open_starts[r["episode"]] = r
            elif ev in ("done", "interrupted"):
                open_starts.pop(r["episode"], None)
                interrupted += ev == "interrupted"
        # The run ends with the agent stopped mid-episode: its last start has no end.
        agent_kills = sum(1 for f in self.faults if f["service"] == "agent" and f["kind"] == "kill")
        unended += list(open_starts.values())
        if len(unended) > agent_kills + 1:
            self.failures.append(f"{len(unended)} episodes started and never ended, {agent_kills} agent kills")
        done = [r for r in records if r.get("event") == "done"]
        episodes_done = [r["episode"] for r in done]
        if len(set(episodes_done)) != len(episodes_done):
            self.failures.append("an episode was completed twice")
        if not done:
            self.failures.append("the agent completed no episode")
        # The replay needs only the router and the gym server: the rest stops, so the two
        # replaying envs have the cores.
        for name in ("physics", "controller"):
            self.services[name].stop()
        mismatched = []

        def replay(part: int) -> None:
            env = catchds.CatchEnv(connect=self.endpoint, zenoh_config=self.client_cfg, env_id=str(1 + part),
                                   timeout=30, client_id=2000 + part)
            for r in done[part::REPLAY_ENVS]:
                try:
                    again = run_episode(env, r["seed"], env.server_spec["max_episode_steps"])
                except catchds.CatchdsError as e:
                    again = {"error": f"{type(e).__name__}: {e}"}
                if "error" in again or (again["steps"], again["return"], again["outcome"]) != (
                        r["steps"], r["return"], r["outcome"]):
                    mismatched.append({"seed": r["seed"], "kept": r, "replayed": again})
            env.close()

        t_replay = time.monotonic()
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(REPLAY_ENVS) as pool:
            list(pool.map(replay, range(REPLAY_ENVS)))
        log(f"replayed {len(done)} episodes in {time.monotonic() - t_replay:.0f} s")
        if mismatched:
            self.failures.append(f"{len(mismatched)} completed episodes replay differently, e.g. {mismatched[0]}")
        return {"started": started, "completed": len(done), "interrupted": interrupted,
                "unended": len(unended), "agent_kills": agent_kills,
                "replayed_identical": len(done) - len(mismatched), "mismatched": len(mismatched)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], prog="deploy/chaos.sh")
    sub = p.add_subparsers(dest="cmd")
    a = sub.add_parser("agent", help="the RL client (started by the run)")
    a.add_argument("--connect", required=True)
    a.add_argument("--zenoh-config", required=True)
    a.add_argument("--out", required=True)
    a.add_argument("--seed", type=int, default=1)
    a.add_argument("--client-id", type=int, required=True)
    a.add_argument("--timeout", type=float, default=5.0)
    p.add_argument("--bin", default=None, help="the catchds binary (default: target/release/catchds, else target/debug)")
    p.add_argument("--duration", type=float, default=600.0, help="seconds of faults (default 600)")
    p.add_argument("--seed", type=int, default=1, help="seed of the schedule and of the agent (default 1)")
    p.add_argument("--scenario", default="throw", help="the physics service's scene (default throw)")
    p.add_argument("--models", default=str(ROOT / "target" / "models"), help="model dir (default target/models)")
    p.add_argument("--out", default=None, help="logs and report.json (default: a new dir under $TMPDIR)")
    p.add_argument("--recover-timeout", type=float, default=30.0, help="seconds a fault may take to recover (default 30)")
    p.add_argument("--start-timeout", type=float, default=300.0,
                   help="seconds for the stack to come up (the first start may train the models; default 300)")
    args = p.parse_args()
    if args.cmd == "agent":
        return agent(args)
    if args.duration <= 0 or not math.isfinite(args.duration):
        p.error(f"--duration {args.duration}: give a positive number of seconds")
    if args.bin is None:
        found = [b for b in (ROOT / "target" / "release" / "catchds", ROOT / "target" / "debug" / "catchds") if b.exists()]
        if not found:
            p.error("no catchds binary in target/: build one (cargo build --release) or give --bin")
        args.bin = str(found[0])
    if args.out is None:
        import tempfile

        args.out = tempfile.mkdtemp(prefix="catchds-chaos.")
    chaos = Chaos(args)
    log(f"{args.bin}, {args.duration:g} s of faults, seed {args.seed}; logs in {chaos.out}")
    try:
        report = chaos.run()
    except RuntimeError as e:
        log(str(e))
        chaos.stop_all()
        return 2
    finally:
        chaos.stop_all()
    (chaos.out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    h = report["hold_ms"]
    e = report["episodes"]
    log(f"{report['faults']} faults; commands {report['commands']['seen']} seen, {report['commands']['bad']} bad; "
        f"hold p50 {h['p50']} ms, p100 {h['p100']} ms over {h['count']}; episodes {e['completed']} completed, "
        f"{e['interrupted']} interrupted, {e['replayed_identical']} replayed identically, {e['mismatched']} differ")
    for f in report["failures"]:
        log(f"FAILED: {f}")
    print(json.dumps({k: v for k, v in report.items() if k != "fault_log"}))
    return 0 if report["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
