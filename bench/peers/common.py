"""Shared helpers of the peer benchmarks: reading catchds CSVs, finite-difference
velocities exactly as catchds derives them, and running the catchds CLI."""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def catchds_bin() -> str:
    """The release binary (built by `cargo build --release` / `make bench-peers`)."""
    path = os.environ.get("CATCHDS_BIN", str(ROOT / "target" / "release" / "catchds"))
    if not Path(path).exists():
        raise SystemExit(f"{path} not found: run `cargo build --release` first (or set CATCHDS_BIN)")
    return path


def run_catchds(*args: str) -> dict:
    out = subprocess.run([catchds_bin(), *args, "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def read_demos(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """`demo,t,x,y` CSV → [(t, X)] per demo, in file order."""
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    demos = []
    for k in dict.fromkeys(data[:, 0]):
        rows = data[data[:, 0] == k]
        demos.append((rows[:, 1], rows[:, 2:]))
    return demos


def velocities(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Second-order central differences inside, one-sided at the ends (as catchds)."""
    return np.gradient(x, t, axis=0, edge_order=1)
