//! What `catchds demo`, the main job, writes to stderr when it is not a terminal: no colour
//! codes, and by default neither the services' per-episode info lines nor warnings (a plain
//! run has nothing to warn about); `--log info` brings the info lines back.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

/// Stderr of a demo of `trials` throws with `extra` arguments, neither RUST_LOG nor NO_COLOR
/// set.
fn demo_stderr(trials: u32, extra: &[&str]) -> String {
    let out = common::catchds()
        .env_remove("RUST_LOG")
        .env_remove("NO_COLOR")
        .env_remove("ZENOH_CONFIG")
        .args(["demo", "--scenario", "throw", "--trials", &trials.to_string()])
        .args(extra)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "demo failed ({}):\n{err}", out.status);
    err
}

#[test]
fn the_demo_logs_nothing_by_default_and_never_colours_a_pipe() {
    let quiet = demo_stderr(1, &[]);
    for level in [" INFO ", " WARN ", " ERROR "] {
        assert!(
            !quiet.contains(level),
            "a default demo logged {level:?}:\n{quiet}"
        );
    }
    assert!(!quiet.contains('\u{1b}'), "escape codes in a pipe:\n{quiet:?}");

    let loud = demo_stderr(1, &["--log", "info"]);
    assert!(
        loud.contains(" INFO catchds_physics::service: reset episode="),
        "--log info did not log the episode's reset:\n{loud}"
    );
    assert!(!loud.contains('\u{1b}'), "escape codes in a pipe:\n{loud:?}");
}

#[test]
fn a_realtime_demo_refuses_no_observation_at_the_start_of_an_episode() {
    // In real time the physics service does not wait for the controller: the first ball
    // observation of an episode can reach the controller before the episode's first joint
    // state, which resets the catcher. It must wait for that state, not be refused against
    // the last episode's clock (or against none, at the start).
    let err = demo_stderr(2, &["--realtime", "--log", "warn"]);
    assert!(
        !err.contains("refused a ball observation"),
        "observations refused in a clean realtime run:\n{err}"
    );
}
