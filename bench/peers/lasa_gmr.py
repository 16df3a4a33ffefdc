#!/usr/bin/env python3
"""The unconstrained GMR DS peer on the LASA set, beside `catchds bench lasa`.

Peer: scikit-learn GaussianMixture (full covariances, K components, random_state = seed) on
the joint samples [x; ẋ] of each shape, then GMR conditioning E[ẋ | x] (Eq. 1 with no
stability constraint). Its metrics are computed here with the definitions of
`catchds_controller::metrics::lasa_scores` (vrmse, demo_converged, grid_converged, dtwd,
sea). In the same run, `catchds bench lasa --method seds` and `--method gmr` are run on the
same CSVs; the JSON printed holds all three and the ratios the issue's figures speak of.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.special import logsumexp
from sklearn.mixture import GaussianMixture

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, read_demos, run_catchds, velocities  # noqa: E402

TOL = 1.0  # converged within 1 mm


class Gmr:
    """E[y | x] of a fitted joint mixture, vectorised over rows of x."""

    def __init__(self, g: GaussianMixture, d: int) -> None:
        self.mu_x = g.means_[:, :d]
        self.mu_y = g.means_[:, d:]
        sxx = g.covariances_[:, :d, :d]
        syx = g.covariances_[:, d:, :d]
        self.prec = np.linalg.inv(sxx)
        self.a = syx @ self.prec
        _, logdet = np.linalg.slogdet(sxx)
        self.log_norm = np.log(g.weights_) - 0.5 * (d * np.log(2 * np.pi) + logdet)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        diff = x[:, None, :] - self.mu_x[None]  # n, k, d
        m = np.einsum("nkd,kde,nke->nk", diff, self.prec, diff)
        lp = self.log_norm[None] - 0.5 * m
        h = np.exp(lp - logsumexp(lp, axis=1, keepdims=True))
        y = self.mu_y[None] + np.einsum("kod,nkd->nko", self.a, diff)
        return np.einsum("nk,nko->no", h, y)


def rollout(f: Gmr, x0: np.ndarray, dt: np.ndarray, steps: int, keep: bool) -> np.ndarray:
    """Explicit Euler from every row of x0 (dt per row); all states if keep, else the last."""
    x = x0.copy()
    path = [x.copy()] if keep else None
    for _ in range(steps):
        x = x + dt[:, None] * f(x)
        if keep:
            path.append(x.copy())
    return np.stack(path, axis=1) if keep else x


def dtw(a: np.ndarray, b: np.ndarray) -> tuple[float, int]:
    """DTW with Euclidean cost, steps (1,1),(1,0),(0,1), ties to the diagonal then (1,0):
    (total cost, aligned pairs), computed along anti-diagonals."""
    n, m = len(a), len(b)
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    big = np.inf
    acc = np.full((n + 1, m + 1), big)
    length = np.zeros((n + 1, m + 1), dtype=np.int64)
    acc[0, 0] = 0.0
    for s in range(2, n + m + 1):
        i = np.arange(max(1, s - m), min(n, s - 1) + 1)
        j = s - i
        diag, up, left = acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1]
        best, ln = diag.copy(), length[i - 1, j - 1].copy()
        sel = up < best
        best[sel], ln[sel] = up[sel], length[i - 1, j][sel]
        sel = left < best
        best[sel], ln[sel] = left[sel], length[i, j - 1][sel]
        acc[i, j] = best + cost[i - 1, j - 1]
        length[i, j] = ln + 1
    return float(acc[n, m]), int(length[n, m])


def tri_area(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    u, v = q - p, r - p
    uu, vv, uv = (u * u).sum(1), (v * v).sum(1), (u * v).sum(1)
    return 0.5 * np.sqrt(np.maximum(uu * vv - uv * uv, 0.0))


def sea(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    a, b = a[:n], b[:n]
    return float((tri_area(a[:-1], a[1:], b[1:]) + tri_area(a[:-1], b[1:], b[:-1])).sum())


def scores(f: Gmr, demos: list[tuple[np.ndarray, np.ndarray]], target: np.ndarray) -> dict:
    joint_x = np.vstack([x for _, x in demos])
    joint_v = np.vstack([velocities(t, x) for t, x in demos])
    vrmse = float(np.sqrt(((f(joint_x) - joint_v) ** 2).sum(1).mean()))
    conv, dtwd, sea_sum = 0, 0.0, 0.0
    for t, x in demos:
        dt = np.array([(t[-1] - t[0]) / (len(t) - 1)])
        end = rollout(f, x[:1], dt, 2 * (len(t) - 1), keep=False)
        conv += int(np.linalg.norm(end[0] - target) < TOL)
        path = rollout(f, x[:1], dt, len(t) - 1, keep=True)[0]
        c, pairs = dtw(path, x)
        dtwd += c / max(pairs, 1)
        sea_sum += sea(path, x)
    nd = len(demos)
    lo, hi = joint_x.min(0), joint_x.max(0)
    c, h = 0.5 * (lo + hi), 0.6 * (hi - lo)
    gx, gy = np.meshgrid(np.linspace(c[0] - h[0], c[0] + h[0], 10), np.linspace(c[1] - h[1], c[1] + h[1], 10),
                         indexing="ij")
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    dt_mean = np.mean([(t[-1] - t[0]) / (len(t) - 1) for t, _ in demos])
    steps = int(round(10 * (np.mean([len(t) for t, _ in demos]) - 1)))
    ends = rollout(f, grid, np.full(len(grid), dt_mean), steps, keep=False)
    gconv = float(np.mean(np.linalg.norm(np.nan_to_num(ends, nan=1e9) - target, axis=1) < TOL))
    return {"vrmse": vrmse, "demo_converged": conv / nd, "grid_converged": gconv, "dtwd": dtwd / nd,
            "sea": sea_sum / nd}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lasa", default=str(ROOT / "target" / "lasa"), help="LASA CSV directory (make lasa)")
    ap.add_argument("--shapes", default="", help="comma-separated (default: all)")
    ap.add_argument("--k", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    lasa = Path(args.lasa)
    shapes = args.shapes.split(",") if args.shapes else sorted(p.stem for p in lasa.glob("*.csv"))
    peer = []
    for name in shapes:
        demos = read_demos(lasa / f"{name}.csv")
        d = demos[0][1].shape[1]
        joint = np.vstack([np.hstack([x, velocities(t, x)]) for t, x in demos])
        target = np.mean([x[-1] for _, x in demos], axis=0)
        t0 = time.perf_counter()
        g = GaussianMixture(args.k, covariance_type="full", random_state=args.seed).fit(joint)
        fit_s = time.perf_counter() - t0
        with np.errstate(all="ignore"):
            s = scores(Gmr(g, d), demos, target)
        s.update(shape=name, fit_s=fit_s)
        peer.append(s)
        print(f"peer {name}: vrmse {s['vrmse']:.3f}", file=sys.stderr)
    keys = ["vrmse", "demo_converged", "grid_converged", "dtwd", "sea", "fit_s"]
    peer_mean = {k: float(np.mean([s[k] for s in peer])) for k in keys}
    common = ["--data", str(lasa), "--k", str(args.k), "--seed", str(args.seed)]
    if args.shapes:
        common += ["--shapes", args.shapes]
    seds = run_catchds("bench", "lasa", "--method", "seds", *common)
    gmr = run_catchds("bench", "lasa", "--method", "gmr", *common)
    out = {
        "k": args.k,
        "shapes": len(shapes),
        "peer_sklearn_gmr": {"mean": peer_mean, "shapes": peer},
        "catchds_seds": {"mean": seds["mean"], "shapes": seds["shapes"]},
        "catchds_gmr": {"mean": gmr["mean"]},
        "ratio": {
            "seds_vrmse_over_peer": seds["mean"]["vrmse"] / peer_mean["vrmse"],
            "gmr_vrmse_over_peer": gmr["mean"]["vrmse"] / peer_mean["vrmse"],
        },
        "seds_all_converged": all(s["demo_converged"] == 1 and s["grid_converged"] == 1 for s in seds["shapes"]),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
