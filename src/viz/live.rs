//! `catchds view`: a running system's keys, live, into a [`Recorder`].
//!
//! Six subscribers (`right_arm/state`, `right_arm/command`, `ball/observation`,
//! `catch/plan`, `catch/prediction`, `sim/events`) put each sample's bytes, in the order
//! they arrive, into one bounded queue ([`QUEUE`] samples); one thread decodes and logs them.
//! Zenoh's threads never wait on the recording: a sample that finds the queue full is
//! counted as dropped ([`ViewStats::dropped`]), and memory stays bounded whatever the
//! viewer's speed. It only subscribes: it works as the secured router's `observer`.
//!
//! Episodes: a joint state stamped before the last one starts a new episode (the
//! simulation's reset; the real robot's clock never goes back, so it is one long episode),
//! each its own tree `live/episode_<n>`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;

use catchds_schemas::codec;
use catchds_schemas::keys::{self, RobotName};
use catchds_schemas::messages::{
    BallObservation, BallPrediction, CatchPlan, EpisodeEvent, JointCommand, JointState,
};
use zenoh::Session;

use super::Recorder;

/// Samples the queue to the writer holds (about 40 s of a 50 Hz system's six keys).
pub const QUEUE: usize = 1 << 14;

/// The keys `view` subscribes to, in [`ViewStats::received`] order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Key {
    State,
    Command,
    Ball,
    Plan,
    Prediction,
    Event,
}

const KEYS: [Key; 6] = [
    Key::State,
    Key::Command,
    Key::Ball,
    Key::Plan,
    Key::Prediction,
    Key::Event,
];

/// What a view saw and did.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct ViewStats {
    /// Samples decoded and logged, per key: state, command, ball, plan, prediction, event.
    pub received: [u64; 6],
    /// Samples lost to a full queue.
    pub dropped: u64,
    /// Samples that did not decode (logged as warnings, skipped).
    pub undecodable: u64,
    /// Episodes seen.
    pub episodes: u64,
}

fn key_name(robot: &RobotName, k: Key) -> String {
    match k {
        Key::State => keys::joint_state(robot),
        Key::Command => keys::joint_command(robot),
        Key::Ball => keys::ball_observation(robot),
        Key::Plan => keys::catch_plan(robot),
        Key::Prediction => keys::catch_prediction(robot),
        Key::Event => keys::sim_events(robot),
    }
}

struct Writer {
    recorder: Recorder,
    stats: ViewStats,
    last_state_s: Option<f64>,
}

impl Writer {
    fn new_episode(&mut self) -> anyhow::Result<()> {
        let root = format!("live/episode_{}", self.stats.episodes);
        self.stats.episodes += 1;
        self.recorder.begin_trial(&root, &[], &[])
    }

    fn handle(&mut self, key: Key, bytes: &[u8]) -> anyhow::Result<()> {
        let logged = match key {
            Key::State => codec::decode::<JointState>(bytes).map(|s| {
                let back = self.last_state_s.is_some_and(|l| s.stamp_s < l - 1e-9);
                self.last_state_s = Some(s.stamp_s);
                (back, Some(s))
            }),
            _ => Ok((false, None)),
        };
        let (back, state) = match logged {
            Ok(x) => x,
            Err(e) => return self.undecodable(key, &e),
        };
        if back || self.stats.episodes == 0 {
            self.new_episode()?;
        }
        let result = match key {
            Key::State => match state {
                Some(s) => self.recorder.joint_state(&s),
                None => Ok(()),
            },
            Key::Command => match codec::decode::<JointCommand>(bytes) {
                Ok(c) => self.recorder.joint_command(&c),
                Err(e) => return self.undecodable(key, &e),
            },
            Key::Ball => match codec::decode::<BallObservation>(bytes) {
                Ok(b) => self.recorder.ball_observation(&b),
                Err(e) => return self.undecodable(key, &e),
            },
            Key::Plan => match codec::decode::<CatchPlan>(bytes) {
                Ok(p) => self.recorder.plan(&p),
                Err(e) => return self.undecodable(key, &e),
            },
            Key::Prediction => match codec::decode::<BallPrediction>(bytes) {
                Ok(p) => self.recorder.prediction(&p),
                Err(e) => return self.undecodable(key, &e),
            },
            Key::Event => match codec::decode::<EpisodeEvent>(bytes) {
                Ok(e) => self.recorder.event(&e),
                Err(e) => return self.undecodable(key, &e),
            },
        };
        self.stats.received[key as usize] += 1;
        result
    }

    fn undecodable(&mut self, key: Key, e: &dyn std::fmt::Display) -> anyhow::Result<()> {
        self.stats.undecodable += 1;
        tracing::warn!("view: a {key:?} sample that does not decode, skipped: {e}");
        Ok(())
    }
}

/// Subscribes to `robot`'s keys on `session` and logs what arrives into `recorder` until
/// `stop` resolves; then flushes the recording and returns what it saw.
pub async fn run(
    session: &Session,
    robot: &RobotName,
    recorder: Recorder,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<ViewStats> {
    let (tx, rx) = mpsc::sync_channel::<(Option<Key>, Vec<u8>)>(QUEUE);
    let dropped = Arc::new(AtomicU64::new(0));
    let mut subscribers = Vec::with_capacity(KEYS.len());
    for key in KEYS {
        let tx = tx.clone();
        let dropped = dropped.clone();
        let sub = session
            .declare_subscriber(key_name(robot, key))
            .callback(move |sample| {
                if tx
                    .try_send((Some(key), sample.payload().to_bytes().into_owned()))
                    .is_err()
                {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            })
            .await
            .map_err(crate::net::zenoh_error)?;
        subscribers.push(sub);
    }
    let writer = std::thread::Builder::new().name("catchds-view".into()).spawn(
        move || -> anyhow::Result<ViewStats> {
            let mut w = Writer {
                recorder,
                stats: ViewStats::default(),
                last_state_s: None,
            };
            // Until the end marker (None) that follows the last sample.
            while let Ok((Some(key), bytes)) = rx.recv() {
                w.handle(key, &bytes)?;
            }
            w.recorder.finish()?;
            Ok(w.stats)
        },
    )?;
    stop.await;
    for sub in subscribers {
        sub.undeclare().await.map_err(crate::net::zenoh_error)?;
    }
    // The end marker, queued after every sample (waiting for room, never dropped).
    let mut stats = tokio::task::spawn_blocking(move || {
        let _ = tx.send((None, Vec::new()));
        writer.join()
    })
    .await?
    .map_err(|_| anyhow::anyhow!("the view's writer thread panicked"))??;
    stats.dropped = dropped.load(Ordering::Relaxed);
    Ok(stats)
}
