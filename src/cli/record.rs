//! `catchds record demos`: catching demonstrations ξ = [x; o; ρ], either the synthetic
//! human-like ones (`catchds_controller::learning`), or, with `--from-keys`, recorded from
//! a robot's `right_arm/state` while a person moves its arm (on the iCub, in its compliant
//! mode, through `catchds yarp`).
//!
//! From the keys, each joint state becomes one sample: the palm position x and direction o
//! by the forward kinematics (the torso at the posture the catcher's kinematics assume), and
//! the grasp ρ from the hand joints by Eq. 11 inverted (least squares, `Hand::grasp_of`).
//! Demonstrations are split at rest: one starts when the palm moves faster than
//! `--move-speed` (from the last sample before it did) and ends once it has stayed slower
//! than half that for `--rest-s`, at the first of those slow samples; or, with `--split
//! key`, at each press of Enter (start, stop, start, …). A state whose clock goes back (a
//! new episode of the simulation, a restarted adapter) drops the demonstration in progress.

use std::io::BufRead as _;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, bail};
use catchds_controller::learning::{self, Demo, Demos, Table};
use catchds_robot::hand::{ClosedPreset, Hand};
use catchds_robot::kinematics::{ArmKinematics, JointVector, with_arm};
use catchds_robot::{ARM_DOF, ArmVersion, BOARD_DOF, HAND_DOF};
use catchds_schemas::codec;
use catchds_schemas::keys::{self, RobotName};
use catchds_schemas::messages::JointState;

use crate::net::ZenohArgs;

/// How `--from-keys` splits the stream into demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Split {
    /// At rest: a demonstration is a motion between two rests.
    Rest,
    /// At each press of Enter.
    Key,
}

/// Arguments of `catchds record demos`.
#[derive(Debug, clap::Args)]
pub struct RecordDemosArgs {
    /// Number of demonstrations [default: 40 synthetic ones (the paper recorded 40); from
    /// the keys, until Ctrl-C].
    #[arg(long)]
    count: Option<usize>,
    /// Seed: the same seed gives the same file, byte for byte (synthetic only).
    #[arg(long, default_value_t = 2010)]
    seed: u64,
    /// iCub arm version of the kinematics: v1, v2 or v3.
    #[arg(long, default_value = "v2")]
    version: ArmVersion,
    /// CSV to write (`demo,t,x,y,z,ox,oy,oz,rho`).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Record from `catchds/{robot}/right_arm/state` instead of generating.
    #[arg(long = "from-keys")]
    from_keys: bool,
    /// The `{robot}` key segment to record from.
    #[arg(long, default_value = "icub")]
    robot: String,
    /// How to split the stream into demonstrations.
    #[arg(long, value_enum, default_value_t = Split::Rest)]
    split: Split,
    /// A demonstration starts when the palm moves faster than this [m/s].
    #[arg(long = "move-speed", default_value_t = 0.05)]
    move_speed: f64,
    /// ... and ends when it has stayed slower than half of it this long [s].
    #[arg(long = "rest-s", default_value_t = 0.3)]
    rest_s: f64,
    /// Stop recording after this many seconds [default: no limit].
    #[arg(long = "max-s")]
    max_s: Option<f64>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Runs `catchds record demos`.
pub fn record_demos(args: RecordDemosArgs) -> anyhow::Result<()> {
    crate::outputs::file("--out", &args.out)?;
    if args.from_keys {
        return record_from_keys(args);
    }
    let kin = ArmKinematics::icub(args.version);
    let d = learning::generate(args.count.unwrap_or(40), args.seed, &kin)?;
    write(&args.out, &d)?;
    let durations: Vec<f64> = d.demos.iter().map(|m| m.duration()).collect();
    let (lo, hi) = durations
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    println!(
        "wrote {} synthetic catching demonstrations (seed {}, durations {:.2}–{:.2} s) to {}",
        d.demos.len(),
        args.seed,
        lo,
        hi,
        args.out.display()
    );
    Ok(())
}

fn write(out: &std::path::Path, d: &Demos) -> anyhow::Result<()> {
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(out, d.to_csv()).with_context(|| format!("writing {}", out.display()))
}

/// One sample: time and ξ = [x; o; ρ].
type Sample = (f64, [f64; 7]);

/// Turns joint states into samples and samples into demonstrations.
pub struct Recorder {
    kin: ArmKinematics,
    hand: Hand,
    base: JointVector,
    split: Split,
    move_speed: f64,
    rest_s: f64,
    prev: Option<Sample>,
    current: Vec<Sample>,
    slow_since: Option<usize>,
    recording: bool,
    /// The demonstrations so far.
    pub demos: Vec<Vec<Sample>>,
}

impl Recorder {
    /// A recorder with the iCub's kinematics of `version`.
    pub fn new(version: ArmVersion, split: Split, move_speed: f64, rest_s: f64) -> Self {
        Self {
            kin: ArmKinematics::icub(version),
            hand: Hand::icub(ClosedPreset::Real),
            base: JointVector::zeros(),
            split,
            move_speed,
            rest_s,
            prev: None,
            current: Vec::new(),
            slow_since: None,
            recording: false,
            demos: Vec::new(),
        }
    }

    /// ξ of a joint state.
    pub fn xi(&self, js: &JointState) -> anyhow::Result<[f64; 7]> {
        if js.q.len() != BOARD_DOF || js.q.iter().any(|v| !v.is_finite()) {
            bail!("a joint state without {BOARD_DOF} finite positions");
        }
        let pose = self.kin.fk(&with_arm(&self.base, &js.q[..ARM_DOF]));
        let o = pose.palm_direction();
        let hand: [f64; HAND_DOF] = std::array::from_fn(|i| js.q[ARM_DOF + i]);
        let rho = self.hand.grasp_of(&hand)?;
        let p = pose.position_m;
        Ok([p.x, p.y, p.z, o.x, o.y, o.z, rho])
    }

    /// Takes one joint state; true if it completed a demonstration.
    pub fn push(&mut self, js: &JointState) -> anyhow::Result<bool> {
        let s = (js.stamp_s, self.xi(js)?);
        if let Some((t0, _)) = self.prev
            && s.0 <= t0
        {
            if s.0 < t0 && !self.current.is_empty() {
                tracing::warn!("the state clock went back; the demonstration in progress is dropped");
            }
            self.current.clear();
            self.slow_since = None;
            self.recording = false;
            self.prev = (s.0 < t0).then_some(s);
            return Ok(false);
        }
        let prev = self.prev.replace(s);
        if self.split == Split::Key {
            if self.recording {
                self.current.push(s);
            }
            return Ok(false);
        }
        let Some(prev) = prev else { return Ok(false) };
        let dt = s.0 - prev.0;
        let speed = ((0..3).map(|k| (s.1[k] - prev.1[k]).powi(2)).sum::<f64>()).sqrt() / dt;
        if !self.recording {
            if speed > self.move_speed {
                self.recording = true;
                self.current = vec![prev, s];
                self.slow_since = None;
            }
            return Ok(false);
        }
        self.current.push(s);
        if speed < 0.5 * self.move_speed {
            let since = *self.slow_since.get_or_insert(self.current.len() - 1);
            if s.0 - self.current[since].0 >= self.rest_s {
                self.current.truncate(since + 1);
                return Ok(self.finish());
            }
        } else {
            self.slow_since = None;
        }
        Ok(false)
    }

    /// Enter pressed (`--split key`): starts or ends a demonstration; true if it ended one.
    pub fn toggle(&mut self) -> bool {
        if self.recording {
            self.finish()
        } else {
            self.recording = true;
            self.current.clear();
            false
        }
    }

    fn finish(&mut self) -> bool {
        self.recording = false;
        self.slow_since = None;
        let d = std::mem::take(&mut self.current);
        if d.len() >= 3 {
            self.demos.push(d);
            true
        } else {
            false
        }
    }

    /// The demonstrations as a data set (`t` from each one's first sample).
    pub fn to_demos(&self) -> Demos {
        let demos = self
            .demos
            .iter()
            .map(|d| Demo {
                t: d.iter().map(|(t, _)| t - d[0].0).collect(),
                x: Table {
                    d: 7,
                    values: d.iter().flat_map(|(_, x)| x.iter().copied()).collect(),
                },
                v: None,
            })
            .collect();
        Demos {
            columns: ["x", "y", "z", "ox", "oy", "oz", "rho"]
                .map(String::from)
                .to_vec(),
            demos,
        }
    }
}

fn record_from_keys(args: RecordDemosArgs) -> anyhow::Result<()> {
    if !(args.move_speed.is_finite() && args.move_speed > 0.0) {
        bail!("--move-speed {}: give a speed in m/s", args.move_speed);
    }
    if !(args.rest_s.is_finite() && args.rest_s > 0.0) {
        bail!("--rest-s {}: give seconds", args.rest_s);
    }
    let robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    let mut rec = Recorder::new(args.version, args.split, args.move_speed, args.rest_s);
    let count = args.count.unwrap_or(usize::MAX);
    let rt = crate::net::runtime()?;
    let out = args.out.clone();
    rt.block_on(async {
        let session = args.zenoh.open().await?;
        let states = session
            .declare_subscriber(keys::joint_state(&robot))
            .await
            .map_err(crate::net::zenoh_error)?;
        let (keys_tx, mut keys_rx) = tokio::sync::mpsc::unbounded_channel();
        if args.split == Split::Key {
            std::thread::spawn(move || {
                for line in std::io::stdin().lock().lines() {
                    if line.is_err() || keys_tx.send(()).is_err() {
                        break;
                    }
                }
            });
            eprintln!("record: press Enter to start a demonstration, Enter again to end it; Ctrl-C to stop");
        } else {
            eprintln!(
                "record: listening on {}; move the arm from rest to a catch and stop (faster than {} m/s starts a demonstration, {} s at rest ends it); Ctrl-C to stop",
                keys::joint_state(&robot),
                args.move_speed,
                args.rest_s
            );
        }
        let limit = tokio::time::sleep(Duration::from_secs_f64(args.max_s.unwrap_or(1e9).max(0.0)));
        let shutdown = crate::physics_cmd::shutdown_signal();
        tokio::pin!(limit, shutdown);
        let mut seen = 0u64;
        while rec.demos.len() < count {
            let done = tokio::select! {
                () = &mut shutdown => break,
                () = &mut limit => break,
                Some(()) = keys_rx.recv() => rec.toggle(),
                s = states.recv_async() => {
                    let Ok(s) = s else { break };
                    seen += 1;
                    match codec::decode::<JointState>(&s.payload().to_bytes()) {
                        Ok(js) => rec.push(&js).unwrap_or_else(|e| {
                            tracing::warn!("a joint state skipped: {e}");
                            false
                        }),
                        Err(e) => {
                            tracing::warn!("a joint state refused: {e}");
                            false
                        }
                    }
                }
            };
            if done && let Some(d) = rec.demos.last() {
                let travel = (0..3).map(|k| (d[d.len() - 1].1[k] - d[0].1[k]).powi(2)).sum::<f64>().sqrt();
                eprintln!(
                    "record: demonstration {}: {:.2} s, {} samples, the palm {:.2} m from where it started, ρ {:.2} → {:.2}",
                    rec.demos.len(),
                    d[d.len() - 1].0 - d[0].0,
                    d.len(),
                    travel,
                    d[0].1[6],
                    d[d.len() - 1].1[6]
                );
            }
        }
        if seen == 0 {
            tracing::warn!("no joint state arrived on {}", keys::joint_state(&robot));
        }
        session.close().await.map_err(crate::net::zenoh_error)?;
        anyhow::Ok(())
    })?;
    if rec.demos.is_empty() {
        bail!("no demonstration recorded; nothing written to {}", out.display());
    }
    write(&out, &rec.to_demos())?;
    println!(
        "wrote {} demonstrations recorded from {} to {}",
        rec.demos.len(),
        keys::joint_state(&robot),
        out.display()
    );
    Ok(())
}
