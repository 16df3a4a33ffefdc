//! What the CLI says when it is run wrongly: from outside the repository, with a model
//! "directory" that is a file, with a missing input or an unknown scene. Each must fail
//! with one clear line and leave nothing behind.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn catchds(cwd: &Path) -> Command {
    let mut c = common::catchds();
    c.current_dir(cwd).env("NO_COLOR", "1").env_remove("ZENOH_CONFIG");
    c
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh, empty directory of this test's own, removed when the test passes.
fn scratch(name: &str) -> common::Scratch {
    common::scratch(&format!("cli-{name}"))
}

/// Runs `catchds ARGS` from the repository root and expects it to fail with `want` in its
/// error line, with neither a panic nor a source location in it.
fn refused(args: &[&str], want: &str) {
    let out = catchds(&repo()).args(args).output().unwrap();
    let err = failed_with(&out);
    assert!(err.contains(want), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert!(!err.contains(".rs:"), "{args:?}: a source location in: {err}");
}

/// A scratch directory with an empty `models/` in it, and that directory's path.
fn with_models(name: &str) -> (common::Scratch, PathBuf) {
    let dir = scratch(name);
    let models = dir.join("models");
    std::fs::create_dir_all(&models).unwrap();
    (dir, models)
}

/// Runs `catchds ARGS` in `cwd`, expects it to fail, and returns its error text.
fn fails_in(cwd: &Path, args: &[&str]) -> String {
    failed_with(&catchds(cwd).args(args).output().unwrap())
}

fn failed_with(out: &Output) -> String {
    assert!(!out.status.success(), "expected a failure, got {:?}", out.status);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(err.contains("error: "), "no error line in: {err}");
    err
}

#[test]
fn a_demo_run_outside_the_repository_says_where_the_data_is_and_creates_nothing() {
    let dir = scratch("outside");
    let err = fails_in(&dir, &["demo", "--trials", "1", "--log", "error"]);
    assert!(err.contains("data/catch_demos.csv"), "{err}");
    assert!(err.contains("repository root"), "{err}");
    assert!(
        err.contains(&dir.display().to_string()),
        "the working directory is not named: {err}"
    );
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert!(left.is_empty(), "the failed run left {left:?} behind");
}

#[test]
fn a_timing_run_outside_the_repository_says_where_to_run_it() {
    let dir = scratch("outside-timing");
    let out = catchds(&dir).args(["bench", "timing"]).output().unwrap();
    let err = failed_with(&out);
    assert!(
        err.contains("data/catch_demos.csv is not under the working directory"),
        "{err}"
    );
    assert!(err.contains(&dir.display().to_string()), "{err}");
    assert!(err.contains("repository root"), "{err}");
}

#[test]
fn durations_no_clock_can_hold_are_refused_before_anything_starts() {
    refused(
        &["physics", "--auto-reset", "inf"],
        "--auto-reset inf: give seconds",
    );
    refused(
        &["physics", "--auto-reset", "NaN"],
        "--auto-reset NaN: give seconds",
    );
    refused(
        &["gym", "--idle-timeout", "1e20"],
        "give a positive number of seconds, at most 1e6",
    );
    refused(
        &["gym", "--backend", "keys", "--idle-timeout=-1"],
        "--idle-timeout -1: give a positive",
    );
    refused(
        &["demo", "--attach", "--recover-s", "-1"],
        "--recover-s -1: give seconds, 0 to 3600",
    );
    refused(
        &["status", "--timeout", "inf"],
        "--timeout inf: give a number of seconds",
    );
    // A negative number is a value, not a flag: the command's own check answers.
    refused(
        &["sim", "--trace", "t.csv", "--duration", "-1"],
        "--duration -1: give a positive number of seconds",
    );
    refused(&["sim", "--trace", "t.csv", "--duration", "1e9"], "at most 3600");
    refused(&["bench", "physics", "--seconds", "1e12"], "at most 3600");
    refused(&["bench", "timing", "--ticks", "0"], "--ticks must be at least 1");
    refused(
        &["repro", "timing-grid", "--runs", "0"],
        "--runs must be at least 1",
    );
    refused(&["gym", "--envs", "0"], "--envs 0: give 1..=4096");
    refused(&["demo", "--accept-ticks", "0"], "'0' for '--accept-ticks <N>'");
}

#[test]
fn a_model_directory_that_is_a_file_is_refused() {
    let err = fails_in(
        &repo(),
        &["demo", "--trials", "1", "--log", "error", "--models", "README.md"],
    );
    assert!(err.contains("--models README.md: not a directory"), "{err}");
}

#[test]
fn a_missing_input_file_is_named_and_its_cause_said_once() {
    let dir = scratch("missing");
    let err = fails_in(&dir, &["train", "ds", "--demos", "nosuch.csv", "--out", "m.json"]);
    assert!(err.contains("nosuch.csv"), "{err}");
    let cause = "(os error 2)";
    assert_eq!(
        err.matches(cause).count(),
        1,
        "the cause should be said once: {err}"
    );
}

#[test]
fn an_unknown_scene_lists_what_the_demo_takes() {
    let err = fails_in(&repo(), &["demo", "--scenario", "nosuch", "--trials", "1"]);
    for word in ["nosuch", "throw", "slope", "wire", "all", ".toml"] {
        assert!(err.contains(word), "`{word}` missing from: {err}");
    }
}

#[test]
fn an_output_path_of_the_wrong_kind_is_refused_before_the_work() {
    let dir = scratch("outputs");
    let file = dir.join("afile");
    std::fs::write(&file, "x").unwrap();
    // Refused before the models are trained: the fresh model directory is never made.
    let fresh = dir.join("models");
    let out = catchds(&repo())
        .args(["demo", "--trials", "200", "--log", "error", "--out"])
        .arg(&file)
        .arg("--models")
        .arg(&fresh)
        .output()
        .unwrap();
    let err = failed_with(&out);
    assert!(err.contains("a file, not a directory"), "{err}");
    assert!(
        !fresh.exists(),
        "the demo trained models before refusing its --out"
    );

    let err = fails_in(&dir, &["sim", "--trace", ".", "--duration", "1"]);
    assert!(err.contains("--trace .: a directory, not a file"), "{err}");

    // A fit's missing output directory is made, as `train ds` makes its own.
    let out = catchds(&repo())
        .args(["train", "ball", "--throws", "data/throws.csv", "--out"])
        .arg(dir.join("new").join("ball.json"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(dir.join("new").join("ball.json").is_file());
}

#[test]
fn a_model_of_the_wrong_kind_or_dimension_in_the_model_directory_is_named() {
    let (dir, models) = with_models("kinds");
    // A 2-D DS, trained from the shipped example, where the catcher's 7-D one belongs.
    let ds2 = dir.join("ds2.json");
    let out = catchds(&repo())
        .args(["train", "ds", "--demos", "data/example_demos.csv", "--out"])
        .arg(&ds2)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::copy(&ds2, models.join("ds.json")).unwrap();
    let run = || {
        catchds(&repo())
            .args(["controller", "--log", "error", "--models"])
            .arg(&models)
            .output()
            .unwrap()
    };
    let err = failed_with(&run());
    assert!(err.contains("refusing the DS model"), "{err}");
    assert!(err.contains("7-D"), "{err}");
    // A ball model given as the DS: named by its kind, not by the fields it lacks.
    let ball = std::fs::read_to_string(repo().join("target/models/ball.json"))
        .unwrap_or_else(|_| r#"{"format_version": 1, "kind": "ball_dynamics"}"#.to_string());
    std::fs::write(models.join("ds.json"), ball).unwrap();
    let err = failed_with(&run());
    assert!(err.contains("field `kind`"), "{err}");
    assert!(
        err.contains("\"ball_dynamics\", expected \"dynamical_system\""),
        "{err}"
    );
}

#[test]
fn zenoh_errors_name_the_flag_and_not_zenoh_source_lines() {
    let flags = [
        (
            "--connect",
            "notanendpoint",
            "--connect notanendpoint: not a zenoh endpoint",
        ),
        (
            "--zenoh-config",
            "/nonexistent/z.json5",
            "reading zenoh configuration /nonexistent/z.json5",
        ),
    ];
    for (flag, value, want) in flags {
        refused(&["status", flag, value], want);
    }
}

/// A 7-D SEDS DS written by `catchds train ds` into `dir`, then every Aₖ negated (the
/// velocity means and the position–velocity covariance blocks change sign, so each
/// component now expands away from the attractor) and the file relabelled `gmr`: the file
/// a hostile edit or a careless copy leaves, which loads as a plain GMR.
fn unstable_ds_relabelled_gmr(dir: &Path) -> PathBuf {
    let path = dir.join("seds7.json");
    let out = catchds(&repo())
        .args([
            "train",
            "ds",
            "--demos",
            "data/catch_demos.csv",
            "--method",
            "seds",
            "--k",
            "1",
            "--out",
        ])
        .arg(&path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let d = v["dim"].as_u64().unwrap() as usize;
    for mean in v["means"].as_array_mut().unwrap() {
        for j in d..2 * d {
            mean[j] = (-mean[j].as_f64().unwrap()).into();
        }
    }
    for cov in v["covariances"].as_array_mut().unwrap() {
        for i in 0..2 * d {
            for j in 0..2 * d {
                if (i < d) != (j < d) {
                    cov[i][j] = (-cov[i][j].as_f64().unwrap()).into();
                }
            }
        }
    }
    v["method"] = "gmr".into();
    let bad = dir.join("unstable-gmr.json");
    std::fs::write(&bad, serde_json::to_string(&v).unwrap()).unwrap();
    bad
}

#[test]
fn an_unstable_ds_relabelled_gmr_drives_no_arm_unless_allowed_and_never_the_real_one() {
    let (dir, models) = with_models("uncertified");
    std::fs::copy(unstable_ds_relabelled_gmr(&dir), models.join("ds.json")).unwrap();
    let run = |args: &[&str]| {
        catchds(&repo())
            .args(args)
            .arg("--models")
            .arg(&models)
            .output()
            .unwrap()
    };
    for args in [
        &["controller", "--log", "error"][..],
        &["demo", "--trials", "1", "--scenario", "throw"][..],
        &["gym", "--log", "error"][..],
    ] {
        let err = failed_with(&run(args));
        assert!(err.contains("refusing the DS model"), "{args:?}: {err}");
        assert!(err.contains("not certified stable"), "{args:?}: {err}");
        assert!(err.contains("whatever its `method` says"), "{args:?}: {err}");
        assert!(err.contains("--allow-uncertified"), "{args:?}: {err}");
    }
    assert!(
        !models.join("ball.json").exists(),
        "the other models were trained before the DS was refused"
    );
    for cmd in ["controller", "demo", "gym"] {
        let err = failed_with(&run(&[cmd, "--robot", "icub", "--allow-uncertified"]));
        assert!(
            err.contains("--allow-uncertified is refused with --robot icub"),
            "{cmd}: {err}"
        );
    }
    // Allowed for an experiment in simulation, with a warning.
    let out = run(&[
        "demo",
        "--trials",
        "1",
        "--scenario",
        "throw",
        "--allow-uncertified",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("running the uncertified DS"), "no warning: {err}");
}

#[test]
fn a_model_file_that_is_not_a_regular_file_is_refused_without_reading_it() {
    let (_dir, models) = with_models("not-a-file");
    let ds = models.join("ds.json");
    let run = || {
        catchds(&repo())
            .args(["controller", "--log", "error", "--models"])
            .arg(&models)
            .output()
            .unwrap()
    };
    // A FIFO would block a reader until something writes to it.
    let made = Command::new("mkfifo").arg(&ds).status().unwrap();
    assert!(made.success());
    let err = failed_with(&run());
    assert!(err.contains("not a regular file (a FIFO)"), "{err}");
    std::fs::remove_file(&ds).unwrap();
    // A device never ends.
    std::os::unix::fs::symlink("/dev/zero", &ds).unwrap();
    let err = failed_with(&run());
    assert!(err.contains("not a regular file (a device)"), "{err}");
    std::fs::remove_file(&ds).unwrap();
    // Larger than the cap: refused by its size.
    let big = std::fs::File::create(&ds).unwrap();
    big.set_len(65 << 20).unwrap();
    let err = failed_with(&run());
    assert!(
        err.contains("more than the 67108864-byte limit of a model file (64 MiB)"),
        "{err}"
    );
}

#[test]
fn negative_numbers_reach_the_flag_s_own_check_and_the_flag_is_named() {
    let cases: [(&[&str], &str); 3] = [
        (&["demo", "--trials", "-1"], "'--trials <TRIALS>'"),
        (
            &["gym", "--idle-timeout", "-1"],
            "--idle-timeout -1: give a positive number of seconds",
        ),
        (
            &["status", "--timeout", "-1"],
            "--timeout -1: give a number of seconds above 0",
        ),
    ];
    for (args, named) in cases {
        let out = catchds(&repo()).args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(named), "{args:?}: {err}");
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
    }
}

#[test]
fn a_seed_range_past_2_64_is_refused_before_any_trial() {
    let err = fails_in(
        &repo(),
        &[
            "demo",
            "--seed",
            "18446744073709551615",
            "--trials",
            "3",
            "--models",
            "README.md",
        ],
    );
    assert!(err.contains("the last seed would pass 2^64 - 1"), "{err}");
    assert!(err.contains("at most 18446744073709551613"), "{err}");
}

#[test]
fn ik_on_an_unreachable_target_prints_the_closest_pose_and_fails() {
    let run = |position: &str, json: bool| {
        let mut c = catchds(&repo());
        c.args(["kin", "ik", "--position", position, "--palm", "0,0,1"]);
        if json {
            c.arg("--json");
        }
        c.output().unwrap()
    };
    let far = run("-2,0,0", false);
    let err = failed_with(&far);
    assert!(err.contains("the target is unreachable"), "{err}");
    assert!(String::from_utf8_lossy(&far.stdout).contains("UNREACHABLE: closest pose found"));
    let far_json = run("-2,0,0", true);
    assert!(!far_json.status.success());
    let v: serde_json::Value = serde_json::from_slice(&far_json.stdout).unwrap();
    assert_eq!(v["reachable"], false);
    let near = run("-0.35,0.10,0.10", true);
    assert!(near.status.success(), "{}", String::from_utf8_lossy(&near.stderr));
}

#[test]
fn catchds_yarp_names_what_is_wrong_before_it_touches_the_robot() {
    let dead = format!("127.0.0.1:{}", common::free_port());
    for (args, want) in [
        (
            vec![
                "yarp",
                "--yarp-name-server",
                "127.0.0.1:1",
                "--ball-fields",
                "3,4",
            ],
            "--ball-fields [3, 4]: give three indices",
        ),
        (
            vec!["yarp", "--yarp-name-server", "127.0.0.1:1", "--watchdog-ms", "0"],
            "--watchdog-ms 0: give 1 to 10000 ms",
        ),
        (
            vec!["yarp", "--yarp-name-server", "127.0.0.1:1", "--ball-scale", "-1"],
            "--ball-scale -1: give a positive factor",
        ),
        (
            vec!["yarp", "--yarp-name-server", "127.0.0.1:1", "--max-speed", "-5"],
            "--max-speed -5: give a positive speed",
        ),
        (
            vec!["yarp", "--yarp-name-server", "no-port"],
            "expected HOST:PORT",
        ),
        (
            vec![
                "yarp",
                "--yarp-name-server",
                &dead,
                "--zenoh-config",
                "deploy/peer-loopback.json5",
            ],
            "(is yarpserver running there?",
        ),
        (
            vec!["yarp", "tracker", "--yarp-name-server", &dead, "--gap", "-1"],
            "--gap -1: give seconds",
        ),
        (
            vec![
                "yarp",
                "tracker",
                "--yarp-name-server",
                &dead,
                "--throws",
                "nope.csv",
            ],
            "nope.csv",
        ),
    ] {
        let out = catchds(&repo()).args(&args).output().unwrap();
        let err = failed_with(&out);
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

/// `--robot-description FILE` is the one robot of a run: its limits are the ones every
/// command obeys (here `kin limits`, and the physics world of `sim`), and a bad file is
/// refused by name before anything runs.
#[test]
fn a_robot_description_file_is_the_robot_of_the_run_and_a_bad_one_is_refused_by_name() {
    let dir = scratch("robot-description");
    let narrow = dir.join("narrow.json");
    // The iCub v2 with its elbow (chain link 6, board joint 3) limited to 10°–20°.
    let out = catchds(&repo())
        .args(["kin", "limits", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let builtin: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let joints = builtin["joints"].as_array().unwrap();
    let mut description = catchds_robot::RobotDescription::icub(catchds_robot::ArmVersion::V2);
    description.arm.limits[catchds_robot::TORSO_DOF + 3] = catchds_robot::JointLimit::from_deg(10.0, 20.0);
    std::fs::write(&narrow, serde_json::to_string(&description).unwrap()).unwrap();
    let out = catchds(&repo())
        .args(["kin", "limits", "--json", "--robot-description"])
        .arg(&narrow)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let given: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let elbow = &given["joints"][3];
    assert!(
        (elbow["max_rad"].as_f64().unwrap() - 20f64.to_radians()).abs() < 1e-12,
        "{given}"
    );
    assert_eq!(given["joints"][0], joints[0], "the other joints are the iCub's");

    // The simulated arm is that robot: its rest elbow (45°) is held at the 20° limit.
    let trace = dir.join("trace.csv");
    let out = catchds(&repo())
        .args([
            "sim",
            "--scenario",
            "throw",
            "--seed",
            "1",
            "--duration",
            "0.2",
            "--robot-description",
        ])
        .arg(&narrow)
        .arg("--trace")
        .arg(&trace)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&trace).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "q_r_elbow")
        .expect("a q_r_elbow column");
    let last: Vec<&str> = text
        .lines()
        .rfind(|l| !l.is_empty())
        .unwrap()
        .split(',')
        .collect();
    let q3: f64 = last[col].parse().unwrap();
    assert!(
        q3 < 21f64.to_radians(),
        "elbow at {q3} rad: not the described robot's limit"
    );

    for (name, body, says) in [
        ("missing.json", None, "--robot-description"),
        ("not_json.json", Some("{arm: nope"), "--robot-description"),
        ("unknown.json", Some(r#"{"legs": 2}"#), "unknown field"),
        (
            "zero_speed.json",
            Some(r#"{"hand": {"speed_rad_s": [1, 1, 1, 1, 1, 1, 1, 1, 0]}}"#),
            "speed",
        ),
        ("a_directory", None, "not a regular file"),
    ] {
        let path = dir.join(name);
        if let Some(body) = body {
            std::fs::write(&path, body).unwrap();
        } else if name == "a_directory" {
            std::fs::create_dir_all(&path).unwrap();
        }
        let out = catchds(&repo())
            .args(["kin", "limits", "--robot-description"])
            .arg(&path)
            .output()
            .unwrap();
        let err = failed_with(&out);
        assert!(err.contains(says), "{name}: {err}");
        assert!(err.contains(name), "{name}: the file is not named: {err}");
    }
}
