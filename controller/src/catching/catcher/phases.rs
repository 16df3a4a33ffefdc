//! Step 2 of a tick, **plan**, and the phases it moves through (see the
//! [module](super) doc): tracking, the reach and its onset, giving up, returning to rest.

use super::*;

impl Catcher {
    pub(super) fn set_phase(&mut self, phase: Phase, now_s: f64) {
        if self.phase != phase {
            self.phase = phase;
            self.phase_since_s = now_s;
            self.misses = 0;
            self.hits = 0;
        }
    }

    pub(super) fn plan(&mut self, now_s: f64) -> Option<Result<Catch, NotCatchable>> {
        if !self.predict(now_s) {
            return None;
        }
        let q = self.measured_q.unwrap_or(self.q_cmd);
        // Plan from where the hand is being driven (the command), which is where the
        // DS state is; at rest both agree.
        let q_from = if self.phase == Phase::Reach { self.q_cmd } else { q };
        let hand = self.kin.fk(&q_from).position_m;
        let path = &self.path[..self.path_len];
        if self.cfg.keep_faced_tilt_rad > 0.0
            && self.phase == Phase::Reach
            && self.faced
            && self.floor.is_none()
            && let Some(t) = self.planned_catch_s
            && let Ok(c) = self.keep.plan_near(
                path,
                now_s,
                &hand,
                &q_from,
                &self.reach,
                &self.ik,
                (t, KEEP_WINDOW_S),
            )
        {
            self.planned_faced = true;
            return Some(Ok(c));
        }
        if self.cfg.facing_tilt_rad < self.cfg.catch.max_tilt_rad
            && let Ok(c) = self
                .facing
                .plan(path, now_s, &hand, &q_from, &self.reach, &self.ik)
        {
            self.planned_faced = true;
            return Some(Ok(c));
        }
        self.planned_faced = false;
        Some(
            self.planner
                .plan(path, now_s, &hand, &q_from, &self.reach, &self.ik),
        )
    }

    pub(super) fn goal_of(c: &Catch) -> Xi {
        let mut g = Xi::zeros();
        g.fixed_rows_mut::<3>(0).copy_from(&c.position_m);
        g.fixed_rows_mut::<3>(3).copy_from(&c.palm_direction);
        g[6] = 0.0;
        g
    }

    /// Motion onset: ξ from the measured palm pose, the hand cupped, the plan accepted.
    pub(super) fn start_reach(&mut self, c: &Catch, now_s: f64) {
        self.rho = self.cfg.cup_rho;
        self.hand_cmd = self.hand.joints(self.rho).unwrap_or(*self.hand.open());
        let q = self.measured_q.unwrap_or(self.q_cmd);
        let pose = self.kin.fk(&q);
        let mut xi = Xi::zeros();
        xi.fixed_rows_mut::<3>(0).copy_from(&pose.position_m);
        xi.fixed_rows_mut::<3>(3).copy_from(&pose.palm_direction());
        xi[6] = 1.0;
        self.xi = xi;
        self.q_cmd = q;
        self.onset_s = now_s;
        self.pause_until_s = f64::NEG_INFINITY;
        self.timing.reset();
        self.accept_plan(c, now_s);
        self.set_phase(Phase::Reach, now_s);
    }

    pub(super) fn accept_plan(&mut self, c: &Catch, now_s: f64) {
        self.goal = Self::goal_of(c);
        self.ball_v_catch = c.ball_velocity_m_s;
        self.wanted_s = (c.t_catch_s - self.onset_s).max(self.cfg.dt_s);
        self.planned_catch_s = Some(c.t_catch_s);
        self.faced = self.planned_faced;
        self.catchable = true;
        let _ = now_s;
    }

    pub(super) fn move_to_rest(&mut self) {
        let max = self.cfg.return_speed_rad_s * self.cfg.dt_s;
        for i in 0..self.q_cmd.len() {
            let d = (self.rest[i] - self.q_cmd[i]).clamp(-max, max);
            self.q_cmd[i] += d;
        }
        self.hand_cmd = *self.hand.open();
        self.rho = 1.0;
    }

    /// The first tick with a measured posture after `new` or `reset`: an arm away from
    /// rest is commanded from where it is, and returns to rest from there.
    pub(super) fn settle(&mut self, now_s: f64) {
        if !self.settle {
            return;
        }
        if self.phase != Phase::Wait {
            self.settle = false;
            return;
        }
        let Some(q) = self.measured_q else { return };
        self.settle = false;
        if (q - self.rest).amax() > SETTLE_RAD {
            self.q_cmd = q;
            self.set_phase(Phase::Return, now_s);
        }
    }

    /// In `return`, one more prediction ([`CatcherConfig::replan_after_reject`]); true if a
    /// new reach started.
    pub(super) fn replan_from_return(&mut self, now_s: f64) -> bool {
        if !self.cfg.replan_after_reject || self.ball_gone(now_s) {
            return false;
        }
        match self.plan(now_s) {
            Some(Ok(c)) => {
                self.hits += 1;
                if !self.onset_ready(&c) {
                    return false;
                }
                self.rejected = false;
                self.start_reach(&c, now_s);
                true
            }
            Some(Err(_)) | None => {
                self.hits = 0;
                false
            }
        }
    }

    /// Whether `c`, the latest of `hits` catchable verdicts in a row, starts the
    /// motion ([`CatcherConfig::accept_ticks`], [`CatcherConfig::onset_tilt_rad`], and
    /// from `track` [`CatcherConfig::onset_margin_m`]).
    pub(super) fn onset_ready(&self, c: &Catch) -> bool {
        let needed = if c.tilt_rad > self.cfg.onset_tilt_rad {
            self.cfg.tilted_accept_ticks.max(self.cfg.accept_ticks)
        } else {
            self.cfg.accept_ticks
        };
        let margin_ok = self.phase != Phase::Track || c.margin_m >= self.cfg.onset_margin_m;
        margin_ok && self.hits >= needed
    }

    pub(super) fn tick_track(&mut self, now_s: f64) {
        if self.ball_gone(now_s) {
            self.set_phase(Phase::Wait, now_s);
            self.forget_flight();
            return;
        }
        match self.plan(now_s) {
            Some(Ok(c)) => {
                self.hits += 1;
                self.catchable = true;
                if self.onset_ready(&c) {
                    self.start_reach(&c, now_s)
                }
            }
            Some(Err(_)) => {
                self.hits = 0;
                self.catchable = false;
                self.misses += 1;
                if self.misses >= self.cfg.reject_ticks {
                    self.rejected = true;
                    self.set_phase(Phase::Return, now_s);
                }
            }
            None => {}
        }
    }

    pub(super) fn tick_reach(&mut self, now_s: f64) {
        match self.plan(now_s) {
            Some(Ok(c)) => {
                self.accept_plan(&c, now_s);
                self.misses = 0;
            }
            Some(Err(_)) | None => {
                // Keep the last plan (ball lost for a moment, or a bad prediction).
                self.misses += 1;
                if self.misses >= self.cfg.abort_ticks {
                    self.give_up_reach(now_s);
                    return;
                }
            }
        }
        self.step_ds(now_s);
        self.rho = self.cfg.cup_rho;
        self.hand_cmd = self.hand.joints(self.rho).unwrap_or(*self.hand.open());
        let catch_at = self.planned_catch_s.unwrap_or(now_s);
        if now_s + self.cfg.dt_s * 0.5 >= catch_at - self.close_lead_s() {
            if self.plan_is_stale() {
                self.give_up_reach(now_s);
                return;
            }
            self.set_phase(Phase::Close, now_s);
        }
    }

    /// Ends a reach without closing: `return`, where prediction and planning go on.
    pub(super) fn give_up_reach(&mut self, now_s: f64) {
        self.catchable = false;
        self.set_phase(Phase::Return, now_s);
        self.pause_until_s = now_s + self.cfg.abort_pause_s;
        self.step_toward_rest(now_s);
    }

    /// `return`'s motion: one step toward rest, unless a given-up reach still holds its
    /// pose ([`CatcherConfig::abort_pause_s`]; with 0 the step is taken at once).
    pub(super) fn step_toward_rest(&mut self, now_s: f64) {
        if now_s >= self.pause_until_s {
            self.move_to_rest();
        }
    }

    /// Whether the plan kept through this tick's failed plan no longer fits the newest
    /// prediction ([`CatcherConfig::stale_plan_m`]): the last path predicted, this tick's
    /// unless the ball has been unseen longer than [`CatcherConfig::stale_s`]. With no path
    /// since the reset the plan is kept.
    pub(super) fn plan_is_stale(&self) -> bool {
        let limit = self.cfg.stale_plan_m;
        if limit <= 0.0 || self.misses == 0 || self.path_len == 0 {
            return false;
        }
        let goal = Vector3::new(self.goal[0], self.goal[1], self.goal[2]);
        self.path[..self.path_len]
            .iter()
            .all(|p| (p.position_m - goal).norm() > limit)
    }
}
