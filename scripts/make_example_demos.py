#!/usr/bin/env python3
"""Writes data/example_demos.csv: a small synthetic 2-D demonstration set for the README's
first command (`catchds train ds`). Five curved reaching motions into the origin (units: mm),
200 samples over 2 s each, with a bell-shaped speed profile and a little sensor noise.
Deterministic for --seed (default 7).
"""
from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--out", default="data/example_demos.csv")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    t = np.linspace(0.0, 2.0, 200)
    s = t / 2.0
    phase = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum-jerk progress 0 → 1
    rows = []
    for k in range(5):
        start = np.array([-80.0 + rng.normal(0, 8), 40.0 + rng.normal(0, 8)])
        bend = 35.0 + rng.normal(0, 5)
        x = start[0] * (1 - phase)
        y = start[1] * (1 - phase) + bend * np.sin(np.pi * phase)
        noise = rng.normal(0, 0.05, size=(2, t.size))
        noise[:, -1] = 0.0
        for i in range(t.size):
            rows.append(f"{k},{t[i]:.6f},{x[i] + noise[0, i]:.6f},{y[i] + noise[1, i]:.6f}")
    with open(args.out, "w", encoding="ascii") as f:
        f.write("demo,t,x,y\n" + "\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
