//! The expert: a [`Catcher`] (Algorithm 1) fed one env's sensor messages exactly as the
//! controller service feeds it from the keys (`catchds controller`): each step's ball
//! observations first (with `now` = the newest state stamp seen, or the observation's own
//! stamp if later), then its joint states, ticking on the first state at or after each
//! 20 ms boundary of the states' clock. Its latest command is the expert action for the
//! next step, as the controller's command stamped at a state is what the lockstep physics
//! applies in the following period.

use catchds_controller::catching::{Catcher, TickOutput};
use catchds_schemas::messages::{BallObservation, JointState};

/// One env's catcher and its feed state.
#[derive(Debug, Clone)]
pub struct Expert {
    catcher: Catcher,
    last_stamp: f64,
    next_tick: f64,
    last: Option<TickOutput>,
    refused: u64,
}

impl Expert {
    /// An expert running a copy of `prototype` (building a catcher costs ~65 ms; a copy
    /// does not).
    pub fn new(prototype: &Catcher) -> Self {
        let mut catcher = prototype.clone();
        catcher.reset();
        Self {
            catcher,
            last_stamp: f64::NEG_INFINITY,
            next_tick: f64::NEG_INFINITY,
            last: None,
            refused: 0,
        }
    }

    /// A new episode.
    pub fn reset(&mut self) {
        self.catcher.reset();
        self.last_stamp = f64::NEG_INFINITY;
        self.next_tick = f64::NEG_INFINITY;
        self.last = None;
    }

    /// Feeds one step's messages, ticking as the controller service would.
    pub fn feed(&mut self, balls: &[BallObservation], states: &[JointState]) {
        for obs in balls {
            let now = self.last_stamp.max(obs.stamp_s);
            if self.catcher.observe_ball(obs, now).is_err() {
                self.refused += 1;
            }
        }
        let period = self.catcher.config().dt_s;
        for js in states {
            self.last_stamp = js.stamp_s;
            if self.catcher.observe_joints(js).is_err() {
                self.refused += 1;
                continue;
            }
            if js.stamp_s + 1e-6 < self.next_tick {
                continue;
            }
            self.next_tick = js.stamp_s + 0.75 * period;
            self.last = Some(self.catcher.tick(js.stamp_s));
        }
    }

    /// The latest tick, if the catcher has ticked since the reset.
    pub fn last(&self) -> Option<&TickOutput> {
        self.last.as_ref()
    }

    /// The catcher itself (for diagnostics such as [`Catcher::set_true_path`]).
    pub fn catcher_mut(&mut self) -> &mut Catcher {
        &mut self.catcher
    }

    /// Observations and states the catcher refused since it was built.
    pub fn refused(&self) -> u64 {
        self.refused
    }
}
