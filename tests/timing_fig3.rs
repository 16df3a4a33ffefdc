//! Fig. 3's timing end to end through the `catchds` binary: the shipped demonstrations are exactly
//! what their seed generates, and `repro fig3` times the DS and the DMP to a target that
//! jumps twice (arrival within one control step, 5 mm), while the same models without timing
//! miss the wanted time by more than 0.1 s and the path does not change with λ.

use std::path::PathBuf;

mod common;
use common::{catchds, scratch};

#[test]
fn shipped_demonstrations_are_reproducible_from_their_seed() {
    let dir = scratch("demos");
    let out = dir.join("demos.csv");
    let status = catchds()
        .args(["record", "demos", "--count", "40", "--seed", "2010", "--out"])
        .arg(&out)
        .status()
        .expect("runs");
    assert!(status.success());
    let made = std::fs::read(&out).expect("written");
    let shipped = std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/catch_demos.csv"))
        .expect("data/catch_demos.csv is shipped");
    assert!(
        made == shipped,
        "data/catch_demos.csv differs from `record demos --seed 2010`"
    );
}

#[test]
fn fig3_arrives_on_time_with_timing_and_late_without() {
    let dir = scratch("fig3");
    let out = catchds()
        .args(["repro", "fig3", "--json", "--out"])
        .arg(&dir)
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    for model in ["ds", "dmp"] {
        let timed = &v[model];
        assert!(
            timed["final_error_m"].as_f64().unwrap() <= 0.005,
            "{model}: {timed}"
        );
        assert!(
            timed["arrival_error_s"].as_f64().unwrap() <= 0.02 + 1e-9,
            "{model}: {timed}"
        );
        let free = &v[format!("{model}_no_timing")];
        assert!(
            free["arrival_error_s"].as_f64().unwrap() > 0.1,
            "{model}_no_timing: {free}"
        );
        let lr = free["lambda_range"].as_array().unwrap();
        assert_eq!(lr[0].as_f64(), Some(1.0));
        assert!(v["path_hausdorff_m"][model].as_f64().unwrap() <= 0.001, "{v}");
    }
    // The wanted time is at least 25 % away from both natural durations.
    let wanted = v["wanted_s"][2].as_f64().unwrap();
    for m in ["ds", "dmp"] {
        let n = v["natural_arrival_s"][m].as_f64().unwrap();
        assert!((wanted - n).abs() / n >= 0.25, "wanted {wanted}, natural {m} {n}");
    }
    let png = std::fs::read(dir.join("fig3.png")).expect("fig3.png");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(dir.join("fig3.svg")).expect("fig3.svg");
    assert!(svg.contains("<svg") && svg.matches("<polyline").count() >= 7 * 4);
}

#[test]
fn bad_input_is_refused_with_a_clear_message() {
    let dir = scratch("bad");
    let bad = dir.join("two_d.csv");
    std::fs::write(&bad, "demo,t,x,y\n0,0,1,2\n0,0.1,1,1\n0,0.2,0,0\n").expect("write");
    let out = catchds()
        .args(["repro", "fig3", "--demos"])
        .arg(&bad)
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("has 2 state columns"), "{err}");
    let out = catchds()
        .args(["record", "demos", "--count", "0", "--out"])
        .arg(dir.join("x.csv"))
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--count"));
}
