#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `catchds record throws` through the binary: the shipped throws are what their seed
//! records, and the slope and wire scenes record their ball's motion with the scene's
//! contacts kept (the motion a per-scene ball model learns), which `train ball` accepts, and
//! the shipped slope recordings train the slope's surface (`train surfaces`).

use std::path::PathBuf;

mod common;
use common::{catchds, scratch};

fn record(scene: &str, count: &str, out: &std::path::Path) -> std::process::Output {
    catchds()
        .args([
            "record",
            "throws",
            "--scenario",
            scene,
            "--count",
            count,
            "--seed",
            "2010",
            "--out",
        ])
        .arg(out)
        .output()
        .expect("runs")
}

#[test]
fn shipped_throws_are_reproducible_from_their_seed() {
    let dir = scratch("throws");
    let out = dir.join("throws.csv");
    let r = record("throw", "6", &out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let shipped = std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/throws.csv"))
        .expect("data/throws.csv is shipped");
    assert!(
        std::fs::read(&out).expect("written") == shipped,
        "data/throws.csv differs from `record throws --seed 2010`"
    );
}

#[test]
fn slope_and_wire_motions_are_recorded_with_their_scene_contacts() {
    let dir = scratch("scene-throws");
    for scene in ["slope", "wire"] {
        let out = dir.join(format!("{scene}.csv"));
        let r = record(scene, "3", &out);
        assert!(
            r.status.success(),
            "{scene}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        // Rows `throw,t,x,y,z`: each throw spans well over the 0.3 s a recording needs,
        // since rolling on the slope or swinging on the wire no longer ends it.
        let text = std::fs::read_to_string(&out).expect("written");
        let mut spans: std::collections::BTreeMap<String, (f64, f64)> = Default::default();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let t: f64 = f[1].parse().expect("t");
            let e = spans.entry(f[0].to_string()).or_insert((t, t));
            e.0 = e.0.min(t);
            e.1 = e.1.max(t);
        }
        assert_eq!(spans.len(), 3, "{scene}: {spans:?}");
        for (id, (a, b)) in &spans {
            assert!(b - a > 0.5, "{scene} throw {id} spans only {:.2} s", b - a);
        }
        let model = dir.join(format!("{scene}-ball.json"));
        let t = catchds()
            .args(["train", "ball", "--throws"])
            .arg(&out)
            .arg("--out")
            .arg(&model)
            .output()
            .expect("runs");
        assert!(
            t.status.success(),
            "{scene}: {}",
            String::from_utf8_lossy(&t.stderr)
        );
        assert!(model.exists());
    }
}

#[test]
fn the_shipped_rolls_reproduce_and_train_the_slopes_surface_and_free_flight_has_none() {
    let dir = scratch("rolls");
    let rolls = dir.join("slope_throws.csv");
    let r = record("slope", "6", &rolls);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let shipped =
        std::fs::read(root.join("data/slope_throws.csv")).expect("data/slope_throws.csv is shipped");
    assert!(
        std::fs::read(&rolls).expect("written") == shipped,
        "data/slope_throws.csv differs from `record throws --scenario slope --seed 2010`"
    );
    let ball = dir.join("ball.json");
    let t = catchds()
        .args(["train", "ball", "--throws"])
        .arg(root.join("data/throws.csv"))
        .arg("--out")
        .arg(&ball)
        .output()
        .expect("runs");
    assert!(t.status.success(), "{}", String::from_utf8_lossy(&t.stderr));
    let surfaces = |throws: &std::path::Path, out: &std::path::Path| {
        catchds()
            .args(["train", "surfaces", "--throws"])
            .arg(throws)
            .arg("--ball")
            .arg(&ball)
            .arg("--out")
            .arg(out)
            .output()
            .expect("runs")
    };
    // The slope scene is a 20° plane (physics/scenarios/slope.toml).
    let out = dir.join("surfaces.json");
    let t = surfaces(&rolls, &out);
    let said = String::from_utf8_lossy(&t.stderr);
    assert!(t.status.success(), "{said}");
    assert!(said.contains("20.0° plane"), "{said}");
    assert!(out.exists());
    // Free-flight throws have nothing to roll on: a clear error, no file.
    let none = dir.join("none.json");
    let t = surfaces(&root.join("data/throws.csv"), &none);
    let said = String::from_utf8_lossy(&t.stderr);
    assert!(
        !t.status.success() && said.contains("record a scene where the ball rolls"),
        "{said}"
    );
    assert!(!none.exists());
}
