"""The short chaos run of CI: `deploy/chaos.sh` for 75 s with seed 1. The first
ten faults of its schedule are every service (router, physics, controller, gym server, RL
client) killed and stopped once, so this run covers each. It must pass every check:
no command non-finite or outside the limits, the arm held within 100 ms of each controller
or router fault, every service back, every completed episode replayed bit for bit. The
10-minute run of the figure is `make chaos`."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from catchds.testing import find_binary, repo_root

ROOT = repo_root()


def test_a_short_chaos_run_keeps_the_arm_safe_and_the_episodes(tmp_path: Path) -> None:
    out = tmp_path / "chaos"
    run = subprocess.run(
        [str(ROOT / "deploy" / "chaos.sh"), "--duration", "75", "--seed", "1", "--bin", str(find_binary()),
         "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=900,
    )
    report_path = out / "report.json"
    assert report_path.exists(), f"no report (exit {run.returncode}): {run.stderr[-3000:]}"
    report = json.loads(report_path.read_text())
    assert run.returncode == 0 and report["pass"], f"failures: {report['failures']}\n{run.stderr[-3000:]}"
    assert all(n >= 1 for n in report["faults_by_kind"].values()), report["faults_by_kind"]
    assert report["commands"]["seen"] > 1000 and report["commands"]["bad"] == 0
    hold = report["hold_ms"]
    assert hold["count"] >= 4 and hold["p100"] <= 100.0, hold
    episodes = report["episodes"]
    assert episodes["completed"] > 0 and episodes["mismatched"] == 0, episodes
    assert episodes["replayed_identical"] == episodes["completed"], episodes
