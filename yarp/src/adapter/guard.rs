//! The checks every command goes through on its way to the board: finite, inside the
//! limits (the board's where it reports them, always the robot's own), and each arm joint's step
//! no faster than the speed limit.

use catchds_robot::{ARM_DOF, BOARD_DOF, JointLimit};

/// The checks every command goes through, in degrees.
#[derive(Debug, Clone)]
pub struct Guard {
    /// Per joint, the limits a target is clamped to \[deg\].
    pub limits_deg: [(f64, f64); BOARD_DOF],
    /// Fastest an arm joint's reference may move \[deg/s\].
    pub max_speed_deg_s: f64,
}

/// What [`Guard::apply`] changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Applied {
    /// A target was beyond a limit.
    pub clamped: bool,
    /// An arm step was beyond the speed limit.
    pub slowed: bool,
}

impl Guard {
    /// The robot's own limits (`robot`, from its description), intersected with what the
    /// board reports (`None` where it reports nothing).
    pub fn new(
        robot: &[JointLimit; BOARD_DOF],
        board_deg: &[Option<(f64, f64)>],
        max_speed_deg_s: f64,
    ) -> Self {
        let limits_deg = std::array::from_fn(|i| {
            let (lo, hi) = (robot[i].min_rad.to_degrees(), robot[i].max_rad.to_degrees());
            match board_deg.get(i).copied().flatten() {
                Some((blo, bhi)) if blo.max(lo) <= bhi.min(hi) => (blo.max(lo), bhi.min(hi)),
                _ => (lo, hi),
            }
        });
        Self {
            limits_deg,
            max_speed_deg_s,
        }
    }

    /// Clamps `target` to the limits and each arm joint's step from `from` to what
    /// `dt_s` allows at the speed limit. Refuses a non-finite target.
    pub fn apply(
        &self,
        target: &mut [f64; BOARD_DOF],
        from: &[f64; BOARD_DOF],
        dt_s: f64,
    ) -> Result<Applied, String> {
        if let Some(i) = target.iter().position(|x| !x.is_finite()) {
            return Err(format!("joint {i} has a non-finite target"));
        }
        let mut a = Applied::default();
        let step = self.max_speed_deg_s * dt_s;
        for i in 0..BOARD_DOF {
            let (lo, hi) = self.limits_deg[i];
            let c = target[i].clamp(lo, hi);
            a.clamped |= c != target[i];
            target[i] = c;
            if i < ARM_DOF && from[i].is_finite() {
                let s = (target[i] - from[i]).clamp(-step, step);
                a.slowed |= from[i] + s != target[i];
                target[i] = from[i] + s;
            }
        }
        Ok(a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use catchds_robot::Robot;

    fn guard() -> Guard {
        Guard::new(Robot::default().board_limits(), &[Some((-20.0, 5.0))], 100.0)
    }

    #[test]
    fn targets_are_clamped_to_the_tighter_of_the_board_and_the_robot() {
        let g = guard();
        assert_eq!(
            g.limits_deg[0],
            (-20.0, 5.0),
            "the board's limits, inside the iCub's"
        );
        let robot = *Robot::default().board_limits();
        assert!(
            (g.limits_deg[1].1 - robot[1].max_rad.to_degrees()).abs() < 1e-9,
            "the iCub's where the board says nothing"
        );
        let mut t = [0.0; BOARD_DOF];
        t[0] = 50.0;
        t[10] = 1e6;
        let a = g.apply(&mut t, &[f64::NAN; BOARD_DOF], 0.02).expect("finite");
        assert!(a.clamped && !a.slowed);
        assert_eq!(t[0], 5.0);
        assert!((t[10] - g.limits_deg[10].1).abs() < 1e-9);
    }

    #[test]
    fn an_arm_step_is_cut_to_the_speed_limit_and_a_nan_is_refused() {
        let g = guard();
        let mut t = [0.0; BOARD_DOF];
        t[3] = 40.0;
        t[12] = 40.0;
        let a = g.apply(&mut t, &[0.0; BOARD_DOF], 0.02).expect("finite");
        assert!(a.slowed);
        assert!(
            (t[3] - 2.0).abs() < 1e-12,
            "100 deg/s for 20 ms is 2 deg, got {}",
            t[3]
        );
        assert_eq!(
            t[12], 40.0,
            "hand joints are moved by the board's own trajectory generator"
        );
        let mut bad = [0.0; BOARD_DOF];
        bad[5] = f64::NAN;
        assert!(g.apply(&mut bad, &[0.0; BOARD_DOF], 0.02).is_err());
    }
}
