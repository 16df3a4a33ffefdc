//! The adapter: the robot's YARP network behind the `catchds/{robot}/…` Zenoh keys, so
//! that `catchds controller --robot icub` drives a real iCub (or its YARP simulators)
//! without knowing YARP exists.
//!
//! - **State.** The right arm's `{prefix}/right_arm/state:o` (encoders, degrees, 16 joints,
//!   stamped by its envelope) is read on `/catchds/yarp/right_arm/state:i` and published
//!   as `right_arm/state` (radians). The stamp is the envelope's time; a board that leaves
//!   it at 0 (`fakeMotionControl` does) is stamped on arrival with this host's clock.
//!   Velocities are differences of consecutive encoder readings over their stamps (the
//!   adapter reads `state:o`, not `stateExt:o`, whose velocity field `fakeMotionControl`
//!   does not fill): on the real iCub the boards estimate velocity too, but a difference
//!   over 10 ms is what the controller needs and is the same on every board. Only fresh
//!   readings are published: a message stamped at or before the last one is dropped, and
//!   nothing is published while the board is away.
//! - **Commands.** `right_arm/command` (radians) is checked and then sent two ways, as the
//!   real hand is driven: the 7 arm joints in position-direct mode, streamed as `[dpog]` on
//!   `command:i` (the path `remote_controlboard::setPositions` takes; the board's set point
//!   is the reference itself, so the arm follows the 50 Hz stream), and the 9 hand joints
//!   in position mode, as a `[set] [posg]` move on `rpc:i` whenever their targets change
//!   (the hand's trajectory generator takes the fingers there). The control modes are set
//!   over `rpc:i` when the board is reached and restored when the adapter stops.
//! - **Ball.** A port carrying the ball's position (e.g. a stereo tracker's `data:o`) is
//!   read on `/catchds/yarp/ball:i` and published as `ball/observation`, stamped by its
//!   envelope (or on arrival): see [`BallFormat`].
//! - **Safety**, whatever the controller sends: a non-finite or wrong-sized command is
//!   refused (the last good one stays in force); each target is clamped to the board's own
//!   limits (`[get] [llim] j`) where the board reports them, and always to the robot's own
//!   ([`AdapterConfig::arm`]); each arm joint moves at most `max_speed` per second from the last
//!   reference; and when no command has come for the watchdog period (100 ms) the arm is
//!   held where its encoders are (the hold is sent [`HOLD_MARGIN`] before the period
//!   ends, so it is on the board within it), logged once per hold.
//! - **Reconnection.** Every [`SUPERVISE_PERIOD`] the adapter registers its ports again if
//!   the name server lost them, asks `state:o` and the ball port to connect again if they
//!   are not connected, and reaches the board again (and sets its modes again) after it
//!   went away.
//! - **Liveliness.** The token `catchds/@alive/{robot}/yarp` (listed by `catchds status`).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use catchds_robot::{BOARD_DOF, Robot, TORSO_DOF};
use catchds_schemas::codec::{self, ENCODING};
use catchds_schemas::keys::{self, RobotName, ServiceName};
use catchds_schemas::messages::{BallObservation, JointCommand, JointState};
use catchds_schemas::throttle::logged;
use zenoh::Wait as _;

use crate::board;
use crate::bottle::{self, Value};
use crate::name::NameServer;
use crate::port::{InputPort, Message, PortError};

mod driver;
mod guard;

pub use guard::{Applied, Guard};

/// How often the adapter checks its connections.
pub const SUPERVISE_PERIOD: Duration = Duration::from_millis(250);
/// A hand target that moves less than this is not sent again \[deg\].
pub const HAND_DEADBAND_DEG: f64 = 0.5;
/// The watchdog holds the arm this long before its period ends, so that the hold reaches
/// the board within the period (a hold is one rpc and one stream message, well under this
/// on a LAN).
pub const HOLD_MARGIN: Duration = Duration::from_millis(2);
/// The adapter's own ports start with this.
pub const LOCAL_PREFIX: &str = "/catchds/yarp";

/// Which numbers of the ball port's Bottle are the ball's position.
#[derive(Debug, Clone, PartialEq)]
pub struct BallFormat {
    /// Indices of x, y, z in the Bottle (default: `[0, 1, 2]`, as pf3dTracker's `data:o`).
    pub fields: [usize; 3],
    /// Factor from the port's unit to metres (default: `1.0`; `0.001` for millimetres).
    pub scale_to_m: f64,
    /// Index of a field that is 0 when the tracker does not see the ball, if the port has
    /// one (default: none); such readings are skipped.
    pub visible_field: Option<usize>,
}

impl Default for BallFormat {
    fn default() -> Self {
        Self {
            fields: [0, 1, 2],
            scale_to_m: 1.0,
            visible_field: None,
        }
    }
}

impl BallFormat {
    /// The ball's position in metres from a Bottle, `None` if the tracker reports it
    /// unseen, an error if the Bottle does not have the fields.
    pub fn position(&self, items: &[Value]) -> Result<Option<[f64; 3]>, String> {
        let num = |i: usize| {
            items
                .get(i)
                .and_then(Value::as_f64)
                .ok_or_else(|| format!("field {i} of `{}` is not a number", bottle::Text(items)))
        };
        if let Some(v) = self.visible_field
            && num(v)? == 0.0
        {
            return Ok(None);
        }
        let p =
            [num(self.fields[0])?, num(self.fields[1])?, num(self.fields[2])?].map(|x| x * self.scale_to_m);
        if p.iter().all(|x| x.is_finite()) {
            Ok(Some(p))
        } else {
            Err(format!("a non-finite position {p:?}"))
        }
    }
}

/// What the adapter runs.
#[derive(Debug, Clone)]
pub struct AdapterConfig {
    /// The `{robot}` key segment (default `icub`).
    pub robot: RobotName,
    /// The arm and hand on the board: their limits bound every command (default: the
    /// iCub v2).
    pub arm: Robot,
    /// The robot's YARP prefix (default `/icub`).
    pub prefix: String,
    /// The ball port, if any (e.g. `/pf3dTracker/data:o`).
    pub ball_port: Option<String>,
    /// Its format.
    pub ball_format: BallFormat,
    /// Fastest an arm joint's reference may move \[deg/s\] (default 150).
    pub max_speed_deg_s: f64,
    /// The watchdog period (default 100 ms).
    pub watchdog: Duration,
    /// Whether to read the torso board and warn when it leaves the posture the kinematics
    /// assume (default true).
    pub torso: bool,
}

impl AdapterConfig {
    /// The defaults for the real iCub.
    pub fn icub() -> Self {
        Self {
            robot: RobotName::hardware(),
            arm: Robot::default(),
            prefix: "/icub".into(),
            ball_port: None,
            ball_format: BallFormat::default(),
            max_speed_deg_s: 150.0,
            watchdog: Duration::from_millis(100),
            torso: true,
        }
    }
}

/// What can stop the adapter from starting.
#[derive(Debug, thiserror::Error)]
pub enum AdapterError {
    /// A YARP port.
    #[error(transparent)]
    Port(#[from] PortError),
    /// Zenoh.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A setting out of range.
    #[error("{0}")]
    Config(String),
}

/// Counters, shared with whoever started the adapter.
#[derive(Debug, Default)]
pub struct AdapterStats {
    /// Joint states published.
    pub states: AtomicU64,
    /// Board messages dropped (malformed, wrong size, stale).
    pub states_dropped: AtomicU64,
    /// Ball observations published.
    pub balls: AtomicU64,
    /// Ball messages dropped (malformed, unseen).
    pub balls_dropped: AtomicU64,
    /// Commands sent to the board.
    pub commands: AtomicU64,
    /// Commands replaced by a newer one before the board thread took them (the newest
    /// target wins).
    pub commands_superseded: AtomicU64,
    /// Commands refused (malformed, non-finite, no board).
    pub commands_refused: AtomicU64,
    /// Commands with a target clamped to a limit.
    pub commands_clamped: AtomicU64,
    /// Commands with a step cut to the speed limit.
    pub commands_slowed: AtomicU64,
    /// Watchdog holds.
    pub holds: AtomicU64,
    /// Times the board was reached (1 plus reconnections).
    pub board_connects: AtomicU64,
    /// From a command's arrival to its last byte written to the board.
    pub command_latency: Mutex<Histogram>,
}

/// Durations in 1 µs buckets up to 10 ms (and one for longer), allocated once: memory stays
/// flat however long the adapter runs.
#[derive(Debug, Clone)]
pub struct Histogram {
    buckets: Vec<u64>,
    count: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            buckets: vec![0; 10_001],
            count: 0,
        }
    }
}

impl Histogram {
    /// Counts one duration.
    pub fn record(&mut self, d: Duration) {
        let us = usize::try_from(d.as_micros())
            .unwrap_or(usize::MAX)
            .min(self.buckets.len() - 1);
        self.buckets[us] += 1;
        self.count += 1;
    }

    /// The `q`-quantile \[µs\] (nearest rank; the last bucket reads 10 000), NaN when empty.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = catchds_robot::stats::nearest_rank(self.count as usize, q) as u64;
        let mut seen = 0;
        for (us, &n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen > rank {
                return us as f64;
            }
        }
        (self.buckets.len() - 1) as f64
    }
}

impl AdapterStats {
    /// A one-line summary.
    pub fn summary(&self) -> String {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let h = self
            .command_latency
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        let q = |p: f64| h.quantile_us(p);
        format!(
            "{} states ({} dropped), {} ball observations ({} dropped), {} commands ({} refused, {} superseded, {} clamped, {} slowed; to the board in p50 {:.0} µs, p99 {:.0} µs), {} watchdog holds, {} board connections",
            g(&self.states),
            g(&self.states_dropped),
            g(&self.balls),
            g(&self.balls_dropped),
            g(&self.commands),
            g(&self.commands_refused),
            g(&self.commands_superseded),
            g(&self.commands_clamped),
            g(&self.commands_slowed),
            q(0.5),
            q(0.99),
            g(&self.holds),
            g(&self.board_connects)
        )
    }
}

/// The newest encoder reading.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Reading {
    pub(crate) q_deg: [f64; BOARD_DOF],
    pub(crate) at: Instant,
}

#[derive(Default)]
pub(crate) struct Shared {
    pub(crate) reading: Mutex<Option<Reading>>,
    pub(crate) command: Mutex<Option<(JointCommand, Instant)>>,
    pub(crate) wake: Condvar,
    pub(crate) stop: AtomicBool,
}

/// This host's clock as Unix time \[s\] (what YARP's `Time::now()` is without a network clock).
pub fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Runs the adapter until `shutdown` completes.
pub fn run(
    session: &zenoh::Session,
    ns: &NameServer,
    cfg: &AdapterConfig,
    stats: Arc<AdapterStats>,
    shutdown: impl FnOnce(),
) -> Result<(), AdapterError> {
    if !(cfg.max_speed_deg_s.is_finite() && cfg.max_speed_deg_s > 0.0) {
        return Err(AdapterError::Config(format!(
            "a maximum speed of {} deg/s",
            cfg.max_speed_deg_s
        )));
    }
    if !cfg.prefix.starts_with('/') || cfg.prefix.len() < 2 {
        return Err(AdapterError::Config(format!(
            "the YARP prefix {:?} must start with '/'",
            cfg.prefix
        )));
    }
    let z = |e: zenoh::Error| AdapterError::Zenoh(e.to_string());
    let robot = &cfg.robot;
    let states_pub = session
        .declare_publisher(keys::joint_state(robot))
        .encoding(ENCODING)
        .wait()
        .map_err(z)?;
    let balls_pub = session
        .declare_publisher(keys::ball_observation(robot))
        .encoding(ENCODING)
        .wait()
        .map_err(z)?;
    let shared = Arc::new(Shared::default());
    let arm = format!("{}/right_arm", cfg.prefix);

    // State: board encoders to right_arm/state.
    let state_port = {
        let (shared, stats) = (shared.clone(), stats.clone());
        // The previous reading (positions, stamp) and the encode buffer.
        let prev = Mutex::new((None::<([f64; BOARD_DOF], f64)>, Vec::<u8>::with_capacity(512)));
        InputPort::open(
            ns,
            &format!("{LOCAL_PREFIX}/right_arm/state:i"),
            move |m: Message| {
                let mut guard = prev.lock().unwrap_or_else(|e| e.into_inner());
                let (prev, buf) = &mut *guard;
                match reading(&m) {
                    Ok((stamp_s, q_deg)) if prev.is_none_or(|(_, t)| stamp_s > t) => {
                        let dt = prev.map_or(0.0, |(_, t)| stamp_s - t);
                        let qdot: [f64; BOARD_DOF] = std::array::from_fn(|i| match prev {
                            Some((q0, _)) if dt > 0.0 && dt < 0.1 => (q_deg[i] - q0[i]).to_radians() / dt,
                            _ => 0.0,
                        });
                        *prev = Some((q_deg, stamp_s));
                        *shared.reading.lock().unwrap_or_else(|e| e.into_inner()) = Some(Reading {
                            q_deg,
                            at: Instant::now(),
                        });
                        let q = q_deg.map(f64::to_radians);
                        codec::encode_into(&JointState::new(stamp_s, q, qdot), buf);
                        if let Err(e) = states_pub.put(buf.as_slice()).wait() {
                            tracing::warn!("publishing a joint state: {e}");
                        }
                        stats.states.fetch_add(1, Ordering::Relaxed);
                    }
                    Ok(_) => {
                        stats.states_dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => {
                        let n = stats.states_dropped.fetch_add(1, Ordering::Relaxed) + 1;
                        if logged(n) {
                            tracing::warn!(from = m.from.as_str(), "a board message refused: {e}");
                        }
                    }
                }
            },
        )?
    };

    // Ball: the tracker's port to ball/observation.
    let ball_port = match &cfg.ball_port {
        None => None,
        Some(_) => {
            let (fmt, stats) = (cfg.ball_format.clone(), stats.clone());
            let buf = Mutex::new(Vec::<u8>::with_capacity(128));
            Some(InputPort::open(
                ns,
                &format!("{LOCAL_PREFIX}/ball:i"),
                move |m: Message| {
                    let stamp_s = stamp_of(&m);
                    match bottle::decode(&m.payload)
                        .map_err(|e| e.to_string())
                        .and_then(|items| fmt.position(&items))
                    {
                        Ok(Some(p)) => {
                            let mut buf = buf.lock().unwrap_or_else(|e| e.into_inner());
                            codec::encode_into(&BallObservation::new(stamp_s, p), &mut buf);
                            if let Err(e) = balls_pub.put(buf.as_slice()).wait() {
                                tracing::warn!("publishing a ball observation: {e}");
                            }
                            stats.balls.fetch_add(1, Ordering::Relaxed);
                        }
                        Ok(None) => {
                            stats.balls_dropped.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(e) => {
                            let n = stats.balls_dropped.fetch_add(1, Ordering::Relaxed) + 1;
                            if logged(n) {
                                tracing::warn!(from = m.from.as_str(), "a ball message refused: {e}");
                            }
                        }
                    }
                },
            )?)
        }
    };

    // Torso: only watched.
    let torso_port = if cfg.torso {
        let warned = AtomicBool::new(false);
        let lock = cfg.arm.description().arm.torso;
        Some(InputPort::open(
            ns,
            &format!("{LOCAL_PREFIX}/torso/state:i"),
            move |m: Message| {
                let Ok(q) = board::decode_vector(&m.payload) else {
                    return;
                };
                // The torso board is in yaw, roll, pitch order; the chain in pitch, roll, yaw.
                if q.len() != TORSO_DOF {
                    return;
                }
                let chain = [q[2], q[1], q[0]];
                let off = (0..TORSO_DOF)
                    .filter(|&i| lock.blocked[i])
                    .map(|i| (chain[i] - lock.blocked_at_rad[i].to_degrees()).abs())
                    .fold(0.0, f64::max);
                let was = warned.load(Ordering::Relaxed);
                if off > 2.0 && !was {
                    tracing::warn!(
                        "the torso is {off:.1}° from the posture the kinematics assume ({:?} rad, pitch-roll-yaw); catch points will be off",
                        lock.blocked_at_rad
                    );
                    warned.store(true, Ordering::Relaxed);
                } else if off < 1.0 && was {
                    warned.store(false, Ordering::Relaxed);
                }
            },
        )?)
    } else {
        None
    };

    // Commands: right_arm/command to the board.
    let subscriber = {
        let (shared, stats) = (shared.clone(), stats.clone());
        session
            .declare_subscriber(keys::joint_command(robot))
            .callback(
                move |sample| match codec::decode::<JointCommand>(&sample.payload().to_bytes()) {
                    Ok(c) => {
                        *shared.command.lock().unwrap_or_else(|e| e.into_inner()) = Some((c, Instant::now()));
                        shared.wake.notify_one();
                    }
                    Err(e) => {
                        let n = stats.commands_refused.fetch_add(1, Ordering::Relaxed) + 1;
                        if logged(n) {
                            tracing::warn!("a command refused: {e}");
                        }
                    }
                },
            )
            .wait()
            .map_err(z)?
    };
    let token = session
        .liveliness()
        .declare_token(keys::alive(
            robot,
            &ServiceName::new("yarp").map_err(|e| AdapterError::Config(e.to_string()))?,
        ))
        .wait()
        .map_err(z)?;

    let worker = {
        let (shared, stats, ns, cfg) = (shared.clone(), stats.clone(), ns.clone(), cfg.clone());
        let ports = Ports {
            state: state_port,
            ball: ball_port,
            torso: torso_port,
        };
        std::thread::Builder::new()
            .name("yarp board".into())
            .spawn(move || driver::Driver::new(&cfg, ns, shared, stats, ports).run())
            .map_err(|e| AdapterError::Config(format!("starting a thread: {e}")))?
    };
    tracing::info!(robot = robot.as_str(), board = arm.as_str(), "yarp adapter up");
    shutdown();
    shared.stop.store(true, Ordering::Relaxed);
    shared.wake.notify_all();
    if worker.join().is_err() {
        tracing::error!("the board thread panicked");
    }
    drop(subscriber);
    drop(token);
    Ok(())
}

fn stamp_of(m: &Message) -> f64 {
    match m.envelope {
        Some(e) if e.time_s > 0.0 => e.time_s,
        _ => unix_now_s(),
    }
}

fn reading(m: &Message) -> Result<(f64, [f64; BOARD_DOF]), String> {
    let v = board::decode_vector(&m.payload).map_err(|e| e.to_string())?;
    let q: [f64; BOARD_DOF] = v
        .as_slice()
        .try_into()
        .map_err(|_| format!("{} encoders, the right arm has {BOARD_DOF}", v.len()))?;
    if q.iter().any(|x| !x.is_finite()) {
        return Err("a non-finite encoder".into());
    }
    Ok((stamp_of(m), q))
}

pub(crate) struct Ports {
    pub(crate) state: InputPort,
    pub(crate) ball: Option<InputPort>,
    pub(crate) torso: Option<InputPort>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_histogram_reads_quantiles_by_nearest_rank() {
        let mut h = Histogram::default();
        assert!(h.quantile_us(0.5).is_nan());
        for us in 1..=100u64 {
            h.record(Duration::from_micros(us));
        }
        h.record(Duration::from_secs(3));
        assert_eq!(h.quantile_us(0.5), 51.0);
        assert_eq!(h.quantile_us(0.0), 1.0);
        assert_eq!(
            h.quantile_us(1.0),
            10_000.0,
            "longer than 10 ms reads as the last bucket"
        );
    }

    #[test]
    fn the_ball_format_picks_scales_and_skips_unseen() {
        let f = BallFormat {
            fields: [1, 2, 3],
            scale_to_m: 0.001,
            visible_field: Some(0),
        };
        let seen = [
            Value::Int32(1),
            Value::Float64(100.0),
            Value::Float64(-200.0),
            Value::Float64(300.0),
        ];
        assert_eq!(f.position(&seen), Ok(Some([0.1, -0.2, 0.3])));
        let unseen = [
            Value::Int32(0),
            Value::Float64(1.0),
            Value::Float64(1.0),
            Value::Float64(1.0),
        ];
        assert_eq!(f.position(&unseen), Ok(None));
        assert!(f.position(&[Value::Int32(1), Value::str("x")]).is_err());
        assert!(
            BallFormat::default()
                .position(&[Value::Float64(f64::NAN), Value::Float64(0.0), Value::Float64(0.0)])
                .is_err()
        );
    }
}
