//! The plots of `catchds demo --out DIR`: for the first trials of each scene, the hand's
//! path (FK of the joint states that crossed the network) against the true ball path, the
//! ball paths the controller predicted (`catch/prediction`, one every 0.1 s of tracking and
//! reaching, at most [`PREDICTIONS_SHOWN`]) and the catch points it planned over time, seen
//! from the side (x–z) and from above (x–y); and the success rates by scene.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context as _;
use catchds_robot::{ARM_DOF, Robot};
use catchds_schemas::messages::BallPrediction;

use super::output::views;
use super::{SceneSummary, Seen, Trial, Truth};
use crate::plot::{self, Color, Figure, Legend, Panel, Series};

/// Trials drawn per scene.
pub const SHOWN: usize = 3;
/// The x range of the path plots \[m\] (front is −x).
const X_RANGE: (f64, f64) = (-1.5, 0.3);
/// Predicted paths drawn per trial, at most.
const PREDICTIONS_SHOWN: usize = 12;
/// Least time between two predicted paths drawn \[s\].
const PREDICTION_SPACING_S: f64 = 0.1;

/// The predictions to draw: those of the trial's own episode (after the last time its
/// stamps went back), one at least [`PREDICTION_SPACING_S`] after the one before, thinned
/// evenly to [`PREDICTIONS_SHOWN`].
fn predictions_to_draw(all: &[BallPrediction]) -> Vec<&BallPrediction> {
    let start = all
        .windows(2)
        .rposition(|w| w[1].stamp_s < w[0].stamp_s)
        .map_or(0, |i| i + 1);
    let mut spaced: Vec<&BallPrediction> = Vec::new();
    for p in &all[start..] {
        if spaced
            .last()
            .is_none_or(|q| p.stamp_s - q.stamp_s >= PREDICTION_SPACING_S - 1e-9)
            && !p.positions_m.is_empty()
        {
            spaced.push(p);
        }
    }
    if spaced.len() <= PREDICTIONS_SHOWN {
        return spaced;
    }
    (0..PREDICTIONS_SHOWN)
        .map(|k| spaced[k * (spaced.len() - 1) / (PREDICTIONS_SHOWN - 1)])
        .collect()
}

/// Writes `paths_<scene>.png` (+ `.svg`) per scene and `success.png`.
pub fn write<'a>(
    robot: &Robot,
    dir: &Path,
    scenes: impl Iterator<Item = (&'a str, &'a [(Trial, Truth, Seen)])>,
    summaries: &BTreeMap<String, SceneSummary>,
) -> anyhow::Result<()> {
    let kin = robot.kinematics();
    for (name, rows) in scenes {
        let mut fig = Figure::new(format!(
            "{name}: hand (blue), ball true (grey) / predicted (orange), planned catch (green)"
        ))
        .columns(2)
        .size(1400, 500 * SHOWN.min(rows.len()).max(1) as u32);
        for v in views(rows).into_iter().take(SHOWN) {
            let hand: Vec<[f64; 3]> = v
                .states
                .iter()
                .filter(|s| s.q.len() >= ARM_DOF)
                .map(|s| {
                    kin.fk(&catchds_robot::kinematics::with_arm(&kin.rest(), &s.q))
                        .position_m
                        .into()
                })
                .collect();
            let ball: Vec<[f64; 3]> = v.truth.iter().map(|p| p.position_m.into()).collect();
            let plans: Vec<[f64; 3]> = v.plans.iter().map(|p| p.1).collect();
            let predicted = predictions_to_draw(v.predictions);
            let title = format!(
                "seed {}: {:?}{}",
                v.trial.seed,
                v.trial.outcome,
                if v.trial.catchable { "" } else { " (not catchable)" }
            );
            for (ax, label) in [(2usize, "z [m]"), (1, "y [m]")] {
                let pick = |pts: &[[f64; 3]]| pts.iter().map(|p| (p[0], p[ax])).collect::<Vec<_>>();
                // The vertical range of what was, not of what was predicted: a prediction
                // runs on below the floor and past the robot, and is cut at the frame.
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for (x, y) in pick(&ball).into_iter().chain(pick(&hand)).chain(pick(&plans)) {
                    if (X_RANGE.0..=X_RANGE.1).contains(&x) && y.is_finite() {
                        lo = lo.min(y);
                        hi = hi.max(y);
                    }
                }
                let pad = (0.1 * (hi - lo)).max(0.05);
                let mut panel = Panel::new(format!("{title} — x–{}", if ax == 2 { "z" } else { "y" }))
                    .xlabel("x [m] (front is −x)")
                    .ylabel(label)
                    .series(
                        Series::new(pick(&ball), Color::GREY)
                            .width(2.0)
                            .label("ball (true)"),
                    );
                for (k, p) in predicted.iter().enumerate() {
                    let line = Series::new(pick(&p.positions_m), plot::palette(3)).width(0.8);
                    panel = panel.series(if k == 0 {
                        line.label(format!("ball (predicted, every {PREDICTION_SPACING_S} s)"))
                    } else {
                        line
                    });
                }
                let panel = panel
                    .series(
                        Series::new(pick(&hand), plot::palette(0))
                            .width(2.2)
                            .label("hand"),
                    )
                    .series(
                        Series::new(pick(&plans), plot::palette(2))
                            .width(1.2)
                            .dashed()
                            .label("planned catch point"),
                    )
                    .x_range(X_RANGE.0, X_RANGE.1)
                    .legend(if ax == 2 {
                        Legend::UpperLeft
                    } else {
                        Legend::Hidden
                    });
                let panel = if lo.is_finite() && hi.is_finite() {
                    panel.y_range(lo - pad, hi + pad)
                } else {
                    panel
                };
                fig = fig.panel(panel);
            }
        }
        fig.save(
            dir.join(format!("paths_{name}.svg")),
            dir.join(format!("paths_{name}.png")),
        )
        .with_context(|| format!("writing the {name} plot"))?;
    }
    // Success by scene: one thick vertical bar per scene.
    let mut panel = Panel::new("caught / catchable by scene, with its 95 % interval")
        .xlabel("scene (1 = first in the table)")
        .ylabel("success rate")
        .y_range(0.0, 1.05)
        .legend(Legend::Hidden);
    for (i, (name, s)) in summaries.iter().enumerate() {
        let x = i as f64 + 1.0;
        let y = if s.success_rate.is_finite() {
            s.success_rate
        } else {
            0.0
        };
        panel = panel.series(
            Series::new(vec![(x, 0.0), (x, y)], plot::palette(i))
                .width(18.0)
                .label(name.clone()),
        );
        // The 95 % Wilson interval as a whisker with caps (unlabelled: not in the legend).
        let [lo, hi] = s.success_ci95;
        if lo.is_finite() && hi.is_finite() {
            let cap = 0.08;
            for points in [
                vec![(x, lo), (x, hi)],
                vec![(x - cap, lo), (x + cap, lo)],
                vec![(x - cap, hi), (x + cap, hi)],
            ] {
                panel = panel.series(Series::new(points, Color::BLACK).width(1.5));
            }
        }
    }
    let fig = Figure::new("catchds demo: success on catchable trials")
        .size(700, 450)
        .panel(
            panel
                .x_range(0.0, summaries.len() as f64 + 1.0)
                .legend(Legend::UpperRight),
        );
    fig.save(dir.join("success.svg"), dir.join("success.png"))
        .context("writing the success plot")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(stamps: &[f64]) -> Vec<BallPrediction> {
        stamps
            .iter()
            .map(|&t| {
                let mut p = BallPrediction::new(t, 0.03);
                p.positions_m.push([t, 0.0, 0.0]);
                p
            })
            .collect()
    }

    fn stamps(drawn: &[&BallPrediction]) -> Vec<f64> {
        drawn.iter().map(|p| p.stamp_s).collect()
    }

    #[test]
    fn predictions_drawn_are_the_episode_s_own_one_every_tenth_of_a_second() {
        // A late one of the episode before (stamp 2.0), then 0.0, 0.02, … 0.3.
        let mut all = at(&[2.0]);
        all.extend(at(&(0..16).map(|k| 0.02 * k as f64).collect::<Vec<_>>()));
        assert_eq!(stamps(&predictions_to_draw(&all)), [0.0, 0.1, 0.2, 0.3]);
        // An empty prediction is skipped.
        let mut gap = at(&[0.0, 0.1]);
        gap[1].positions_m.clear();
        gap.extend(at(&[0.12]));
        assert_eq!(stamps(&predictions_to_draw(&gap)), [0.0, 0.12]);
        assert!(predictions_to_draw(&[]).is_empty());
    }

    #[test]
    fn a_long_trial_s_predictions_are_thinned_evenly_to_the_most_drawn() {
        let all = at(&(0..80).map(|k| 0.1 * k as f64).collect::<Vec<_>>());
        let drawn = stamps(&predictions_to_draw(&all));
        assert_eq!(drawn.len(), PREDICTIONS_SHOWN);
        assert_eq!(drawn[0], 0.0);
        assert!((drawn[PREDICTIONS_SHOWN - 1] - 7.9).abs() < 1e-9, "{drawn:?}");
        assert!(drawn.windows(2).all(|w| w[1] > w[0]), "{drawn:?}");
    }
}
