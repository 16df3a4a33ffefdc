//! The files of `catchds demo --out DIR`: `trials.csv` (one row per trial), `summary.json`
//! (the scenes' summaries) and the plots ([`super::plot`]).

use std::path::Path;

use anyhow::Context as _;
use catchds_controller::object::PathPoint;
use catchds_schemas::messages::{BallPrediction, JointState};

use catchds_robot::Robot;

use super::{DemoRun, Seen, Trial, Truth};

/// `summary.json` and `demo --json`: every scene's summary, by name.
#[derive(Debug, serde::Serialize)]
pub struct SummaryReport<'a> {
    /// The scenes run.
    pub scenarios: &'a std::collections::BTreeMap<String, super::SceneSummary>,
}

impl<'a> SummaryReport<'a> {
    /// The report of these summaries.
    pub fn new(scenarios: &'a std::collections::BTreeMap<String, super::SceneSummary>) -> Self {
        Self { scenarios }
    }
}

/// Writes `trials.csv`, `summary.json` and the plots of `run` into `dir`.
pub fn write(robot: &Robot, dir: &Path, run: &DemoRun) -> anyhow::Result<()> {
    let (results, summaries) = (&run.results, &run.summaries);
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut csv = String::from(
        "scenario,seed,catchable,attempted,outcome,timing_error_s,position_error_m,planned_catch_s,contact_s,end_s,reason,reproducible\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
    for rows in results.values() {
        for (t, _, _) in rows {
            csv.push_str(&format!(
                "{},{},{},{},{:?},{},{},{},{},{},\"{}\",{}\n",
                t.scenario,
                t.seed,
                t.catchable,
                t.attempted,
                t.outcome,
                opt(t.timing_error_s),
                opt(t.position_error_m),
                opt(t.planned_catch_s),
                opt(t.contact_s),
                t.end_s,
                t.reason.replace('"', "'"),
                t.reproducible
            ));
        }
    }
    std::fs::write(dir.join("trials.csv"), csv)?;
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&crate::outputs::json(&SummaryReport::new(summaries))?)?,
    )?;
    super::plot::write(
        robot,
        dir,
        results.iter().map(|(k, v)| (k.as_str(), v.as_slice())),
        summaries,
    )?;
    Ok(())
}

/// What the plots need of a trial.
pub struct TrialView<'a> {
    /// The trial.
    pub trial: &'a Trial,
    /// The true ball path.
    pub truth: &'a [PathPoint],
    /// Planned catch points over time: (stamp, target position).
    pub plans: Vec<(f64, [f64; 3])>,
    /// The ball paths the controller planned on, oldest first.
    pub predictions: &'a [BallPrediction],
    /// Joint states seen (for the hand's path by FK).
    pub states: &'a [JointState],
}

/// Views of the trials of one scene for plotting.
pub fn views(rows: &[(Trial, Truth, Seen)]) -> Vec<TrialView<'_>> {
    rows.iter()
        .map(|(t, truth, seen)| TrialView {
            trial: t,
            truth: &truth.path,
            plans: seen
                .plans
                .iter()
                .filter(|p| p.catchable)
                .map(|p| (p.stamp_s, [p.target[0], p.target[1], p.target[2]]))
                .collect(),
            predictions: &seen.predictions,
            states: &seen.states,
        })
        .collect()
}
