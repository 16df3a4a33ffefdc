//! `catchds view`: a running system's keys, live, into a [`Recorder`].
//!
//! Six subscribers (`right_arm/state`, `right_arm/command`, `ball/observation`,
//! `catch/plan`, `catch/prediction`, `sim/events`) put each sample's bytes, in the order
//! they arrive, into one bounded queue ([`QUEUE`] samples); one thread decodes and logs them.
//! Zenoh's threads never wait on the recording: a sample that finds the queue full is
//! counted as dropped ([`ViewStats::dropped`]), and memory stays bounded whatever the
//! viewer's speed. It only subscribes: it works as the secured router's `observer`.
//!
//! Episodes: a sample stamped before the last one of its key starts a new episode (the
//! simulation's reset, whose ball observations arrive first; the real robot's clock never
//! goes back, so it is one long episode), each its own tree `live/episode_<n>`. A stopping
//! view writes what is queued; one whose viewer takes nothing gives up after [`END_WAIT`].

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
/// How long a stopping view waits for its queue to take the end marker.
pub const END_WAIT: std::time::Duration = std::time::Duration::from_secs(10);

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
    /// Each key's latest stamp in the current episode.
    last_s: [Option<f64>; KEYS.len()],
}

/// A message's stamp \[s\].
trait Stamped {
    fn stamp(&self) -> f64;
}

macro_rules! stamped {
    ($($t:ty),*) => {$(impl Stamped for $t { fn stamp(&self) -> f64 { self.stamp_s } })*};
}
stamped!(
    JointState,
    JointCommand,
    BallObservation,
    CatchPlan,
    BallPrediction,
    EpisodeEvent
);

impl Writer {
    fn new_episode(&mut self) -> anyhow::Result<()> {
        self.last_s = [None; KEYS.len()];
        let root = format!("live/episode_{}", self.stats.episodes);
        self.stats.episodes += 1;
        self.recorder.begin_trial(&root, &[], &[])
    }

    fn handle(&mut self, key: Key, bytes: &[u8]) -> anyhow::Result<()> {
        match key {
            Key::State => self.log(key, bytes, |w, s: &JointState| w.recorder.joint_state(s)),
            Key::Command => self.log(key, bytes, |w, c: &JointCommand| w.recorder.joint_command(c)),
            Key::Ball => self.log(key, bytes, |w, b: &BallObservation| {
                w.recorder.ball_observation(b)
            }),
            Key::Plan => self.log(key, bytes, |w, p: &CatchPlan| w.recorder.plan(p)),
            Key::Prediction => self.log(key, bytes, |w, p: &BallPrediction| w.recorder.prediction(p)),
            Key::Event => self.log(key, bytes, |w, e: &EpisodeEvent| w.recorder.event(e)),
        }
    }

    /// Decodes a sample of `key` and logs it with `f` (in the first episode if none has
    /// begun); one that does not decode is counted and skipped.
    fn log<M: codec::Message + Stamped>(
        &mut self,
        key: Key,
        bytes: &[u8],
        f: impl FnOnce(&mut Self, &M) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let m = match codec::decode::<M>(bytes) {
            Ok(m) => m,
            Err(e) => return self.undecodable(key, &e),
        };
        // A clock gone back on any key (the ball's observations come first after a reset):
        // the simulation's reset, a new episode.
        let stamp = m.stamp();
        let back = self.last_s[key as usize].is_some_and(|l| stamp < l - 1e-9);
        if back || self.stats.episodes == 0 {
            self.new_episode()?;
        }
        self.last_s[key as usize] = Some(stamp);
        self.stats.received[key as usize] += 1;
        f(self, &m)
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
                last_s: [None; KEYS.len()],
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
    // The end marker, queued after every sample. A writer stuck on a viewer that takes
    // nothing (Rerun's gRPC client waits for it) is left behind after END_WAIT.
    let mut stats = tokio::task::spawn_blocking(move || {
        let deadline = std::time::Instant::now() + END_WAIT;
        let mut end = (None, Vec::new());
        loop {
            match tx.try_send(end) {
                Ok(()) => break,
                Err(mpsc::TrySendError::Full(back)) if std::time::Instant::now() < deadline => {
                    end = back;
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                Err(_) => {
                    return Err(anyhow::anyhow!(
                        "the recording did not take the last samples within {} s (a viewer that takes nothing?); they are lost",
                        END_WAIT.as_secs()
                    ));
                }
            }
        }
        writer.join().map_err(|_| anyhow::anyhow!("the view's writer thread panicked"))?
    })
    .await??;
    stats.dropped = dropped.load(Ordering::Relaxed);
    Ok(stats)
}
