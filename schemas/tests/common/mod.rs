//! Helpers of the schemas tests and the fuzz example.
#![allow(dead_code)]

pub mod fuzz;
pub mod samples;

use catchds_schemas::*;

/// Runs the fuzz harness on every message type with `cases` payloads each; returns one
/// line per type, or the first failure.
pub fn fuzz_all(cases: usize, seed: u64) -> Result<Vec<(&'static str, fuzz::Report)>, fuzz::Failure> {
    use samples::*;
    macro_rules! each {
        ($($ty:ty => $samples:expr),* $(,)?) => {{
            let mut out = Vec::new();
            $(
                let s: Vec<$ty> = $samples;
                out.push((<$ty as codec::Message>::NAME, fuzz::run(&s, cases, seed)?));
            )*
            out
        }};
    }
    Ok(each! {
        JointState => vec![joint_state()],
        JointCommand => vec![joint_command()],
        BallObservation => vec![ball_observation()],
        CatchPlan => vec![catch_plan()],
        BallPrediction => vec![ball_prediction()],
        ResetRequest => vec![reset_request()],
        ResetReply => vec![reset_reply()],
        EpisodeEvent => vec![episode_event()],
        StepRequest => vec![step_request()],
        StepReply => vec![step_reply()],
        ServiceError => vec![service_error()],
        gym::GymReset => gym_reset(),
        gym::GymStep => vec![gym_step()],
        gym::Transition => vec![transition()],
        gym::Released => vec![released()],
        gym::BatchStep => vec![batch_step()],
        gym::BatchReply => vec![batch_reply()],
    })
}
