//! Step 1 of a tick, **predict**: the ball's estimate from the filter and the learned model
//! (Eq. 10), on a learned surface or by a free fit, the floor it turns round at, and whether
//! it is gone or in the hand.

use super::*;

impl Catcher {
    /// Predicts the ball path from the filtered estimate; false if there is none fresh.
    pub(super) fn predict(&mut self, now_s: f64) -> bool {
        if self.filter.len() < self.cfg.min_observations {
            return false;
        }
        let Some(last) = self.filter.last_observation_s() else {
            return false;
        };
        if now_s - last > self.cfg.stale_s {
            return false;
        }
        let n = ((self.cfg.catch.max_catch_time_s / self.cfg.path_dt_s).ceil() as usize + 1).min(MAX_PATH);
        if let Some(truth) = self.true_path.clone() {
            return self.take_true_path(&truth, now_s, n);
        }
        let Some((est, rolls)) = self.estimate else {
            return false;
        };
        let out = &mut self.path[..n];
        let predicted = if rolls {
            self.ball.predict_into(&est.state, self.cfg.path_dt_s, out)
        } else {
            self.ball
                .flight()
                .predict_into(&est.state, self.cfg.path_dt_s, out)
        };
        match predicted {
            Ok(()) => {
                self.path_len = n;
                self.cut_at_floor(now_s);
                true
            }
            Err(_) => false,
        }
    }

    /// The path from the true states ([`Catcher::set_true_path`]): `n` points from `now_s`
    /// at the path step, as far as the truth goes.
    fn take_true_path(&mut self, truth: &[PathPoint], now_s: f64, n: usize) -> bool {
        let mut j = 0;
        let mut len = 0;
        for k in 0..n {
            let t = now_s + k as f64 * self.cfg.path_dt_s;
            while j + 1 < truth.len() && truth[j + 1].t_s < t {
                j += 1;
            }
            let (Some(a), Some(b)) = (truth.get(j), truth.get(j + 1)) else {
                break;
            };
            if t < a.t_s {
                continue;
            }
            self.path[len] = a.hermite(b, t);
            len += 1;
        }
        self.path_len = len;
        self.cut_at_floor(now_s);
        self.path_len >= 2
    }

    /// The ball estimate at `now_s` and whether the ball rolls on a surface: the
    /// dynamics-aware fit, or the free quadratic fit when the dynamics leave a residual
    /// beyond [`CatcherConfig::free_fit_factor`] noise levels, the free fit explains the
    /// window better, and no observation in the window is near a learned surface (a ball
    /// just off a slope is the surface model's business).
    pub(super) fn estimate_ball(&self, now_s: f64) -> Option<(BallEstimate, bool)> {
        let (est, rolls) = self.ball.estimate(&self.filter, now_s)?;
        let k = self.cfg.free_fit_factor;
        if k > 0.0
            && !rolls
            && est.residual_rms_m > k * self.cfg.filter.noise_m
            && !self
                .filter
                .window()
                .iter()
                .any(|o| self.ball.near_surface(&o.position_m))
            && let Some(free) = self.filter.estimate_free(now_s, self.cfg.filter.window_s)
            && free.residual_rms_m < est.residual_rms_m
        {
            return Some((free, false));
        }
        Some((est, rolls))
    }

    /// Learns the floor ([`CatcherConfig::floor_memory_s`]): a ball estimated falling
    /// faster than [`FLOOR_FALL_M_S`] that turns to rising faster than [`FLOOR_RISE_M_S`]
    /// in the air, more than [`FLOOR_CLEARANCE_M`] from the palm, was stopped by something
    /// the flight model does not know (a wire); the lowest such turnaround of the last
    /// `floor_memory_s` is the floor.
    pub(super) fn track_floor(&mut self, now_s: f64) {
        if self.cfg.floor_memory_s <= 0.0 {
            return;
        }
        let Some((est, false)) = self.estimate else {
            return;
        };
        let vz = est.state.velocity_m_s.z;
        if vz < -FLOOR_FALL_M_S {
            self.falling = true;
        } else if self.falling && vz > FLOOR_RISE_M_S {
            self.falling = false;
            let palm = self.kin.fk(&self.q_cmd).position_m;
            if (est.state.position_m - palm).norm() > FLOOR_CLEARANCE_M {
                let z = est.state.position_m.z;
                let lower_fresh = self
                    .floor
                    .is_some_and(|(f, t)| now_s - t < self.cfg.floor_memory_s && f <= z);
                if !lower_fresh {
                    self.floor = Some((z, now_s));
                }
            }
        }
    }

    /// The ball is gone: its observations, and whether it was falling, go with it. (A
    /// fall left over from one flight, seen turning at the start of the next, once made
    /// the launch height the floor and every throw after the first uncatchable; a robot
    /// catches throw after throw with no reset between them.) The floor itself is kept,
    /// for [`CatcherConfig::floor_memory_s`].
    pub(super) fn forget_flight(&mut self) {
        self.filter.clear();
        self.falling = false;
    }

    /// Cuts the predicted path where it falls below the floor plus
    /// [`CatcherConfig::floor_margin_m`] (at least one point is kept).
    pub(super) fn cut_at_floor(&mut self, now_s: f64) {
        let Some((floor, t)) = self.floor else {
            return;
        };
        if now_s - t >= self.cfg.floor_memory_s {
            return;
        }
        let lowest = floor + self.cfg.floor_margin_m;
        if let Some(i) = self.path[..self.path_len]
            .iter()
            .position(|p| p.velocity_m_s.z < 0.0 && p.position_m.z < lowest)
        {
            self.path_len = i.max(1);
        }
    }

    /// How long before the planned catch the hand starts to close.
    pub(super) fn close_lead_s(&self) -> f64 {
        let speed = self.ball_v_catch.norm();
        let lead = if speed > 1e-6 {
            self.cfg.close_lead_m / speed
        } else {
            self.cfg.close_lead_max_s
        };
        lead.clamp(
            self.cfg.close_lead_s,
            self.cfg.close_lead_max_s.max(self.cfg.close_lead_s),
        )
    }

    pub(super) fn ball_gone(&self, now_s: f64) -> bool {
        self.filter
            .last_observation_s()
            .is_none_or(|t| now_s - t > self.cfg.lost_s)
    }

    pub(super) fn ball_in_hand(&self, now_s: f64) -> bool {
        if self.ball_gone(now_s) {
            return false;
        }
        let palm = self.kin.fk(&self.q_cmd).position_m;
        match self.filter.estimate(now_s, &self.ball) {
            Some(e) => (e.state.position_m - palm).norm() < 0.1,
            None => false,
        }
    }
}
