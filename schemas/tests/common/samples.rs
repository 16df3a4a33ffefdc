//! Sample messages: the values the golden vectors pin (`tests/codec.rs`), and the gym
//! protocol's golden files (`schemas/golden/*.hex`) decoded; the fuzz harness mutates their
//! encodings.
#![allow(dead_code, clippy::unwrap_used)]

use catchds_schemas::codec;
use catchds_schemas::gym::{BatchReply, BatchStep, GymReset, GymStep, Released, Transition};
use catchds_schemas::*;

pub fn joint_state() -> JointState {
    let mut q = [0.0; 16];
    let mut qd = [0.0; 16];
    for i in 0..16 {
        q[i] = 0.125 * i as f64;
        qd[i] = -0.5 * i as f64;
    }
    JointState::new(1.5, q, qd)
}

pub fn joint_command() -> JointCommand {
    let mut q = [0.0; 16];
    q[3] = 0.75;
    JointCommand::new(2.0, 7, q)
}

pub fn catch_plan() -> CatchPlan {
    CatchPlan {
        version: PROTOCOL_VERSION,
        stamp_s: 0.5,
        catchable: true,
        target: [-0.25, 0.125, 0.0, 1.0, 0.0, 0.0, 0.0],
        duration_s: 0.75,
        predicted_s: 0.8125,
        lambda: 1.25,
        phase: Phase::Reach,
    }
}

pub fn reset_reply() -> ResetReply {
    ResetReply {
        version: PROTOCOL_VERSION,
        episode: 3,
        scenario: "throw".into(),
        seed: 42,
        stamp_s: 0.0,
    }
}

pub fn episode_event() -> EpisodeEvent {
    EpisodeEvent {
        version: PROTOCOL_VERSION,
        episode: 3,
        stamp_s: 2.5,
        outcome: Outcome::Caught,
        contact_time_s: Some(1.25),
        catch_position_m: Some([-0.25, 0.125, 0.0]),
        ball_speed_at_contact_mps: Some(4.5),
        reason: "ball held 0.5 s".into(),
    }
}

pub fn step_request() -> StepRequest {
    StepRequest::new(5).after_command(0.25)
}

pub fn step_reply() -> StepReply {
    StepReply {
        version: PROTOCOL_VERSION,
        episode: 3,
        stamp_s: 0.5,
        outcome: None,
        commands_refused: 2,
        command_late: false,
    }
}

pub fn service_error() -> ServiceError {
    ServiceError::new(ErrorKind::UnknownScenario, "no")
}

pub fn ball_observation() -> BallObservation {
    BallObservation::new(1.25, [-1.0, 0.5, 0.25])
}

pub fn reset_request() -> ResetRequest {
    ResetRequest::new("throw", 42)
}

pub fn ball_prediction() -> BallPrediction {
    let mut p = BallPrediction::new(0.5, 0.05);
    p.positions_m = vec![[-1.0, 0.5, 0.25], [-0.9, 0.45, 0.3], [-0.8, 0.4, 0.33]];
    p
}

/// The bytes of `schemas/golden/{name}.hex`.
pub fn golden_file(name: &str) -> Vec<u8> {
    let path = format!("{}/golden/{name}.hex", env!("CARGO_MANIFEST_DIR"));
    let t = std::fs::read_to_string(&path).unwrap();
    let t = t.trim();
    (0..t.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&t[i..i + 2], 16).unwrap())
        .collect()
}

fn from_golden<M: codec::Message>(name: &str) -> M {
    codec::decode(&golden_file(name)).unwrap()
}

pub fn gym_reset() -> Vec<GymReset> {
    vec![from_golden("gym_reset"), from_golden("gym_reset_release")]
}

pub fn gym_step() -> GymStep {
    from_golden("gym_step")
}

pub fn transition() -> Transition {
    from_golden("transition")
}

pub fn released() -> Released {
    from_golden("released")
}

pub fn batch_step() -> BatchStep {
    from_golden("batch_step")
}

pub fn batch_reply() -> BatchReply {
    let t = transition();
    let dim = t.obs.len();
    BatchReply::from_transitions(vec![t.clone(), t], dim, 12.5, 2)
}
