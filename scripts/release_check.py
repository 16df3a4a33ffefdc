"""The release binary, checked the way a user runs it (`make release-check`, part of `make test`).

`cargo test` builds the debug profile, but `cargo run --release -- demo` is the main job, and
the release profile has once been miscompiled where the debug one was right (the ball
smoother's covariance symmetrisation; see controller/src/object/smoother.rs). So this trains
every model afresh with the release binary and checks it against floors: the issue's
figures where the catcher meets them, and far below them (a third, a half) where it does
not yet, low enough for seed noise but not for a broken build:

* `bench ball`, default ball: the learned model's 0.4 s error <= 2 cm, and below the parabola's;
* `bench ball`, beach ball: the learned model beats the parabola at 0.4 s by >= 2x;
* `demo` (seed 1, 200 trials per scene, about two minutes) throw / slope / wire: the catch
  rates of the README's table, and the throw's share of uncatchable throws left alone, less
  two binomial standard deviations at their counts (the spread a different set of seeds
  gives); timing p95 <= 40 ms on the throw scene; every trial reported.

Usage: python scripts/release_check.py --bin target/release/catchds [--work target/release-check]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

BEACH = "radius=0.2,mass=0.1,drag=0.47"

# The README's seed-1 rates (200 trials per scene, the palm's skin on): caught of catchable.
RATES = {"throw": 107 / 140, "slope": 85 / 117, "wire": 122 / 200}
# And the uncatchable throws left alone.
REJECTED = 58 / 60


def floor(rate: float, n: int) -> float:
    """The rate less two binomial standard deviations at n trials."""
    return rate - 2.0 * (rate * (1.0 - rate) / n) ** 0.5


def run_json(cmd: list[str]) -> dict:
    print("$", " ".join(cmd), flush=True)
    out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True)
    return json.loads(out.stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", type=Path, default=Path("target/release/catchds"))
    ap.add_argument("--work", type=Path, default=Path("target/release-check"))
    ap.add_argument("--trials", type=int, default=200)
    args = ap.parse_args()
    if not args.bin.is_file():
        print(f"release_check: no binary at {args.bin}; run `cargo build --release` first", file=sys.stderr)
        return 2
    models = args.work / "models"
    shutil.rmtree(models, ignore_errors=True)
    models.mkdir(parents=True)
    quiet = ["--log", "warn"]
    failures: list[str] = []

    def check(ok: bool, what: str) -> None:
        print(("  ok    " if ok else "  FAIL  ") + what, flush=True)
        if not ok:
            failures.append(what)

    tennis = run_json([str(args.bin), "bench", "ball", "--json", *quiet])
    lt, pt = tennis["learned"]["err_m_0.4"], tennis["parabola"]["err_m_0.4"]
    check(lt <= 0.02, f"tennis ball: learned 0.4 s error {lt * 1e3:.1f} mm <= 20 mm")
    check(lt < pt, f"tennis ball: learned {lt * 1e3:.1f} mm < parabola {pt * 1e3:.1f} mm")

    beach = run_json([str(args.bin), "bench", "ball", "--object", BEACH, "--json", *quiet])
    lb, pb = beach["learned"]["err_m_0.4"], beach["parabola"]["err_m_0.4"]
    check(pb >= 2.0 * lb, f"beach ball: parabola {pb * 1e3:.0f} mm >= 2 x learned {lb * 1e3:.0f} mm")

    demo = run_json(
        [str(args.bin), "demo", "--scenario", "all", "--trials", str(args.trials), "--seed", "1"]
        + ["--models", str(models), "--json", *quiet]
    )["scenarios"]
    for scene in ("throw", "slope", "wire"):
        s = demo[scene]
        check(s["trials"] == args.trials, f"{scene}: {s['trials']} of {args.trials} trials reported")
    for scene, rate in RATES.items():
        s = demo[scene]
        n = s["catchable"]
        got = s["caught_catchable"] / n if n else 0.0
        low = floor(rate, n) if n else 1.0
        check(got >= low, f"{scene}: caught {s['caught_catchable']} of {n} catchable, {got:.1%} (>= {low:.1%})")
    t = demo["throw"]
    uncatchable = t["trials"] - t["catchable"]
    left = t["rejected_correctly"] / uncatchable if uncatchable else 0.0
    low = floor(REJECTED, uncatchable) if uncatchable else 1.0
    check(left >= low, f"throw: rejected {t['rejected_correctly']} of {uncatchable} uncatchable, {left:.1%} (>= {low:.1%})")
    check(
        t["timing_error_ms_p95"] is not None and t["timing_error_ms_p95"] <= 40.0,
        f"throw: timing error p95 {t['timing_error_ms_p95']} ms <= 40 ms",
    )

    if failures:
        print(f"release_check: {len(failures)} check(s) failed", file=sys.stderr)
        return 1
    print("release_check: the release binary trains and catches as it should")
    return 0


if __name__ == "__main__":
    sys.exit(main())
