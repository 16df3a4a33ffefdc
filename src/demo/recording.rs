//! `demo --record FILE.rrd`: each trial, as it completes, goes to a thread of its own that
//! logs it in the [`crate::viz`] layout, so the trials never wait on the recording (only
//! on a full queue of [`QUEUE`] trials, should the writer fall that far behind).

use std::sync::mpsc;
use std::thread::JoinHandle;

use anyhow::Context as _;
use catchds_schemas::messages::{BallObservation, BallPrediction, CatchPlan, EpisodeEvent, JointState};

use super::{TrialHook, TrialRecord};
use crate::viz::Recorder;

/// Trials the queue to the writer holds.
pub const QUEUE: usize = 16;

/// One trial as the writer gets it.
struct Job {
    root: String,
    parts: Vec<catchds_physics::Part>,
    true_path: Vec<[f64; 3]>,
    anchor: Vec<[f64; 3]>,
    states: Vec<JointState>,
    plans: Vec<CatchPlan>,
    predictions: Vec<BallPrediction>,
    balls: Vec<BallObservation>,
    event: Option<EpisodeEvent>,
}

/// A message of a trial, in the order the writer logs them at one stamp: the ball before
/// the state (as the physics publishes them), so the hand-to-ball distance of a state is to
/// the ball of its instant.
enum Item<'a> {
    Ball(&'a BallObservation),
    Anchor(f64, &'a [f64; 3]),
    State(&'a JointState),
    Plan(&'a CatchPlan),
    Prediction(&'a BallPrediction),
}

impl Item<'_> {
    fn stamp(&self) -> f64 {
        match self {
            Item::State(s) => s.stamp_s,
            Item::Ball(b) => b.stamp_s,
            Item::Anchor(t, _) => *t,
            Item::Plan(p) => p.stamp_s,
            Item::Prediction(p) => p.stamp_s,
        }
    }
}

/// The entity tree of a trial: `{scene}/seed_{seed}`.
pub fn trial_root(scene: &str, seed: u64) -> String {
    format!("{scene}/seed_{seed}")
}

fn log(recorder: &mut Recorder, job: &Job) -> anyhow::Result<()> {
    recorder.begin_trial(&job.root, &job.parts, &job.true_path)?;
    let mut items: Vec<Item> = Vec::with_capacity(
        job.states.len() + job.balls.len() + job.plans.len() + job.predictions.len() + job.anchor.len(),
    );
    items.extend(job.balls.iter().map(Item::Ball));
    items.extend(
        job.anchor
            .iter()
            .enumerate()
            .map(|(k, a)| Item::Anchor(k as f64 * catchds_physics::CONTROL_DT_S, a)),
    );
    items.extend(job.states.iter().map(Item::State));
    items.extend(job.plans.iter().map(Item::Plan));
    items.extend(job.predictions.iter().map(Item::Prediction));
    // Stable: at one stamp, the ball, the state, then what the controller made of them.
    items.sort_by(|a, b| a.stamp().total_cmp(&b.stamp()));
    let end = job.event.as_ref().map_or(f64::INFINITY, |e| e.stamp_s);
    for item in items.iter().filter(|i| i.stamp() <= end + 1e-9) {
        match item {
            Item::State(s) => recorder.joint_state(s)?,
            Item::Ball(b) => recorder.ball_observation(b)?,
            Item::Anchor(t, a) => recorder.anchor(*t, a)?,
            Item::Plan(p) => recorder.plan(p)?,
            Item::Prediction(p) => recorder.prediction(p)?,
        }
    }
    if let Some(e) = &job.event {
        recorder.event(e)?;
    }
    recorder.end_trial();
    Ok(())
}

/// The hook that hands each trial to a writer thread logging into `recorder`, and the
/// thread, which returns the messages logged once the hook is dropped.
pub fn writer(mut recorder: Recorder) -> (TrialHook, JoinHandle<anyhow::Result<u64>>) {
    let (tx, rx) = mpsc::sync_channel::<Job>(QUEUE);
    let thread = std::thread::Builder::new()
        .name("catchds-record".into())
        .spawn(move || {
            for job in rx {
                log(&mut recorder, &job).with_context(|| format!("recording {}", job.root))?;
            }
            let logged = recorder.logged();
            recorder.finish()?;
            Ok(logged)
        })
        .expect("spawning the recording thread");
    let hook: TrialHook = Box::new(move |scenario, (trial, truth, seen): &TrialRecord| {
        let job = Job {
            root: trial_root(&scenario.name, trial.seed),
            parts: truth.parts.clone(),
            true_path: truth
                .path
                .iter()
                .map(|p| [p.position_m.x, p.position_m.y, p.position_m.z])
                .collect(),
            anchor: truth.anchor.clone(),
            states: seen.states.clone(),
            // From the episode's first plan on, as the trial's metrics take them.
            plans: seen.plans[seen.plans.iter().rposition(|p| p.stamp_s <= 1e-9).unwrap_or(0)..].to_vec(),
            predictions: seen.predictions.clone(),
            balls: seen.balls.clone(),
            event: seen.event.clone(),
        };
        // A writer that failed says why in its result, once the trials are done; they go on.
        let _ = tx.send(job);
    });
    (hook, thread)
}
