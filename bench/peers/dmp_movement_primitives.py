#!/usr/bin/env python3
"""DMP step speed, side by side: movement-primitives' `DMP.step` against `catchds bench dmp`,
same sizes (dims × basis functions per dimension, 7 × 30 and 6 × 30 by default), same
synthetic demonstration (1 s minimum jerk plus a sin² bump per dimension, 1 kHz), same step
Δt = 2 ms, in the same run. Prints JSON with both step times and the ratio theirs / ours.

One call of `DMP.step` with dt = int_dt is one integration step of the whole n_dims system
with its forcing term, as one `Dmp::step` in catchds. The ratio uses movement-primitives'
Cython Euler step ("euler-cython", the same one-evaluation integrator class as catchds'
semi-implicit Euler); its default "rk4-cython" (four evaluations) is reported beside it.
Both sides restart a motion every 1.5 durations, so the phase never decays into subnormals;
both report the median of --repeat runs.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from movement_primitives import __version__ as mp_version
from movement_primitives.dmp import DMP

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_catchds  # noqa: E402

DT_S = 0.002


def demo(dims: int) -> tuple[np.ndarray, np.ndarray]:
    """The demonstration `catchds bench dmp` learns from (src/cli/bench/dmp.rs)."""
    t = np.linspace(0.0, 1.0, 1001)
    s = t / t[-1]
    shape = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    j = np.arange(dims)
    x0, g = 0.1 * j, 0.3 + 0.05 * j
    y = x0 + (g - x0) * shape[:, None] + 0.05 * (j + 1.0) * np.sin(np.pi * t)[:, None] ** 2
    return t, y


def time_theirs(dims: int, basis: int, steps: int, step_function: str) -> float:
    """µs per `DMP.step` call over `steps` calls."""
    t, y = demo(dims)
    dmp = DMP(n_dims=dims, execution_time=1.0, dt=DT_S, n_weights_per_dim=basis, int_dt=DT_S)
    dmp.imitate(t, y)
    dmp.configure(start_y=y[0], goal_y=y[-1])
    per_motion = int(np.ceil(1.5 / DT_S))
    start, zero = y[0].copy(), np.zeros(dims)
    dmp.reset()
    cur, curd = start, zero
    t0 = time.perf_counter()
    for i in range(steps):
        if i % per_motion == 0:
            dmp.reset()
            cur, curd = start, zero
        cur, curd = dmp.step(cur, curd, step_function=step_function)
    el = time.perf_counter() - t0
    if not np.all(np.isfinite(cur)):
        raise SystemExit(f"movement-primitives diverged at {dims}x{basis} ({step_function})")
    return el * 1e6 / steps


def check_one_substep(dims: int, basis: int) -> None:
    """With dt = int_dt, one `step` is one Euler step: the Cython and Python steps agree."""
    t, y = demo(dims)
    out = []
    for fn in ("euler", "euler-cython"):
        dmp = DMP(n_dims=dims, execution_time=1.0, dt=DT_S, n_weights_per_dim=basis, int_dt=DT_S)
        dmp.imitate(t, y)
        dmp.configure(start_y=y[0], goal_y=y[-1])
        dmp.reset()
        cur, curd = y[0].copy(), np.zeros(dims)
        for _ in range(50):
            cur, curd = dmp.step(cur, curd, step_function=fn)
        out.append(cur)
    if not np.allclose(out[0], out[1], rtol=1e-9, atol=1e-12):
        raise SystemExit("euler and euler-cython disagree: the step is not what this benchmark assumes")


def median(v: list[float]) -> float:
    return float(np.median(np.asarray(v)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="7x30,6x30", help="comma-separated DIMSxBASIS")
    ap.add_argument("--steps", type=int, default=20000, help="movement-primitives steps per run")
    ap.add_argument("--catchds-steps", type=int, default=100000, help="catchds steps per run")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    rows = []
    for size in args.sizes.split(","):
        dims, basis = (int(v) for v in size.lower().split("x"))
        check_one_substep(dims, basis)
        euler = [time_theirs(dims, basis, args.steps, "euler-cython") for _ in range(args.repeat)]
        rk4 = [time_theirs(dims, basis, args.steps, "rk4-cython") for _ in range(args.repeat)]
        ours = run_catchds("bench", "dmp", "--dims", str(dims), "--basis", str(basis),
                           "--steps", str(args.catchds_steps))
        theirs = median(euler)
        rows.append({
            "dims": dims,
            "basis": basis,
            "movement_primitives": {"step_us": theirs, "step_us_rk4": median(rk4), "steps": args.steps,
                                    "step_function": "euler-cython"},
            "catchds": {"step_us": ours["step_us"], "steps": ours["steps"]},
            "ratio": theirs / ours["step_us"],
            "ratio_rk4": median(rk4) / ours["step_us"],
        })
    print(json.dumps({"movement_primitives_version": mp_version, "dt_s": DT_S, "sizes": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
