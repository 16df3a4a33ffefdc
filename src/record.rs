//! Catching demonstrations ξ = [x; o; ρ] recorded from a robot's joint states
//! ([`Recorder`]): what `catchds record demos --from-keys` runs on `right_arm/state`.
//!
//! Each joint state becomes one sample: the palm position x and direction o by the forward
//! kinematics (the torso at the posture the catcher's kinematics assume), and the grasp ρ
//! from the hand joints by Eq. 11 inverted (least squares, `Hand::grasp_of`).
//! Demonstrations are split at rest: one starts when the palm moves faster than the move
//! speed (from the last sample before it did) and ends once it has stayed slower than half
//! that for the rest time, at the first of those slow samples; or, with [`Split::Key`], at
//! each [`Recorder::toggle`] (start, stop, start, …). A state whose clock goes back (a new
//! episode of the simulation, a restarted adapter) drops the demonstration in progress.

use anyhow::bail;
use catchds_controller::learning::{Demo, Demos, Table};
use catchds_robot::hand::Hand;
use catchds_robot::kinematics::{ArmKinematics, JointVector, with_arm};
use catchds_robot::{ARM_DOF, BOARD_DOF, HAND_DOF, Robot};
use catchds_schemas::messages::JointState;

/// How `--from-keys` splits the stream into demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Split {
    /// At rest: a demonstration is a motion between two rests.
    Rest,
    /// At each press of Enter.
    Key,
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
    /// A recorder with `robot`'s kinematics and hand.
    pub fn new(robot: &Robot, split: Split, move_speed: f64, rest_s: f64) -> Self {
        Self {
            kin: robot.kinematics().clone(),
            hand: robot.hand().clone(),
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A joint state at `t` with the shoulder pitch at `q0` (rad), hand open.
    fn state(t: f64, q0: f64) -> JointState {
        let mut q = [0.0; BOARD_DOF];
        q[0] = q0;
        q[3] = 0.5;
        JointState::new(t, q, [0.0; BOARD_DOF])
    }

    /// 1 s at rest, a 1 s motion of the shoulder, 1 s at rest, at 50 Hz.
    fn states() -> Vec<JointState> {
        (0..150)
            .map(|k| {
                let t = 0.02 * f64::from(k);
                let q0 = -0.8 * (t - 1.0).clamp(0.0, 1.0);
                state(t, q0)
            })
            .collect()
    }

    #[test]
    fn a_motion_between_two_rests_is_one_demonstration_ending_where_the_arm_stopped() {
        let mut rec = Recorder::new(&Robot::default(), Split::Rest, 0.05, 0.3);
        let done: Vec<bool> = states().iter().map(|js| rec.push(js).unwrap()).collect();
        assert_eq!(done.iter().filter(|d| **d).count(), 1, "one demonstration ends");
        let d = &rec.demos[0];
        let (t0, t1) = (d[0].0, d[d.len() - 1].0);
        assert!((0.98..=1.04).contains(&t0), "starts at the move: {t0}");
        assert!((1.9..=2.06).contains(&t1), "ends where it stopped: {t1}");
        let demos = rec.to_demos();
        assert_eq!(demos.demos.len(), 1);
        assert_eq!(demos.demos[0].t[0], 0.0);
        assert_eq!(demos.columns.len(), 7);
    }

    #[test]
    fn a_clock_that_goes_back_drops_the_demonstration_in_progress() {
        let mut rec = Recorder::new(&Robot::default(), Split::Rest, 0.05, 0.3);
        for js in states().iter().take(75) {
            rec.push(js).unwrap();
        }
        // A new episode mid-motion: its states start at t = 0, at rest.
        for js in states().iter().take(40) {
            assert!(!rec.push(js).unwrap());
        }
        assert!(rec.demos.is_empty());
        assert!(
            rec.xi(&state(0.0, f64::NAN)).is_err(),
            "a NaN position is refused"
        );
    }

    #[test]
    fn with_split_key_a_demonstration_is_what_lies_between_two_presses() {
        let mut rec = Recorder::new(&Robot::default(), Split::Key, 0.05, 0.3);
        let all = states();
        for js in &all[..10] {
            rec.push(js).unwrap();
        }
        assert!(!rec.toggle(), "the first press starts one");
        for js in &all[10..20] {
            rec.push(js).unwrap();
        }
        assert!(rec.toggle(), "the second ends it");
        assert_eq!(rec.demos[0].len(), 10);
    }
}
