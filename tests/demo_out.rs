//! `catchds demo --out DIR`: the per-trial CSV, the summary JSON and the plots, which draw
//! the ball paths the controller published on `catch/prediction` beside the true path.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

#[test]
fn demo_out_writes_the_trials_the_summary_and_plots_with_the_predicted_ball_paths() {
    let dir = common::scratch("demo-out");
    let out = common::catchds()
        .args([
            "demo",
            "--scenario",
            "throw",
            "--trials",
            "2",
            "--seed",
            "1",
            "--log",
            "warn",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "demo --out failed: {err}");

    let csv = std::fs::read_to_string(dir.join("trials.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "a header and one row per trial:\n{csv}");
    assert!(rows[0].starts_with("scenario,seed,catchable"), "{}", rows[0]);
    assert!(
        rows[1].starts_with("throw,1,") && rows[2].starts_with("throw,2,"),
        "{csv}"
    );

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenarios"]["throw"]["trials"], 2, "{summary}");

    for png in ["paths_throw.png", "success.png"] {
        let bytes = std::fs::read(dir.join(png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{png} is not a PNG");
    }
    // Seed 1's throw is reached for, so the controller predicted its path while tracking
    // and reaching: the plot draws those predictions (orange, labelled once in the
    // legend) beside the true path.
    let svg = std::fs::read_to_string(dir.join("paths_throw.svg")).unwrap();
    assert!(
        svg.contains("ball (predicted, every 0.1 s)"),
        "no predicted path in the plot"
    );
    let orange = svg.matches("stroke=\"#ff7f0e\"").count();
    assert!(
        orange >= 3,
        "{orange} orange strokes: the legend's and at least one per view"
    );
}
