//! Steps 3–5 of a tick, **move**: the timed DS toward ξᵍ (Eq. 2–6), the palm direction the
//! IK tracks, and the hand's ρ (Eq. 11).

use super::*;

impl Catcher {
    /// Moves ξ one period with the timing controller and maps it to joints.
    pub(super) fn step_ds(&mut self, now_s: f64) {
        let elapsed = now_s - self.onset_s;
        let wanted = self.wanted_s.max(elapsed + self.cfg.dt_s);
        match self
            .timing
            .step(&self.ds, &mut self.xi, &self.goal, elapsed, wanted)
        {
            Ok(tick) => self.predicted_s = tick.predicted_s,
            Err(_) => {
                // Only non-finite goals or durations fail, which the planner never gives.
            }
        }
        self.track_xi();
    }

    pub(super) fn track_xi(&mut self) {
        let p = [self.xi[0], self.xi[1], self.xi[2]];
        let o = self.lift_little_finger_edge(Vector3::new(self.xi[3], self.xi[4], self.xi[5]));
        if let Ok(mut target) = IkTarget::normalised(p, o.into()) {
            let tau = self.cfg.roll_horizon_s;
            if tau > 0.0 {
                let d = self.ball_v_catch * tau + GRAVITY_M_S2 * (0.5 * tau * tau);
                target = target.with_finger_hint(d.into()).unwrap_or(target);
            }
            let sol = self.ik.solve(&target, &self.q_cmd);
            if sol.q.iter().all(|v| v.is_finite()) {
                self.q_cmd = sol.q;
            }
        }
    }

    /// The palm direction `o` turned about the commanded palm's finger axis to lift its
    /// little-finger edge ([`CatcherConfig::edge_lift_rad`]); `o` itself when that edge is
    /// not downhill or `o` is not a direction.
    pub(super) fn lift_little_finger_edge(&self, o: Vector3<f64>) -> Vector3<f64> {
        let norm = o.norm();
        if self.cfg.edge_lift_rad <= 0.0 || !(norm.is_finite() && norm > 1e-9) {
            return o;
        }
        let palm = self.ik.kinematics().fk(&self.q_cmd);
        let down = GRAVITY_M_S2.normalize();
        let towards_edge = palm.rotation.column(1).dot(&down);
        if towards_edge <= 0.0 {
            return o;
        }
        let x = nalgebra::Unit::new_normalize(palm.rotation.column(0).into_owned());
        // A positive turn about x takes z towards −y: the +y (little-finger) edge rises.
        nalgebra::Rotation3::from_axis_angle(&x, self.cfg.edge_lift_rad * towards_edge) * (o / norm)
    }

    /// Integrates the learned ρ row at the goal pose: the closing motion of Eq. 11.
    pub(super) fn step_rho(&mut self) {
        let mut xi = self.goal;
        xi[6] = self.rho;
        // At least the demonstrated speed: a λ < 1 slowed the reach to meet the ball, but the
        // ball is here now.
        let lambda = self.timing.lambda().max(1.0);
        let h = self.cfg.timing.sub_dt();
        for _ in 0..self.cfg.timing.substeps {
            let v = self.ds.velocity(&xi, &self.goal);
            xi[6] += v[6] * lambda * h;
        }
        self.rho = xi[6].clamp(0.0, 1.0);
        if !self.rho.is_finite() {
            self.rho = 0.0;
        }
    }
}
