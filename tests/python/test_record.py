"""3-D recordings (`sim --record`, `demo --record`, `view --record`) read back with the
rerun-sdk package's dataframe API (a local Rerun server over the file, queried through
DataFusion), against the trace, the demo's trials.csv and what `view` says it saw.

The binary must be built with the `rerun` feature (`make test` builds it so); a binary
without it refuses `--record` with a message naming the feature, which the last test
checks when it has such a binary."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from catchds.testing import find_binary, free_port, repo_root

rr = pytest.importorskip("rerun")


def has_rerun(binary: Path) -> bool:
    """Whether `binary` records: a 20 ms `sim --record` into a scratch directory."""
    with tempfile.TemporaryDirectory() as d:
        p = subprocess.run([str(binary), "sim", "--duration", "0.02", "--record", f"{d}/probe.rrd"],
                           capture_output=True, text=True)
    return p.returncode == 0


BIN = find_binary()
# `make test` sets CATCHDS_REQUIRE_RERUN: there a binary without the feature fails the tests
# instead of skipping them.
if os.environ.get("CATCHDS_REQUIRE_RERUN") and not has_rerun(BIN):
    raise RuntimeError(f"{BIN} was built without the rerun feature, and CATCHDS_REQUIRE_RERUN is set")
needs_rerun = pytest.mark.skipif(not has_rerun(BIN), reason="catchds built without the rerun feature")


@contextmanager
def recording(path: Path) -> Iterator[object]:
    """The file as a dataset of a local Rerun server (loopback)."""
    with rr.server.Server(host="127.0.0.1", datasets={"run": [str(path)]}) as server:
        yield server.client().get_dataset("run")


def table(dataset: object, contents: str, index: str = "sim_time") -> dict[str, list]:
    t = dataset.filter_contents([contents]).reader(index=index).to_arrow_table()  # type: ignore[attr-defined]
    return t.to_pydict()


def columns(dataset: object) -> set[str]:
    return {c.name for c in dataset.schema().component_columns()}  # type: ignore[attr-defined]


def seconds(td: object) -> float:
    return td.total_seconds()  # type: ignore[attr-defined]


def rows(d: dict[str, list], column: str) -> list[tuple[float, object]]:
    return [(seconds(t), v) for t, v in zip(d["sim_time"], d[column]) if v is not None]


def run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    p = subprocess.run([str(BIN), *args], capture_output=True, text=True, timeout=timeout, cwd=repo_root())
    assert p.returncode == 0, p.stderr[-3000:]
    return p


@needs_rerun
def test_sim_recording_holds_the_trace_joint_by_joint_and_the_ball(tmp_path: Path) -> None:
    trace, rrd = tmp_path / "trace.csv", tmp_path / "sim.rrd"
    run("sim", "--scenario", "wire", "--seed", "3", "--duration", "1.5", "--trace", str(trace), "--record", str(rrd))
    with trace.open() as f:
        trace_rows = list(csv.DictReader(f))
    root = "/sim/wire/seed_3"
    with recording(rrd) as ds:
        names = columns(ds)
        for entity in [
            f"{root}/robot/arm:Capsules3D:translations",
            f"{root}/robot/arm:Capsules3D:lengths",
            f"{root}/robot/hand:Transform3D:translation",
            f"{root}/robot/hand:Boxes3D:half_sizes",
            f"{root}/robot/hand:Capsules3D:lengths",
            f"{root}/robot/torso:Boxes3D:half_sizes",
            f"{root}/scene:Boxes3D:half_sizes",
            f"{root}/scene/wire:Points3D:positions",
            f"{root}/scene/wire:LineStrips3D:strips",
            f"{root}/ball:Points3D:positions",
            f"{root}/ball:LineStrips3D:strips",
            "/workspace:Points3D:positions",
        ]:
            assert entity in names, f"{entity} not in {sorted(names)[:40]}"
        d = table(ds, f"{root}/**")
    joints = rows(d, f"{root}/robot/joints:Scalars:scalars")
    balls = rows(d, f"{root}/ball:Points3D:positions")
    hand = rows(d, f"{root}/robot/hand:Transform3D:translation")
    fingers = rows(d, f"{root}/robot/hand:Capsules3D:translations")
    assert len(fingers[0][1]) == 10, fingers[0]
    assert len(joints) == len(trace_rows) == len(balls) == len(hand)
    header = list(trace_rows[0].keys())
    q_cols = [c for c in header if c.startswith("q_")]
    assert len(q_cols) == 16
    for (t, q), (_, ball), (_, palm), row in zip(joints, balls, hand, trace_rows):
        assert abs(t - float(row["t_s"])) < 1e-9
        assert q == [float(row[c]) for c in q_cols], f"joints at {t}"
        want = [float(row[f"ball_{a}"]) for a in "xyz"]
        assert max(abs(a - b) for a, b in zip(ball[0], want)) < 1e-6, f"ball at {t}"
        # The hand drawn from the joint state is where the physics has the palm body.
        want = [float(row[f"palm_{a}"]) for a in "xyz"]
        assert max(abs(a - b) for a, b in zip(palm[0], want)) < 2e-3, f"palm at {t}: {palm} against {want}"


OUTCOME_WORD = {"Caught": "caught", "Missed": "dropped", "Rejected": "not attempted"}


@needs_rerun
def test_demo_recording_has_every_trial_and_its_outcome(tmp_path: Path) -> None:
    rrd, out = tmp_path / "demo.rrd", tmp_path / "out"
    p = run("demo", "--scenario", "throw", "--trials", "4", "--seed", "1", "--record", str(rrd), "--out", str(out))
    assert "recorded" in p.stderr
    # Recording changes no result: the same trials, byte for byte, without it.
    run("demo", "--scenario", "throw", "--trials", "4", "--seed", "1", "--out", str(tmp_path / "plain"))
    assert (out / "trials.csv").read_bytes() == (tmp_path / "plain" / "trials.csv").read_bytes()
    with (out / "trials.csv").open() as f:
        trials = list(csv.DictReader(f))
    assert len(trials) == 4
    with recording(rrd) as ds:
        names = columns(ds)
        for trial in trials:
            root = f"/throw/seed_{trial['seed']}"
            for leaf in [
                "robot/joints:Scalars:scalars",
                "robot/arm:Capsules3D:quaternions",
                "robot/hand:Transform3D:quaternion",
                "ball:Points3D:positions",
                "ball/true_path:LineStrips3D:strips",
                "timing:Scalars:scalars",
                "timing:SeriesLines:names",
                "approach:Scalars:scalars",
                "phase:TextLog:text",
                "outcome:TextLog:text",
            ]:
                assert f"{root}/{leaf}" in names, f"{root}/{leaf}"
            d = table(ds, f"{root}/**")
            outcomes = rows(d, f"{root}/outcome:TextLog:text")
            assert len(outcomes) == 1
            assert outcomes[0][1][0].startswith(OUTCOME_WORD[trial["outcome"]] + ":"), (trial, outcomes)
            assert abs(outcomes[0][0] - float(trial["end_s"])) < 0.021
            timing = rows(d, f"{root}/timing:Scalars:scalars")
            assert timing and all(len(v) == 3 for _, v in timing)  # λ, T, T̂
            if trial["attempted"] == "true":
                assert f"{root}/plan:LineStrips3D:strips" in names
                assert f"{root}/plan:Points3D:positions" in names
                assert f"{root}/plan:Arrows3D:vectors" in names
            # The run_time timeline plays the trials one after another.
            r = table(ds, f"{root}/robot/joints", index="run_time")
            assert r["run_time"], root
        starts = []
        for trial in trials:
            r = table(ds, f"/throw/seed_{trial['seed']}/robot/joints", index="run_time")
            starts.append((seconds(min(r["run_time"])), seconds(max(r["run_time"]))))
        for (_, end), (start, _) in zip(starts, starts[1:]):
            assert start >= end, starts


@needs_rerun
def test_view_records_what_a_running_physics_and_controller_publish(tmp_path: Path) -> None:
    root = repo_root()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    controller_endpoint = f"tcp/127.0.0.1:{free_port()}"
    peer = ["--zenoh-config", str(root / "deploy" / "peer-loopback.json5")]
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = []
    try:
        for name, args in [
            ("physics", ["physics", "--clock", "realtime", "--auto-reset", "0.2", *peer, "--listen", endpoint]),
            ("controller", ["controller", *peer, "--connect", endpoint, "--listen", controller_endpoint]),
        ]:
            log = open(logs / f"{name}.log", "wb")  # noqa: SIM115
            procs.append((subprocess.Popen([str(BIN), *args], cwd=root, stdout=log, stderr=subprocess.STDOUT), log))
        deadline = time.monotonic() + 240
        while b"controller service up" not in (logs / "controller.log").read_bytes():
            assert time.monotonic() < deadline, (logs / "controller.log").read_text()[-2000:]
            assert procs[1][0].poll() is None, (logs / "controller.log").read_text()[-2000:]
            time.sleep(0.2)
        rrd = tmp_path / "view.rrd"
        # Peers of the loopback config do not route for each other: the view links to both.
        p = run("view", *peer, "--connect", endpoint, "--connect", controller_endpoint,
                "--record", str(rrd), "--duration", "6")
        stats = json.loads(p.stdout.strip().splitlines()[-1])
    finally:
        for proc, log in procs:
            proc.terminate()
            proc.wait(10)
            log.close()
    states, _commands, balls, plans, _predictions, events = stats["received"]
    assert stats["dropped"] == 0 and stats["undecodable"] == 0, stats
    assert states > 200 and plans > 200 and balls > 0 and events >= 1, stats
    with recording(rrd) as ds:
        names = columns(ds)
        episodes = sorted({n.split("/")[2].split(":")[0] for n in names if n.startswith("/live/episode_")},
                          key=lambda e: int(e.split("_")[1]))
        assert len(episodes) == stats["episodes"] >= 2, (episodes, stats)
        seen = 0
        last_run = -1.0
        for ep in episodes:
            r = table(ds, f"/live/{ep}/robot/joints", index="run_time")
            times = [seconds(t) for t, v in zip(r["run_time"], r[f"/live/{ep}/robot/joints:Scalars:scalars"]) if v]
            # In order: each episode's states one after another, never back.
            assert times == sorted(times) and len(set(times)) == len(times), ep
            assert not times or times[0] >= last_run, (ep, times[0], last_run)
            last_run = times[-1] if times else last_run
            seen += len(times)
        assert seen == states, (seen, stats)


def test_a_binary_without_rerun_says_how_to_get_it(tmp_path: Path) -> None:
    if has_rerun(BIN):
        pytest.skip("this binary has the rerun feature")
    p = subprocess.run([str(BIN), "sim", "--duration", "0.1", "--record", str(tmp_path / "x.rrd")],
                       capture_output=True, text=True)
    assert p.returncode != 0 and "--features rerun" in p.stderr, p.stderr
