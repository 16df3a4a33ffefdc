//! 3-D recordings of catches in Rerun (cargo feature `rerun`): what `demo --record`,
//! `sim --record` and `catchds view` write or stream.
//!
//! # Layout
//! One recording per run; **one entity tree per trial** (`throw/seed_1/…`,
//! `sim/wire/seed_3/…`, `live/episode_2/…`), and two timelines, both on the simulation
//! clock:
//! - `sim_time`: the trial's own clock, from 0 at its reset. Every trial starts at 0, so
//!   trials of a scene can be laid over each other and compared (show two trees at once).
//! - `run_time`: the trials one after another (each starts where the last ended). Scrub it
//!   to replay the run; each trial's tree is cleared at its end on this timeline, so one
//!   trial shows at a time (on `sim_time` a trial keeps its last state).
//!
//! A tree per trial rather than a timeline per trial: a timeline per trial would give the
//! viewer's timeline menu hundreds of entries and nothing to compare side by side, while
//! trees keep every trial selectable by path and let the two timelines above serve both
//! uses.
//!
//! Each tree holds (few entities, one row per period: a recording's size is mostly
//! per-entity and per-row overhead):
//! - `robot/arm`: the arm links' capsules, posed every period from the joint state;
//!   `robot/hand`: the palm's box and the finger segments, in the palm frame (the entity's
//!   transform, every period; the fingers when the hand joints move); `robot/torso`; all
//!   drawn as the physics world builds them ([`catchds_physics::World::parts`]);
//!   `robot/joints`: the 16 joint angles, one named series each; `robot/command`: the 16
//!   commanded ones (`view` only: the demo does not keep the commands);
//! - `ball`: the ball and its trail (the last [`TRAIL`] positions, at most one a period);
//!   `ball/true_path` where the run knows it (the demo's replay of the scene with the arm at
//!   rest);
//! - `scene`: the ground, the slope, its rails and obstacles; `scene/wire`: the wire's
//!   anchor and the wire (demo and sim: `view` sees no scene on the keys, and draws none);
//! - `plan`: the path planned on (every other point), the catch point and the palm
//!   direction while the plan aims; `timing`: λ, the wanted duration T and T̂ at the current
//!   λ (Eq. 2–6), as three series; `approach`: ρ (the grasp) and the hand's distance to the
//!   ball \[m\];
//! - `phase` (the catcher's phase, as text at each change) and `outcome` (the episode's
//!   end: caught, dropped or not attempted, with the contact point).
//!
//! The static `workspace` entity holds the reachable workspace's boundary as points. Demo
//! and sim recordings carry only the two simulation timelines; `view` keeps Rerun's
//! `log_time` (the wall clock) too.
//!
//! Logging goes through [`Recorder`]'s methods, one per message of the robot's keys, so the
//! demo (after each trial, from what crossed the network), `sim` (each period, from the
//! world) and `view` (live, from the keys) write the same layout.

mod geometry;
pub mod live;

use std::collections::VecDeque;

use anyhow::Context as _;
use catchds_physics::{Attach, Part};
use catchds_robot::kinematics::ArmKinematics;
use catchds_robot::{ARM_DOF, BOARD_DOF, HAND_DOF, Robot};
use catchds_schemas::messages::{
    BallObservation, BallPrediction, CatchPlan, EpisodeEvent, JointCommand, JointState, Outcome, Phase,
};
use nalgebra::{Isometry3, Vector3};
use rerun::RecordingStream;

pub use geometry::workspace_boundary;
use geometry::{Coloured, Solid, log_solids};

/// Ball positions the trail keeps.
pub const TRAIL: usize = 15;
/// How far a hand joint moves before the fingers are drawn again \[rad\] (0.3°).
pub const FINGER_STEP_RAD: f64 = 0.005;
/// The application id of catchds' recordings.
pub const APPLICATION_ID: &str = "catchds";

/// Where a recording goes.
#[derive(Debug, Clone)]
pub enum Sink {
    /// An `.rrd` file.
    File(std::path::PathBuf),
    /// A new viewer (`rerun` on PATH, from `pip install rerun-sdk`).
    Spawn,
    /// A running viewer at this gRPC URL (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(String),
}

/// A recording stream to `sink`. A `live` one (`catchds view`) keeps Rerun's `log_time`
/// timeline (the wall clock) beside the simulation's. Files have no footer: its per-chunk
/// index grows in memory for the whole run (rerun issue 12623: 217 MB after 10 minutes of
/// `view`), costs a third of the writer's time and 30 % of a demo file;
/// `rerun rrd optimize` adds one afterwards.
pub fn open(sink: &Sink, live: bool) -> anyhow::Result<RecordingStream> {
    let builder = rerun::RecordingStreamBuilder::new(APPLICATION_ID);
    let rec = match sink {
        Sink::File(path) => {
            let what = || format!("opening the recording {}", path.display());
            let rec = builder.buffered().with_context(what)?;
            let options = rerun::sink::FileSinkOptions { write_footer: false };
            let file = rerun::sink::FileSink::with_options(path, options).with_context(what)?;
            rec.set_sink(Box::new(file));
            rec
        }
        Sink::Spawn => builder
            .spawn()
            .context("spawning a Rerun viewer (`rerun` on PATH: pip install rerun-sdk==0.36.3)")?,
        Sink::Connect(url) => builder
            .connect_grpc_opts(url.clone())
            .with_context(|| format!("connecting to the Rerun viewer at {url}"))?,
    };
    rec.set_log_time_enabled(live);
    Ok(rec)
}

/// A [`Recorder`] to `sink` for `robot`, its parts drawn as a world of `world` builds them
/// (`live`: as [`open`]).
pub fn recorder(
    sink: &Sink,
    live: bool,
    robot: &Robot,
    world: &catchds_physics::WorldConfig,
) -> anyhow::Result<Recorder> {
    let w = catchds_physics::World::new(robot, *world).context("building the world whose parts are drawn")?;
    Recorder::new(open(sink, live)?, robot, &w.parts(), world.ball.radius_m)
}

/// The trial being logged.
struct TrialState {
    root: String,
    /// Start of the trial on `run_time` \[s\].
    offset_s: f64,
    /// Latest stamp logged \[s\].
    last_s: f64,
    /// When each stream was last logged, for the rate: state, ball, plan, prediction,
    /// command.
    logged_at: [f64; 5],
    hand: Option<[f64; HAND_DOF]>,
    trail: VecDeque<[f32; 3]>,
    trail_s: f64,
    phase: Option<Phase>,
    palm: Option<Vector3<f64>>,
    ball: Option<Vector3<f64>>,
    rho: f64,
    aiming: bool,
    ended: bool,
}

/// The streams a rate applies to.
#[derive(Clone, Copy)]
enum Stream {
    State = 0,
    Ball = 1,
    Plan = 2,
    Prediction = 3,
    Command = 4,
}

/// Logs trials in the [module](self) layout.
pub struct Recorder {
    rec: RecordingStream,
    kin: ArmKinematics,
    joint_names: Vec<String>,
    /// The arm links' solids and the link each rides on.
    arm: Vec<Coloured>,
    arm_links: Vec<usize>,
    /// The palm's solids (palm frame).
    palm: Vec<Coloured>,
    /// The finger segments' solids (segment frames) and their segment.
    fingers: Vec<Coloured>,
    finger_segments: Vec<usize>,
    torso: Vec<Coloured>,
    ball_radius_m: f32,
    /// Least time between two logged samples of a stream \[s\] (0: every sample).
    period_s: f64,
    /// Where the next trial starts on `run_time` \[s\].
    next_offset_s: f64,
    trial: Option<TrialState>,
    logged: u64,
}

fn f32s(v: &[f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

const ARM_RGB: [u8; 3] = [200, 200, 210];
const HAND_RGB: [u8; 3] = [230, 170, 120];
const TORSO_RGB: [u8; 3] = [150, 150, 160];
const SCENE_RGB: [u8; 3] = [110, 130, 110];

impl Recorder {
    /// A recorder on `rec` for `robot`, whose parts are drawn as `parts` (a world's
    /// [`catchds_physics::World::parts`]: those on the arm and the torso are kept) with a ball
    /// of `ball_radius_m`; logs the robot's workspace boundary (static).
    pub fn new(
        rec: RecordingStream,
        robot: &Robot,
        parts: &[Part],
        ball_radius_m: f64,
    ) -> anyhow::Result<Self> {
        let kin = robot.kinematics().clone();
        let (mut arm, mut arm_links, mut palm, mut fingers, mut finger_segments, mut torso) = (
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
        );
        for p in parts.iter().filter(|p| is_robot(p)) {
            let solid = Solid::of(p);
            match p.attach {
                Attach::ArmLink(_) if p.name == "palm" => palm.push((solid, HAND_RGB)),
                Attach::ArmLink(i) => {
                    arm.push((solid, ARM_RGB));
                    arm_links.push(i);
                }
                Attach::Finger(k) => {
                    fingers.push((solid, HAND_RGB));
                    finger_segments.push(k);
                }
                Attach::Fixed => torso.push((solid, TORSO_RGB)),
            }
        }
        let boundary = workspace_boundary(&kin)?;
        rec.log_static(
            "workspace",
            &rerun::Points3D::new(boundary)
                .with_radii([0.002])
                .with_colors([rerun::Color::from_rgb(150, 185, 245)]),
        )?;
        rec.log_static("/", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        Ok(Self {
            rec,
            kin,
            joint_names: robot
                .description()
                .board_joint_names()
                .map(str::to_owned)
                .to_vec(),
            arm,
            arm_links,
            palm,
            fingers,
            finger_segments,
            torso,
            ball_radius_m: ball_radius_m as f32,
            period_s: 0.0,
            next_offset_s: 0.0,
            trial: None,
            logged: 0,
        })
    }

    /// Logs at most `hz` samples a second of each stream (joint states, ball positions,
    /// plans, predictions; events and phase changes always); `None` logs every sample.
    pub fn with_rate(mut self, hz: Option<f64>) -> Self {
        self.period_s = hz.map_or(0.0, |hz| 1.0 / hz - 1e-6);
        self
    }

    /// Messages logged so far.
    pub fn logged(&self) -> u64 {
        self.logged
    }

    /// The stream (to flush it).
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    fn at(&self, stamp_s: f64) {
        if let Some(t) = &self.trial {
            self.rec.set_duration_secs("sim_time", stamp_s);
            self.rec.set_duration_secs("run_time", t.offset_s + stamp_s);
        }
    }

    fn root(&self) -> String {
        self.trial.as_ref().map_or_else(String::new, |t| t.root.clone())
    }

    /// Starts the trial whose tree is `root` (ending the one before), with the scene's fixed
    /// parts `scene` (a world's parts: the ground and the scene's own are kept) and, if
    /// known, the ball's `true_path` (root frame \[m\]).
    pub fn begin_trial(&mut self, root: &str, scene: &[Part], true_path: &[[f64; 3]]) -> anyhow::Result<()> {
        self.end_trial();
        self.trial = Some(TrialState {
            root: root.trim_matches('/').to_string(),
            offset_s: self.next_offset_s,
            last_s: 0.0,
            logged_at: [f64::NEG_INFINITY; 5],
            hand: None,
            trail: VecDeque::with_capacity(TRAIL),
            trail_s: f64::NEG_INFINITY,
            phase: None,
            palm: None,
            ball: None,
            rho: f64::NAN,
            aiming: false,
            ended: false,
        });
        self.at(0.0);
        let root = self.root();
        let names = self.joint_names.iter().map(String::as_str);
        self.rec.log(
            format!("{root}/robot/joints"),
            &rerun::SeriesLines::new().with_names(names),
        )?;
        self.rec.log(
            format!("{root}/timing"),
            &rerun::SeriesLines::new().with_names(["lambda", "T", "T_hat"]),
        )?;
        self.rec.log(
            format!("{root}/approach"),
            &rerun::SeriesLines::new().with_names(["rho", "hand_to_ball_m"]),
        )?;
        let fixed = vec![Isometry3::identity(); self.torso.len()];
        log_solids(
            &self.rec,
            &format!("{root}/robot/torso"),
            &self.torso,
            &fixed,
            true,
        )?;
        let palm = vec![Isometry3::identity(); self.palm.len()];
        log_solids(&self.rec, &format!("{root}/robot/hand"), &self.palm, &palm, true)?;
        let scene: Vec<Coloured> = scene
            .iter()
            .filter(|p| !is_robot(p))
            .map(|p| (Solid::of(&drawn(p)), SCENE_RGB))
            .collect();
        let fixed = vec![Isometry3::identity(); scene.len()];
        log_solids(&self.rec, &format!("{root}/scene"), &scene, &fixed, true)?;
        if !true_path.is_empty() {
            self.rec.log(
                format!("{root}/ball/true_path"),
                &rerun::LineStrips3D::new([true_path.iter().map(f32s).collect::<Vec<_>>()])
                    .with_radii([0.002])
                    .with_colors([rerun::Color::from_unmultiplied_rgba(255, 90, 70, 110)]),
            )?;
        }
        Ok(())
    }

    /// Ends the current trial: clears its tree after its last stamp, and moves `run_time` on.
    pub fn end_trial(&mut self) {
        let Some(t) = self.trial.take() else { return };
        let end = t.last_s + catchds_physics::CONTROL_DT_S;
        // On run_time only: on sim_time each trial keeps its last state, to compare trials.
        self.rec.disable_timeline("sim_time");
        self.rec.set_duration_secs("run_time", t.offset_s + end);
        let _ = self.rec.log(t.root.as_str(), &rerun::Clear::recursive());
        self.next_offset_s = t.offset_s + end;
    }

    /// Whether a sample of `stream` at `stamp_s` is to be logged (the rate); sets the clock.
    fn take(&mut self, stream: Option<Stream>, stamp_s: f64) -> bool {
        let period = self.period_s;
        let Some(t) = &mut self.trial else { return false };
        if let Some(s) = stream {
            let last = &mut t.logged_at[s as usize];
            if stamp_s < *last + period && stamp_s >= *last {
                return false;
            }
            *last = stamp_s;
        }
        t.last_s = t.last_s.max(stamp_s);
        self.at(stamp_s);
        self.logged += 1;
        true
    }

    /// A joint state: the arm's links and hand, and the joint series.
    pub fn joint_state(&mut self, s: &JointState) -> anyhow::Result<()> {
        if s.q.len() != BOARD_DOF || !self.take(Some(Stream::State), s.stamp_s) {
            return Ok(());
        }
        let mut q = [0.0; BOARD_DOF];
        q.copy_from_slice(&s.q);
        let root = self.root();
        self.rec
            .log(format!("{root}/robot/joints"), &rerun::Scalars::new(q))?;
        let links: Vec<Isometry3<f64>> = (0..ARM_DOF)
            .map(|i| Attach::ArmLink(i).frame(&self.kin, &q))
            .collect();
        let bodies: Vec<Isometry3<f64>> = self.arm_links.iter().map(|&i| links[i]).collect();
        let first = self.trial.as_ref().is_some_and(|t| t.hand.is_none());
        log_solids(&self.rec, &format!("{root}/robot/arm"), &self.arm, &bodies, first)?;
        let palm = links[ARM_DOF - 1];
        self.rec
            .log(format!("{root}/robot/hand"), &geometry::transform(&palm))?;
        let mut hand = [0.0; HAND_DOF];
        hand.copy_from_slice(&q[ARM_DOF..]);
        let t = self.trial.as_mut().expect("a trial");
        t.palm = Some(palm.translation.vector);
        let first = t.hand.is_none();
        // The fingers again when a hand joint has moved by more than FINGER_STEP_RAD.
        let moved = t
            .hand
            .is_none_or(|h| h.iter().zip(&hand).any(|(a, b)| (a - b).abs() > FINGER_STEP_RAD));
        if moved {
            t.hand = Some(hand);
            let segs = catchds_physics::hand::segment_poses(&hand);
            let bodies: Vec<Isometry3<f64>> = self.finger_segments.iter().map(|&k| segs[k]).collect();
            log_solids(
                &self.rec,
                &format!("{root}/robot/hand"),
                &self.fingers,
                &bodies,
                first,
            )?;
        }
        self.approach()
    }

    /// A command: its 16 targets as a series beside the joint angles.
    pub fn joint_command(&mut self, c: &JointCommand) -> anyhow::Result<()> {
        if !self.take(Some(Stream::Command), c.stamp_s) {
            return Ok(());
        }
        let root = self.root();
        self.rec.log(
            format!("{root}/robot/command"),
            &rerun::Scalars::new(c.q.iter().copied()),
        )?;
        Ok(())
    }

    /// A ball position (an observation, or the true ball): the ball, and its trail once a
    /// control period.
    pub fn ball(&mut self, stamp_s: f64, position_m: &[f64; 3]) -> anyhow::Result<()> {
        if !self.take(Some(Stream::Ball), stamp_s) {
            return Ok(());
        }
        let root = self.root();
        let p = f32s(position_m);
        let t = self.trial.as_mut().expect("a trial");
        t.ball = Some(Vector3::from(*position_m));
        let mut ball = rerun::Points3D::new([p])
            .with_radii([self.ball_radius_m])
            .with_colors([rerun::Color::from_rgb(230, 60, 40)]);
        if stamp_s >= t.trail_s + catchds_physics::CONTROL_DT_S - 1e-6 {
            t.trail_s = stamp_s;
            if t.trail.len() == TRAIL {
                t.trail.pop_front();
            }
            t.trail.push_back(p);
            if t.trail.len() >= 2 {
                let trail: Vec<[f32; 3]> = t.trail.iter().copied().collect();
                self.rec.log(
                    format!("{root}/ball"),
                    &rerun::LineStrips3D::new([trail])
                        .with_radii([0.003])
                        .with_colors([rerun::Color::from_unmultiplied_rgba(230, 60, 40, 140)]),
                )?;
            }
        } else {
            ball = rerun::Points3D::update_fields().with_positions([p]);
        }
        self.rec.log(format!("{root}/ball"), &ball)?;
        Ok(())
    }

    /// A ball observation from `ball/observation`.
    pub fn ball_observation(&mut self, b: &BallObservation) -> anyhow::Result<()> {
        self.ball(b.stamp_s, &b.position_m)
    }

    /// ρ (of the latest plan) and the hand's distance to the (latest) ball, each period
    /// once both the palm and the ball are known.
    fn approach(&mut self) -> anyhow::Result<()> {
        let Some(t) = &self.trial else { return Ok(()) };
        if let (Some(palm), Some(ball)) = (t.palm, t.ball) {
            let root = t.root.clone();
            let rho = t.rho;
            self.rec.log(
                format!("{root}/approach"),
                &rerun::Scalars::new([rho, (palm - ball).norm()]),
            )?;
        }
        Ok(())
    }

    /// A plan: the catch point and palm direction (while it aims), λ, T, T̂, ρ, and the
    /// phase when it changes.
    pub fn plan(&mut self, p: &CatchPlan) -> anyhow::Result<()> {
        let phase_changed = self.trial.as_ref().is_some_and(|t| t.phase != Some(p.phase));
        if !self.take(Some(Stream::Plan), p.stamp_s) && !phase_changed {
            return Ok(());
        }
        self.at(p.stamp_s);
        let root = self.root();
        self.rec.log(
            format!("{root}/timing"),
            &rerun::Scalars::new([p.lambda, p.duration_s, p.predicted_s]),
        )?;
        let aiming = p.catchable && matches!(p.phase, Phase::Track | Phase::Reach | Phase::Close);
        let t = self.trial.as_mut().expect("a trial");
        t.rho = p.target[6];
        let was_aiming = std::mem::replace(&mut t.aiming, aiming);
        t.phase = Some(p.phase);
        if aiming {
            let x = [p.target[0], p.target[1], p.target[2]];
            let o = [p.target[3] * 0.08, p.target[4] * 0.08, p.target[5] * 0.08];
            self.rec.log(
                format!("{root}/plan"),
                &rerun::Points3D::new([f32s(&x)])
                    .with_radii([0.012])
                    .with_colors([rerun::Color::from_rgb(60, 200, 90)]),
            )?;
            self.rec.log(
                format!("{root}/plan"),
                &rerun::Arrows3D::from_vectors([f32s(&o)])
                    .with_origins([f32s(&x)])
                    .with_colors([rerun::Color::from_rgb(60, 200, 90)]),
            )?;
        } else if was_aiming {
            let none: [[f32; 3]; 0] = [];
            self.rec.log(
                format!("{root}/plan"),
                &rerun::Points3D::update_fields().with_positions(none),
            )?;
            self.rec.log(
                format!("{root}/plan"),
                &rerun::Arrows3D::update_fields()
                    .with_vectors(none)
                    .with_origins(none),
            )?;
        }
        if phase_changed {
            self.rec.log(
                format!("{root}/phase"),
                &rerun::TextLog::new(phase_name(p.phase)).with_level(rerun::TextLogLevel::INFO),
            )?;
        }
        Ok(())
    }

    /// The path the controller planned on this tick (every other point, and the last).
    pub fn prediction(&mut self, p: &BallPrediction) -> anyhow::Result<()> {
        if !self.take(Some(Stream::Prediction), p.stamp_s) {
            return Ok(());
        }
        let root = self.root();
        let n = p.positions_m.len();
        let path: Vec<[f32; 3]> = p
            .positions_m
            .iter()
            .enumerate()
            .filter(|(k, _)| k % 2 == 0 || k + 1 == n)
            .map(|(_, x)| f32s(x))
            .collect();
        self.rec.log(
            format!("{root}/plan"),
            &rerun::LineStrips3D::new([path])
                .with_radii([0.0025])
                .with_colors([rerun::Color::from_rgb(70, 130, 240)]),
        )?;
        Ok(())
    }

    /// The episode's end: the outcome as text, and the contact point if any.
    pub fn event(&mut self, e: &EpisodeEvent) -> anyhow::Result<()> {
        if self.trial.as_ref().is_none_or(|t| t.ended) || !self.take(None, e.stamp_s) {
            return Ok(());
        }
        if let Some(t) = &mut self.trial {
            t.ended = true;
        }
        let root = self.root();
        let (word, level) = match e.outcome {
            Outcome::Caught => ("caught", rerun::TextLogLevel::INFO),
            Outcome::Missed => ("dropped", rerun::TextLogLevel::WARN),
            Outcome::Rejected => ("not attempted", rerun::TextLogLevel::WARN),
        };
        let mut text = format!("{word}: {}", e.reason);
        if let Some(c) = e.contact_time_s {
            text.push_str(&format!(" (first contact at {c:.3} s)"));
        }
        self.rec.log(
            format!("{root}/outcome"),
            &rerun::TextLog::new(text).with_level(level),
        )?;
        if let Some(at) = e.catch_position_m {
            self.rec.log(
                format!("{root}/outcome"),
                &rerun::Points3D::new([f32s(&at)])
                    .with_radii([0.01])
                    .with_colors([rerun::Color::from_rgb(250, 210, 40)]),
            )?;
        }
        Ok(())
    }

    /// The wire scene's anchor and the wire to the ball.
    pub fn anchor(&mut self, stamp_s: f64, anchor_m: &[f64; 3]) -> anyhow::Result<()> {
        let ball = self.trial.as_ref().and_then(|t| t.ball);
        if !self.take(None, stamp_s) {
            return Ok(());
        }
        let root = self.root();
        let a = f32s(anchor_m);
        self.rec.log(
            format!("{root}/scene/wire"),
            &rerun::Points3D::new([a])
                .with_radii([0.01])
                .with_colors([rerun::Color::from_rgb(90, 90, 90)]),
        )?;
        if let Some(b) = ball {
            self.rec.log(
                format!("{root}/scene/wire"),
                &rerun::LineStrips3D::new([vec![a, f32s(&[b.x, b.y, b.z])]])
                    .with_radii([0.0015])
                    .with_colors([rerun::Color::from_rgb(60, 60, 60)]),
            )?;
        }
        Ok(())
    }

    /// Ends the last trial and flushes the stream.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.end_trial();
        self.rec.flush_blocking().context("flushing the recording")?;
        Ok(())
    }
}

/// Half the side of the ground patch drawn \[m\]: the physics' ground is a 40 m slab, which
/// would dwarf the robot in the viewer.
pub const GROUND_HALF_M: f64 = 1.5;

/// `p` as drawn: the ground as a thin patch of [`GROUND_HALF_M`] with the slab's top face.
fn drawn(p: &Part) -> Part {
    match p.shape {
        catchds_physics::Shape::Cuboid { half_m } if p.name == "ground" => {
            let mut local = p.local;
            local.translation.vector.z += half_m[2] - 0.005;
            Part {
                local,
                shape: catchds_physics::Shape::Cuboid {
                    half_m: [GROUND_HALF_M, GROUND_HALF_M, 0.005],
                },
                ..p.clone()
            }
        }
        _ => p.clone(),
    }
}

/// The arm, the palm, the fingers and the torso (the robot's parts, not the scene's).
fn is_robot(p: &Part) -> bool {
    !matches!(p.attach, Attach::Fixed) || p.name.starts_with("torso")
}

fn phase_name(p: Phase) -> &'static str {
    match p {
        Phase::Wait => "wait",
        Phase::Track => "track",
        Phase::Reach => "reach",
        Phase::Close => "close",
        Phase::Hold => "hold",
        Phase::Return => "return",
    }
}
