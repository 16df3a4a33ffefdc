#!/usr/bin/env python3
"""EM speed and fit, side by side: scikit-learn's GaussianMixture against
`catchds bench gmm`, same data (LASA GShape as [x, y, ẋ, ẏ]: 7 × 1000 points, 4-D), same K,
same number of iterations (tol = 0: no early stop). Prints JSON with both and the ratio.

scikit-learn's per-iteration time is (t(1 + N iterations) − t(1 iteration)) / N, which
removes its k-means initialisation; the best of --repeat runs is kept for both sides.
For a fair numpy, run with OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE unset (make bench-peers does).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, read_demos, run_catchds, velocities  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lasa", default=str(ROOT / "target" / "lasa"), help="LASA CSV directory (make lasa)")
    ap.add_argument("--shape", default="GShape")
    ap.add_argument("--k", type=int, default=6)
    ap.add_argument("--iters", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    demos = read_demos(Path(args.lasa) / f"{args.shape}.csv")
    X = np.vstack([np.hstack([x, velocities(t, x)]) for t, x in demos])
    with tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False) as f:
        np.savetxt(f, X, delimiter=",", header="x,y,vx,vy", comments="", fmt="%.17g")
        data_path = f.name

    warnings.filterwarnings("ignore", category=ConvergenceWarning)

    def sk_fit(iters: int) -> tuple[float, GaussianMixture]:
        g = GaussianMixture(args.k, covariance_type="full", max_iter=iters, tol=0.0, random_state=args.seed)
        t0 = time.perf_counter()
        g.fit(X)
        return time.perf_counter() - t0, g

    sk_us = []
    for _ in range(args.repeat):
        t1, _ = sk_fit(1)
        tn, g = sk_fit(1 + args.iters)
        sk_us.append((tn - t1) / args.iters * 1e6)
    sk_ll = float(g.score(X))

    ours = [run_catchds("bench", "gmm", "--data", data_path, "--k", str(args.k), "--iters", str(args.iters),
                        "--seed", str(args.seed)) for _ in range(args.repeat)]
    best = min(ours, key=lambda r: r["em_iter_us"])
    Path(data_path).unlink()
    out = {
        "data": {"shape": args.shape, "n": int(X.shape[0]), "d": int(X.shape[1]), "k": args.k, "iters": args.iters},
        "sklearn": {"em_iter_us": min(sk_us), "loglik_per_sample": sk_ll},
        "catchds": {"em_iter_us": best["em_iter_us"], "loglik_per_sample": best["loglik_per_sample"]},
        "speedup": min(sk_us) / best["em_iter_us"],
        "loglik_rel_diff": abs(best["loglik_per_sample"] - sk_ll) / abs(sk_ll),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
