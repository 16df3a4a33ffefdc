//! Golden vectors of the gym protocol (`catchds_schemas::gym`), in files the Python
//! package's tests read too (`tests/python/test_golden.py`): each file is the hex of one
//! message as the codec writes it. Changing a file is a protocol change.
//!
//! `CATCHDS_WRITE_GOLDEN=1 cargo test --test gym_golden` writes them afresh (then look at
//! the diff before committing it).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::codec::{self, Message};
use catchds_schemas::gym::{
    ActionMode, BatchItem, BatchStep, GymInfo, GymReset, GymStep, Released, ResetParams, Timing, Transition,
};

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    let t = text.trim();
    (0..t.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&t[i..i + 2], 16).unwrap())
        .collect()
}

fn golden<M: Message + PartialEq + std::fmt::Debug>(name: &str, m: &M) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("golden")
        .join(format!("{name}.hex"));
    let bytes = codec::encode(m);
    if std::env::var_os("CATCHDS_WRITE_GOLDEN").is_some() {
        std::fs::write(&path, format!("{}\n", hex(&bytes))).unwrap();
    }
    let file = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (CATCHDS_WRITE_GOLDEN=1 writes it)", path.display()));
    assert_eq!(
        hex(&bytes),
        file.trim(),
        "{name}: the encoding changed (a protocol change)"
    );
    let back: M = codec::decode(&unhex(&file)).unwrap();
    assert_eq!(&back, m, "{name}: the golden bytes decode to another value");
}

fn reset() -> GymReset {
    GymReset::new(
        7,
        ResetParams {
            seed: Some(3),
            scenario: Some("throw".into()),
            action_mode: ActionMode::Task,
            expert: true,
        },
    )
}

#[test]
fn gym_reset() {
    golden("gym_reset", &reset());
}

#[test]
fn gym_reset_release() {
    let mut r = reset();
    r.params = ResetParams::default();
    r.release = true;
    golden("gym_reset_release", &r);
}

#[test]
fn gym_step() {
    golden(
        "gym_step",
        &GymStep::new(7, vec![0.5, -0.25, 0.0, 1.0, -1.0, 0.125, 0.75]),
    );
}

#[test]
fn batch_step() {
    golden(
        "batch_step",
        &BatchStep {
            version: PROTOCOL_VERSION,
            client: 9,
            items: vec![
                BatchItem {
                    env: "0".into(),
                    action: Some(vec![0.5; 16]),
                    reset: None,
                },
                BatchItem {
                    env: "1".into(),
                    action: None,
                    reset: Some(ResetParams {
                        seed: Some(11),
                        ..ResetParams::default()
                    }),
                },
            ],
        },
    );
}

#[test]
fn transition() {
    let mut info = GymInfo::running(3, "throw".into(), 12, 0.24, 0.8125);
    info.reward_approach = -0.5;
    golden(
        "transition",
        &Transition {
            version: PROTOCOL_VERSION,
            env: "0".into(),
            episode: 2,
            obs: vec![0.0, 0.5, -1.25, 2.0],
            reward: -0.5,
            terminated: false,
            truncated: true,
            info,
            timing: Timing {
                physics_us: 250.0,
                env_us: 300.0,
                server_us: 350.0,
            },
        },
    );
}

#[test]
fn released() {
    golden(
        "released",
        &Released {
            version: PROTOCOL_VERSION,
            env: "0".into(),
            episodes: 4,
        },
    );
}
