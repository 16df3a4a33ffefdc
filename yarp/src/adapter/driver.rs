//! The board thread: owns the connection to the control board, sends each command through
//! the [`Guard`], holds the arm on the watchdog, supervises the connections and restores the
//! control modes at the end.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use catchds_robot::{ARM_DOF, BOARD_DOF, JointLimit};
use catchds_schemas::messages::JointCommand;
use catchds_schemas::throttle::logged;

use super::{
    AdapterConfig, AdapterStats, Guard, HAND_DEADBAND_DEG, HOLD_MARGIN, LOCAL_PREFIX, Ports, Reading,
    SUPERVISE_PERIOD, Shared,
};
use crate::board::{self, Board, BoardError};
use crate::name::NameServer;

/// The board thread: owns the board connection, sends commands, holds on the watchdog,
/// and supervises the connections.
pub(crate) struct Driver {
    ns: NameServer,
    cfg: AdapterConfig,
    shared: Arc<Shared>,
    stats: Arc<AdapterStats>,
    ports: Ports,
    board: Option<Connected>,
    next_supervise: Instant,
    warned_board: Option<String>,
}

struct Connected {
    board: Board,
    guard: Guard,
    restore: Vec<i32>,
    sent_deg: [f64; BOARD_DOF],
    sent_at: Option<Instant>,
    hand_sent: Option<[f64; BOARD_DOF - ARM_DOF]>,
    held: bool,
    last_command: Option<Instant>,
}

const ARM_JOINTS: [usize; ARM_DOF] = [0, 1, 2, 3, 4, 5, 6];
const HAND_JOINTS: [usize; BOARD_DOF - ARM_DOF] = [7, 8, 9, 10, 11, 12, 13, 14, 15];

impl Driver {
    pub(crate) fn new(
        cfg: &AdapterConfig,
        ns: NameServer,
        shared: Arc<Shared>,
        stats: Arc<AdapterStats>,
        ports: Ports,
    ) -> Self {
        Self {
            ns,
            cfg: cfg.clone(),
            shared,
            stats,
            ports,
            board: None,
            next_supervise: Instant::now(),
            warned_board: None,
        }
    }

    fn arm(&self) -> String {
        format!("{}/right_arm", self.cfg.prefix)
    }

    pub(crate) fn run(mut self) {
        while !self.shared.stop.load(Ordering::Relaxed) {
            if Instant::now() >= self.next_supervise {
                self.supervise();
                self.next_supervise = Instant::now() + SUPERVISE_PERIOD;
            }
            // Wake for the next command, the watchdog's deadline or the next check.
            let now = Instant::now();
            let mut until = self.next_supervise;
            if let Some(d) = self.hold_deadline() {
                until = until.min(d);
            }
            let wait = until
                .saturating_duration_since(now)
                .max(Duration::from_micros(200));
            let cmd = {
                let slot = self.shared.command.lock().unwrap_or_else(|e| e.into_inner());
                let (mut slot, _) = self
                    .shared
                    .wake
                    .wait_timeout_while(slot, wait, |c| {
                        c.is_none() && !self.shared.stop.load(Ordering::Relaxed)
                    })
                    .unwrap_or_else(|e| e.into_inner());
                slot.take()
            };
            match cmd {
                Some((c, at)) => self.command(&c, at),
                None => self.watchdog(),
            }
        }
        self.restore();
    }

    fn supervise(&mut self) {
        for p in [
            Some(&self.ports.state),
            self.ports.ball.as_ref(),
            self.ports.torso.as_ref(),
        ]
        .into_iter()
        .flatten()
        {
            match p.reregister() {
                Ok(true) => tracing::info!(port = p.name(), "registered again with the name server"),
                Ok(false) => {}
                Err(e) => {
                    tracing::debug!(port = p.name(), "name server: {e}");
                    return;
                }
            }
        }
        let arm = self.arm();
        let state_out = format!("{arm}/state:o");
        let state_live = self.ports.state.connected_from(&state_out);
        if !state_live {
            if self.board.take().is_some() {
                tracing::warn!(
                    board = arm.as_str(),
                    "the board's state stream stopped; reaching it again"
                );
            }
            if let Err(e) = self.ports.state.subscribe(&state_out) {
                self.note_board_trouble(&format!("{state_out}: {e}"));
            }
        }
        if self.board.is_none() {
            self.connect_board();
        }
        if let (Some(p), Some(out)) = (&self.ports.ball, &self.cfg.ball_port)
            && !p.connected_from(out)
            && let Err(e) = p.subscribe(out)
        {
            tracing::debug!(port = out.as_str(), "ball port: {e}");
        }
        if let Some(p) = &self.ports.torso {
            let out = format!("{}/torso/state:o", self.cfg.prefix);
            if !p.connected_from(&out) {
                let _ = p.subscribe(&out);
            }
        }
    }

    fn note_board_trouble(&mut self, what: &str) {
        if self.warned_board.as_deref() != Some(what) {
            tracing::warn!("board not reachable yet: {what}");
            self.warned_board = Some(what.to_owned());
        }
    }

    fn connect_board(&mut self) {
        let arm = self.arm();
        match setup(
            &self.ns,
            &arm,
            self.cfg.arm.board_limits(),
            self.cfg.max_speed_deg_s,
        ) {
            Ok(c) => {
                let n = self.stats.board_connects.fetch_add(1, Ordering::Relaxed);
                tracing::info!(
                    board = arm.as_str(),
                    reconnection = n > 0,
                    "board reached: arm joints 0-6 in position-direct mode, hand joints 7-15 in position mode"
                );
                self.warned_board = None;
                let mut c = c;
                // Hold the arm where it is: a board may keep an old position-direct
                // reference from before the mode changed.
                if let Some(r) = self.measured()
                    && let Err(e) = send(&mut c, &r.q_deg)
                {
                    self.note_board_trouble(&e.to_string());
                    return;
                }
                self.board = Some(c);
            }
            Err(e) => self.note_board_trouble(&e.to_string()),
        }
    }

    /// The newest encoder reading, if it is fresh (younger than [`SUPERVISE_PERIOD`]).
    fn measured(&self) -> Option<Reading> {
        let r = *self.shared.reading.lock().unwrap_or_else(|e| e.into_inner());
        r.filter(|r| r.at.elapsed() < SUPERVISE_PERIOD)
    }

    fn command(&mut self, c: &JointCommand, at: Instant) {
        let measured = self.measured();
        let Some(b) = self.board.as_mut() else {
            let n = self.stats.commands_refused.fetch_add(1, Ordering::Relaxed) + 1;
            if logged(n) {
                tracing::warn!("a command refused: the board is not connected");
            }
            return;
        };
        let mut target: [f64; BOARD_DOF] = std::array::from_fn(|i| c.q[i].to_degrees());
        let from = match (b.sent_at, measured) {
            (Some(_), _) if !b.held => b.sent_deg,
            (_, Some(r)) => r.q_deg,
            _ => [f64::NAN; BOARD_DOF],
        };
        let dt = b
            .sent_at
            .map_or(0.02, |t| at.duration_since(t).as_secs_f64().clamp(0.005, 0.05));
        let applied = match b.guard.apply(&mut target, &from, dt) {
            Ok(a) => a,
            Err(e) => {
                self.stats.commands_refused.fetch_add(1, Ordering::Relaxed);
                tracing::warn!("a command refused: {e}");
                return;
            }
        };
        if applied.clamped {
            self.stats.commands_clamped.fetch_add(1, Ordering::Relaxed);
        }
        if applied.slowed {
            self.stats.commands_slowed.fetch_add(1, Ordering::Relaxed);
        }
        if b.held {
            tracing::info!("commands again: the watchdog hold ends");
            b.held = false;
        }
        b.last_command = Some(at);
        if let Err(e) = send(b, &target) {
            tracing::warn!("sending to the board: {e}; reaching it again");
            self.board = None;
            return;
        }
        self.stats.commands.fetch_add(1, Ordering::Relaxed);
        self.stats
            .command_latency
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .record(at.elapsed());
    }

    /// When the arm is to be held if no command comes: [`HOLD_MARGIN`] before the
    /// watchdog period ends, so that the hold is on the board within the period.
    fn hold_deadline(&self) -> Option<Instant> {
        let b = self.board.as_ref()?;
        if b.held {
            return None;
        }
        Some(b.last_command? + self.cfg.watchdog.saturating_sub(HOLD_MARGIN))
    }

    fn watchdog(&mut self) {
        let Some(deadline) = self.hold_deadline() else {
            return;
        };
        if Instant::now() < deadline {
            return;
        }
        let measured = self.measured();
        let Some(b) = self.board.as_mut() else { return };
        let Some(r) = measured else { return };
        b.held = true;
        let sent = send(b, &r.q_deg);
        let n = self.stats.holds.fetch_add(1, Ordering::Relaxed);
        tracing::warn!(
            holds = n + 1,
            "watchdog: no command for {} ms; holding the arm where its encoders are",
            self.cfg.watchdog.as_millis()
        );
        if let Err(e) = sent {
            tracing::warn!("holding the arm: {e}; reaching the board again");
            self.board = None;
        }
    }

    fn restore(&mut self) {
        let measured = self.measured();
        let Some(mut b) = self.board.take() else { return };
        // Hold the arm where it is first, then give the board back its modes.
        if let Some(r) = measured
            && let Err(e) = send(&mut b, &r.q_deg)
        {
            tracing::warn!("holding the arm before stopping: {e}");
        }
        let mut failed = 0;
        for (j, &m) in b.restore.iter().enumerate() {
            if b.board.set_control_mode(j, m).is_err() {
                failed += 1;
            }
        }
        if failed == 0 {
            tracing::info!(board = b.board.base(), "control modes restored");
        } else {
            tracing::warn!(
                board = b.board.base(),
                "{failed} control modes could not be restored"
            );
        }
    }
}

fn setup(
    ns: &NameServer,
    arm: &str,
    robot_limits: &[JointLimit; BOARD_DOF],
    max_speed_deg_s: f64,
) -> Result<Connected, BoardError> {
    let mut board = Board::connect(ns, arm, &format!("{LOCAL_PREFIX}/right_arm"))?;
    if board.axes() != BOARD_DOF {
        return Err(BoardError::Refused {
            port: format!("{arm}/rpc:i"),
            request: "[get] [axes]".into(),
            reply: format!("{} axes; the right arm has {BOARD_DOF}", board.axes()),
        });
    }
    let limits: Vec<Option<(f64, f64)>> = (0..BOARD_DOF).map(|j| board.limits(j).ok()).collect();
    let reported = limits.iter().filter(|l| l.is_some()).count();
    if reported < BOARD_DOF {
        tracing::info!(
            "the board reports limits for {reported} of {BOARD_DOF} joints; the robot's own limits apply to the rest"
        );
    }
    let restore = board.control_modes()?;
    for j in ARM_JOINTS {
        board.set_control_mode(j, board::MODE_POSITION_DIRECT)?;
    }
    for j in HAND_JOINTS {
        board.set_control_mode(j, board::MODE_POSITION)?;
    }
    Ok(Connected {
        board,
        guard: Guard::new(robot_limits, &limits, max_speed_deg_s),
        restore,
        sent_deg: [f64::NAN; BOARD_DOF],
        sent_at: None,
        hand_sent: None,
        held: false,
        last_command: None,
    })
}

fn send(b: &mut Connected, target_deg: &[f64; BOARD_DOF]) -> Result<(), BoardError> {
    b.board
        .stream_position_direct(&ARM_JOINTS, &target_deg[..ARM_DOF])?;
    let hand: [f64; BOARD_DOF - ARM_DOF] = std::array::from_fn(|i| target_deg[ARM_DOF + i]);
    let moved = b.hand_sent.is_none_or(|h| {
        h.iter()
            .zip(&hand)
            .any(|(a, c)| (a - c).abs() > HAND_DEADBAND_DEG)
    });
    if moved {
        b.board.position_move(&HAND_JOINTS, &hand)?;
        b.hand_sent = Some(hand);
    }
    b.sent_deg = *target_deg;
    b.sent_at = Some(Instant::now());
    Ok(())
}
