//! What a trial came to ([`Trial`]), what a scene's trials came to ([`SceneSummary`],
//! the JSON of `catchds demo --json`), and the table the demo prints.

use std::collections::BTreeMap;

use catchds_robot::stats::{quantile_of, wilson_95};
use catchds_schemas::messages::Outcome;
use serde::Serialize;

/// One trial's result.
#[derive(Debug, Clone, Serialize)]
pub struct Trial {
    /// Scene.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Ground truth: the true path was catchable from rest.
    pub catchable: bool,
    /// The controller moved to catch (entered `reach`).
    pub attempted: bool,
    /// Outcome reported by the physics.
    pub outcome: Outcome,
    /// Why, from the physics.
    pub reason: String,
    /// First ball–hand contact − planned catch time \[s\].
    pub timing_error_s: Option<f64>,
    /// Distance from the first contact's ball position to the planned catch point \[m\].
    pub position_error_m: Option<f64>,
    /// Planned catch time (onset + T) \[s\].
    pub planned_catch_s: Option<f64>,
    /// First ball–hand contact \[s\].
    pub contact_s: Option<f64>,
    /// Episode length \[s\].
    pub end_s: f64,
    /// Lockstep, and every step had the controller's answer: the same seed gives this
    /// trial again. False when the physics had to step without the answer (a slow or
    /// lost controller) or the clock was the wall's (`--realtime`).
    pub reproducible: bool,
}

/// A scene's summary (the JSON of `--json`).
#[derive(Debug, Clone, Serialize)]
pub struct SceneSummary {
    /// Trials run.
    pub trials: usize,
    /// Catchable by the ground truth.
    pub catchable: usize,
    /// Caught (any trial).
    pub caught: usize,
    /// Caught among the catchable trials (the numerator of `success_rate`).
    pub caught_catchable: usize,
    /// Caught among the catchable / catchable.
    pub success_rate: f64,
    /// 95 % Wilson score interval of `success_rate` (NaNs when nothing is catchable).
    pub success_ci95: [f64; 2],
    /// Not catchable and not attempted.
    pub rejected_correctly: usize,
    /// `rejected_correctly` / not catchable.
    pub rejection_rate: f64,
    /// 95 % Wilson score interval of `rejection_rate`.
    pub rejection_ci95: [f64; 2],
    /// |timing error| p50 over caught-or-touched attempts \[ms\].
    pub timing_error_ms_p50: f64,
    /// |timing error| p95 \[ms\].
    pub timing_error_ms_p95: f64,
    /// Catch position error p50 \[mm\].
    pub position_error_mm_p50: f64,
    /// Controller tick p50 over the ticks that tracked, reached or closed (prediction,
    /// planning, timing, IK) \[µs\] (in-process only; NaN with `--attach`).
    pub tick_us_p50: f64,
    /// Controller tick p99 \[µs\].
    pub tick_us_p99: f64,
    /// The catchable trials that were not caught, by where they were lost.
    pub missed: Misses,
    /// Trials that are not reproducible ([`Trial::reproducible`]).
    pub not_reproducible: usize,
}

/// Where the catchable trials that were not caught were lost (the three counts add up to
/// `catchable − caught among the catchable`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Misses {
    /// The arm never moved: the catcher judged the ball not catchable.
    pub not_attempted: usize,
    /// The arm moved, but the ball never touched the hand.
    pub never_touched: usize,
    /// The ball touched the hand and was not held.
    pub dropped: usize,
}

impl Misses {
    /// Counts the catchable, uncaught trials of `trials` by where they were lost.
    pub fn of(trials: &[Trial]) -> Self {
        let mut m = Self::default();
        for t in trials
            .iter()
            .filter(|t| t.catchable && t.outcome != Outcome::Caught)
        {
            if !t.attempted {
                m.not_attempted += 1;
            } else if t.contact_s.is_none() {
                m.never_touched += 1;
            } else {
                m.dropped += 1;
            }
        }
        m
    }
}

/// (p50, p99) of `v` (NaN when empty).
pub fn percentiles(v: &[f64]) -> (f64, f64) {
    (quantile_of(v, 0.5), quantile_of(v, 0.99))
}

/// The summary of a scene's `trials`, with the controller's tick times `tick_us` (empty
/// when the controller ran elsewhere).
pub fn summarise(trials: &[Trial], tick_us: &[f64]) -> SceneSummary {
    let catchable = trials.iter().filter(|t| t.catchable).count();
    let caught = trials.iter().filter(|t| t.outcome == Outcome::Caught).count();
    let caught_catchable = trials
        .iter()
        .filter(|t| t.catchable && t.outcome == Outcome::Caught)
        .count();
    let uncatchable = trials.len() - catchable;
    let rejected = trials.iter().filter(|t| !t.catchable && !t.attempted).count();
    let timing: Vec<f64> = trials
        .iter()
        .filter(|t| t.attempted)
        .filter_map(|t| t.timing_error_s.map(|e| e.abs() * 1e3))
        .collect();
    let pos: Vec<f64> = trials
        .iter()
        .filter(|t| t.attempted)
        .filter_map(|t| t.position_error_m.map(|e| e * 1e3))
        .collect();
    let (t50, t99) = percentiles(tick_us);
    SceneSummary {
        trials: trials.len(),
        catchable,
        caught,
        caught_catchable,
        success_rate: if catchable > 0 {
            caught_catchable as f64 / catchable as f64
        } else {
            f64::NAN
        },
        success_ci95: wilson_95(caught_catchable, catchable),
        rejected_correctly: rejected,
        rejection_rate: if uncatchable > 0 {
            rejected as f64 / uncatchable as f64
        } else {
            f64::NAN
        },
        rejection_ci95: wilson_95(rejected, uncatchable),
        timing_error_ms_p50: quantile_of(&timing, 0.5),
        timing_error_ms_p95: quantile_of(&timing, 0.95),
        position_error_mm_p50: quantile_of(&pos, 0.5),
        tick_us_p50: t50,
        tick_us_p99: t99,
        missed: Misses::of(trials),
        not_reproducible: trials.iter().filter(|t| !t.reproducible).count(),
    }
}

fn fmt(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".to_string()
    }
}

/// The summary table and the misses lines under it.
pub fn table(summaries: &BTreeMap<String, SceneSummary>) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<7} {:>6} {:>9} {:>6} {:>12} {:>8} {:>11} {:>9} {:>13} {:>13} {:>9} {:>13}",
        "scene",
        "trials",
        "catchable",
        "caught",
        "of catchable",
        "success",
        "95% CI",
        "rejected",
        "timing p50/95",
        "pos err p50",
        "tick p50",
        "tick p99"
    );
    for (name, s) in summaries {
        let _ = writeln!(
            out,
            "{:<7} {:>6} {:>9} {:>6} {:>12} {:>7}% {:>11} {:>4}/{:<4} {:>6}/{:<3} ms {:>10} mm {:>6} µs {:>10} µs",
            name,
            s.trials,
            s.catchable,
            s.caught,
            s.caught_catchable,
            fmt(s.success_rate * 100.0, 1),
            format!(
                "{}–{}%",
                fmt(s.success_ci95[0] * 100.0, 0),
                fmt(s.success_ci95[1] * 100.0, 0)
            ),
            s.rejected_correctly,
            s.trials - s.catchable,
            fmt(s.timing_error_ms_p50, 0),
            fmt(s.timing_error_ms_p95, 0),
            fmt(s.position_error_mm_p50, 0),
            fmt(s.tick_us_p50, 0),
            fmt(s.tick_us_p99, 0)
        );
    }
    for (name, s) in summaries {
        let m = &s.missed;
        let lost = m.not_attempted + m.never_touched + m.dropped;
        if lost > 0 {
            let _ = writeln!(
                out,
                "{name}: {lost} catchable missed: {} not attempted, {} reached for but never touched, {} touched and dropped",
                m.not_attempted, m.never_touched, m.dropped
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn trial(catchable: bool, attempted: bool, outcome: Outcome, contact_s: Option<f64>) -> Trial {
        Trial {
            scenario: "throw".into(),
            seed: 1,
            catchable,
            attempted,
            outcome,
            reason: String::new(),
            timing_error_s: None,
            position_error_m: None,
            planned_catch_s: None,
            contact_s,
            end_s: 1.0,
            reproducible: true,
        }
    }

    #[test]
    fn misses_sort_the_uncaught_catchable_trials_by_where_they_were_lost() {
        let trials = [
            trial(true, true, Outcome::Caught, Some(0.5)),
            trial(true, false, Outcome::Missed, None),
            trial(true, false, Outcome::Missed, Some(0.7)),
            trial(true, true, Outcome::Missed, None),
            trial(true, true, Outcome::Missed, Some(0.6)),
            trial(true, true, Outcome::Missed, Some(0.6)),
            // Not catchable: no miss, whatever happened.
            trial(false, true, Outcome::Missed, Some(0.6)),
            trial(false, false, Outcome::Missed, None),
        ];
        let m = Misses::of(&trials);
        assert_eq!(
            m,
            Misses {
                not_attempted: 2,
                never_touched: 1,
                dropped: 2
            }
        );
        let s = summarise(&trials, &[]);
        assert_eq!(s.missed, m);
        let caught = trials
            .iter()
            .filter(|t| t.catchable && t.outcome == Outcome::Caught)
            .count();
        assert_eq!(
            m.not_attempted + m.never_touched + m.dropped,
            s.catchable - caught
        );
    }
}
