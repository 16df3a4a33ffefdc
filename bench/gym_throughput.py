"""Throughput of the gym env: in this process (the native module), and from a separate
Python process to a `catchds gym` server.

First the in-process rows: 1 env and the vector env at each size, with the Rust env's own
time beside (the same `timing` the server reports) and the overhead per step beyond it.
Then starts `catchds gym` (release binary preferred; or use --connect to measure a running
server; --no-zenoh skips this part) and measures, on the same server in the same run:

- **1 env** (`CatchEnv.step` one query per step): Python steps/s, the Rust-side time per
  step that the server reports (`physics_us`: the 20 physics steps; `env_us`: everything
  the env does), and the bridge's own overhead per step = wall time per step − `env_us`
  (Python client + Zenoh round trip + codec + server dispatch).
- **peer**: a plain Python Zenoh queryable that busy-waits as long as the env's Rust
  work, queried the same way: the Zenoh + OS floor of a round trip on this machine, beside
  the bridge's overhead.
- **OS floor**: a 1-byte ping-pong between two processes over a Unix socket pair (free,
  and pinned to one CPU): the cost of the wake-ups any cross-process round trip pays.
- **vector env** (`CatchVectorEnv.step`, one batch query per step) for 1..64 envs:
  env-steps/s (autoresets included), its ratio to the 1-env rate with resets, the Rust
  time per env-step (resets included), and the overhead per env-step = wall time per
  env-step − `env_us` / (threads the server used) (what is left after perfectly parallel
  env work).

Steps and resets are timed apart (a reset copies a settled world and sets the scene up), so
the "with resets" column depends on how long episodes last (zero actions: the throw scene's
ball lands after ~1.4 s = 70 steps).

    python bench/gym_throughput.py                 # starts target/release/catchds gym
    python bench/gym_throughput.py --json
    python bench/gym_throughput.py --connect tcp/127.0.0.1:7447 --envs 1,16,64
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bridge" / "python"))

import catchds  # noqa: E402
import catchds.testing  # noqa: E402
from catchds.testing import GymServer  # noqa: E402


def single(env: catchds.CatchEnv, steps: int) -> dict[str, Any]:
    """One env, one request per step (a query to a server, or a call in this process)."""
    action = np.zeros(16, np.float32)
    env.reset(seed=1)
    for _ in range(50):  # warm up (queriers, caches)
        _, _, te, tr, _ = env.step(action)
        if te or tr:
            env.reset()
    step_wall = reset_wall = 0.0
    physics = env_us = server_us = 0.0
    resets = 0
    for _ in range(steps):
        t0 = time.perf_counter()
        _, _, te, tr, _ = env.step(action)
        step_wall += time.perf_counter() - t0
        t = env.last_timing
        physics += t["physics_us"]
        env_us += t["env_us"]
        server_us += t["server_us"]
        if te or tr:
            t0 = time.perf_counter()
            env.reset()
            reset_wall += time.perf_counter() - t0
            resets += 1
    env.close()
    per_step_us = step_wall / steps * 1e6
    return {
        "steps": steps,
        "resets": resets,
        "steps_per_s": steps / step_wall,
        "steps_per_s_with_resets": steps / (step_wall + reset_wall),
        "wall_us_per_step": per_step_us,
        "physics_us_per_step": physics / steps,
        "env_us_per_step": env_us / steps,
        "server_us_per_step": server_us / steps,
        "overhead_us_per_step": per_step_us - env_us / steps,
        "reset_ms": reset_wall / max(resets, 1) * 1e3,
    }


PEER = """
import sys, time, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"peer"')
c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("listen/endpoints", '["tcp/127.0.0.1:' + sys.argv[1] + '"]')
s = zenoh.open(c)
busy = float(sys.argv[2]) * 1e-6
reply = b"x" * int(sys.argv[3])  # about a Transition, or a batch reply
def cb(query):
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < busy:
        pass
    query.reply("bench/peer", reply)
q = s.declare_queryable("bench/peer", cb)
print("up", flush=True)
sys.stdin.read()
"""


def zenoh_floor(busy_us: float, n: int, reply_bytes: int = 700, request_bytes: int = 200) -> dict[str, Any]:
    """The peer of the 1-env figure: a plain Python zenoh queryable that busy-waits as long
    as the env's Rust work and replies ~700 bytes, queried by a plain Python zenoh client in
    the same way. What it measures beyond `busy_us` is the Zenoh + OS floor of a round trip
    on this machine, which the bridge's overhead cannot go below."""
    import subprocess

    import zenoh

    port = catchds.testing.free_port()
    peer = subprocess.Popen(
        [sys.executable, "-c", PEER, str(port), str(busy_us), str(reply_bytes)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )
    try:
        assert peer.stdout is not None and peer.stdout.readline().strip() == b"up"
        c = zenoh.Config()
        c.insert_json5("mode", '"client"')
        c.insert_json5("scouting/multicast/enabled", "false")
        c.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        s = zenoh.open(c)
        q = s.declare_querier("bench/peer", timeout=5.0)
        payload = b"y" * request_bytes
        for _ in range(50):
            for _ in q.get(payload=payload):
                break
        t0 = time.perf_counter()
        for _ in range(n):
            for _ in q.get(payload=payload):
                break
        wall_us = (time.perf_counter() - t0) / n * 1e6
        s.close()
    finally:
        peer.kill()
        peer.wait()
    return {"busy_us": busy_us, "wall_us_per_query": wall_us, "overhead_us_per_query": wall_us - busy_us}


def os_floor(n: int = 5000) -> dict[str, Any]:
    """The OS floor under any cross-process round trip: a 1-byte ping-pong between two
    processes over a Unix socket pair, once with the processes free to run on any CPU (as
    the bench's client and server are) and once both pinned to one CPU. On a VM the first
    is dominated by waking a thread on the other (idle) virtual CPU."""
    import socket

    def pingpong(pin: bool) -> float:
        a, b = socket.socketpair()
        pid = os.fork()
        if pid == 0:  # the echo process
            a.close()
            if pin:
                os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
            while True:
                d = b.recv(16)
                if not d:
                    os._exit(0)
                b.send(d)
        b.close()
        old = os.sched_getaffinity(0)
        if pin:
            os.sched_setaffinity(0, {min(old)})
        try:
            for _ in range(200):
                a.send(b"x")
                a.recv(16)
            t0 = time.perf_counter()
            for _ in range(n):
                a.send(b"x")
                a.recv(16)
            return (time.perf_counter() - t0) / n * 1e6
        finally:
            os.sched_setaffinity(0, old)
            a.close()
            os.waitpid(pid, 0)

    return {"pingpong_us": pingpong(False), "pingpong_us_one_cpu": pingpong(True)}


def vector(vec: catchds.CatchVectorEnv, batches: int, threads: int) -> dict[str, Any]:
    """n envs, one batch per step (autoreset inside the batch)."""
    n = vec.num_envs
    actions = np.zeros((n, 16), np.float32)
    vec.reset(seed=1)
    for _ in range(10):
        vec.step(actions)
    wall = env_us = physics = server_us = 0.0
    for _ in range(batches):
        t0 = time.perf_counter()
        vec.step(actions)
        wall += time.perf_counter() - t0
        t = vec.last_timing
        env_us += t["env_us"]
        physics += t["physics_us"]
        server_us += t["server_us"]
    vec.close()
    env_steps = n * batches
    parallel = max(1, int(vec.last_timing.get("threads", min(n, threads))))
    return {
        "envs": n,
        "batches": batches,
        "env_steps_per_s": env_steps / wall,
        "wall_us_per_env_step": wall / env_steps * 1e6,
        "env_us_per_env_step": env_us / env_steps,
        "physics_us_per_env_step": physics / env_steps,
        "server_us_per_batch": server_us / batches,
        "threads": parallel,
        "overhead_us_per_env_step": (wall * 1e6 - env_us / parallel) / env_steps,
    }


def asynchronous(n: int, batch: int, env_steps: int, threads: int) -> dict[str, Any]:
    """EnvPool's loop in this process: ``recv`` the first ``batch`` envs that are ready,
    ``send`` them their actions, while the other envs step."""
    vec = catchds.CatchVectorEnv(num_envs=n, batch_size=batch, threads=threads)
    actions = np.zeros((batch, 16), np.float32)
    vec.async_reset(seed=1)
    done, t0 = 0, None
    while done < env_steps:
        _, _, _, _, info = vec.recv()
        ids = info["env_id"]
        vec.send(actions[: len(ids)], ids)
        if t0 is None:  # the resets' batch is the warm-up
            t0 = time.perf_counter()
            continue
        done += len(ids)
    wall = time.perf_counter() - t0
    vec.close()
    return {"envs": n, "batch_size": batch, "env_steps": done, "env_steps_per_s": done / wall}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", help="measure a running server instead of starting one")
    p.add_argument("--envs", default="1,2,4,8,16,32,64", help="vector env sizes")
    p.add_argument("--steps", type=int, default=3000, help="single-env steps")
    p.add_argument("--env-steps", type=int, default=6400, help="env-steps per vector size")
    p.add_argument("--threads", type=int, default=2, help="the server's --threads")
    p.add_argument("--json", action="store_true")
    p.add_argument("--no-zenoh", action="store_true", help="only the in-process rows")
    a = p.parse_args()
    sizes = [int(s) for s in a.envs.split(",")]
    # In this process: the native module, no server.
    local = single(catchds.CatchEnv(), a.steps)
    local_rows = []
    for n in sizes:
        r = vector(catchds.CatchVectorEnv(num_envs=n, threads=a.threads), max(20, a.env_steps // n), a.threads)
        r["ratio_to_single"] = r["env_steps_per_s"] / local["steps_per_s_with_resets"]
        local_rows.append(r)
    n_max = max(sizes)
    pooled = [asynchronous(n_max, b, a.env_steps, a.threads) for b in sorted({max(1, n_max // 4), max(1, n_max // 2)})]
    out: dict[str, Any] = {
        "cpus": os.cpu_count(),
        "load_avg": os.getloadavg(),
        "in_process": {"single": local, "vector": local_rows, "send_recv": pooled},
    }
    if not a.no_zenoh:
        server = None
        if a.connect:
            endpoint = a.connect
        else:
            server = GymServer(
                envs=max(sizes + [1]) + 1,
                args=["--no-expert", "--threads", str(a.threads), "--idle-timeout", "600"],
                prefer="release",
            ).start()
            endpoint = server.endpoint
        try:
            one = single(catchds.CatchEnv(connect=endpoint, env_id=str(max(sizes + [1]))), a.steps)
            floor = zenoh_floor(one["env_us_per_step"], min(a.steps, 2000))
            floor.update(os_floor())
            rows = []
            for n in sizes:
                r = vector(catchds.CatchVectorEnv(num_envs=n, connect=endpoint), max(20, a.env_steps // n), a.threads)
                # Both include the resets (autoreset inside the batch; reset() for the single env).
                r["ratio_to_single"] = r["env_steps_per_s"] / one["steps_per_s_with_resets"]
                # The row's floor: a plain peer doing the batch's work spread over its threads
                # and replying a batch's bytes (about 250 per env), queried as often.
                f = zenoh_floor(
                    r["env_us_per_env_step"] * n / r["threads"], min(r["batches"], 400), 250 * n, 60 + 120 * n
                )
                r["floor_us_per_env_step"] = f["overhead_us_per_query"] / n
                rows.append(r)
        finally:
            if server is not None:
                server.stop()
        one["overhead_to_floor"] = one["overhead_us_per_step"] / floor["overhead_us_per_query"]
        out.update(
            {
                "binary": str(server.binary) if server else None,
                "zenoh": {"single": one, "vector": rows},
                "zenoh_floor": floor,
            }
        )
    if a.json:
        print(json.dumps(out, indent=2))
        return

    def table(one: dict[str, Any], rows: list[dict[str, Any]], what: str) -> None:
        print(
            f"{what}, 1 env: {one['steps_per_s']:.0f} steps/s ({one['steps_per_s_with_resets']:.0f} with resets, "
            f"{one['reset_ms']:.2f} ms per reset); per step {one['wall_us_per_step']:.1f} us wall = "
            f"{one['env_us_per_step']:.1f} us Rust env ({one['physics_us_per_step']:.1f} physics) + "
            f"{one['overhead_us_per_step']:.1f} us overhead"
        )
        floor = "floor" in str(rows[0].keys()) if rows else False
        print(
            f"{'envs':>5} {'env-steps/s':>12} {'x 1 env':>9} {'wall us/es':>11} {'rust us/es':>11} {'overhead us/es':>15}"
            + (f" {'zenoh floor us/es':>18}" if floor else "")
        )
        for r in rows:
            print(
                f"{r['envs']:>5} {r['env_steps_per_s']:>12.0f} {r['ratio_to_single']:>9.2f} "
                f"{r['wall_us_per_env_step']:>11.1f} {r['env_us_per_env_step']:>11.1f} {r['overhead_us_per_env_step']:>15.1f}"
                + (f" {r['floor_us_per_env_step']:>18.1f}" if floor else "")
            )

    table(out["in_process"]["single"], out["in_process"]["vector"], "in process")
    for r in out["in_process"]["send_recv"]:
        print(
            f"in process, send/recv: {r['envs']} envs, batches of {r['batch_size']}: "
            f"{r['env_steps_per_s']:.0f} env-steps/s"
        )
    if "zenoh" in out:
        one, floor = out["zenoh"]["single"], out["zenoh_floor"]
        table(one, out["zenoh"]["vector"], "over Zenoh")
        print(
            f"peer (plain Python zenoh queryable busy {floor['busy_us']:.0f} us): {floor['wall_us_per_query']:.0f} us "
            f"per query = {floor['overhead_us_per_query']:.0f} us Zenoh + OS floor on this machine; the bridge's "
            f"overhead is {one['overhead_to_floor']:.2f}x that floor"
        )
        print(
            f"OS floor: a 1-byte ping-pong between two processes takes {floor['pingpong_us']:.0f} us "
            f"({floor['pingpong_us_one_cpu']:.0f} us with both on one CPU)"
        )
    print(f"(load average {out['load_avg'][0]:.2f} on {out['cpus']} cpus)")

if __name__ == "__main__":
    main()
