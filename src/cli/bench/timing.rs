//! `catchds bench timing`: the cost of one timing-controller step (prediction of T̂ plus
//! the λ update) on the 7-D SEDS DS trained from the catching demonstrations.

use std::path::PathBuf;

use anyhow::bail;
use catchds_controller::timing::{TimingController, TimingParams};
use catchds_robot::stats::quantile;
use serde::Serialize;

use crate::cli::repro::{DEFAULT_DEMOS, Xi, train};

/// Arguments of `catchds bench timing`.
#[derive(Debug, clap::Args)]
pub struct BenchTimingArgs {
    /// Catching demonstrations.
    #[arg(long, value_name = "FILE", default_value = DEFAULT_DEMOS)]
    demos: PathBuf,
    /// Timed controller steps.
    #[arg(long, default_value_t = 3000)]
    ticks: usize,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// `bench timing --json`.
#[derive(Serialize)]
struct BenchTimingReport {
    tick_us_median: f64,
    tick_us_p99: f64,
    /// The longest horizon T̂ integrated \[s\].
    horizon_s: f64,
    horizon_s_median: f64,
    evaluations_mean: f64,
    sub_dt_s: f64,
}

/// Runs `catchds bench timing`: one controller step — T̂ by forward integration of the 7-D
/// SEDS DS at Δt' = 2 ms until ‖ξ − ξᵍ‖ < ε, plus the λ update — from each demonstration's
/// start toward its catch point (the longest horizons of a motion), timed one by one.
pub fn run_bench_timing(args: BenchTimingArgs) -> anyhow::Result<()> {
    if args.ticks == 0 {
        bail!("--ticks must be at least 1");
    }
    let models = train(&args.demos, 6, 0)?;
    let params = TimingParams::default();
    let ctl0 = TimingController::new(params)?;
    let mut times = Vec::with_capacity(args.ticks);
    let mut horizons = Vec::with_capacity(args.ticks);
    let mut evals = Vec::with_capacity(args.ticks);
    let n = models.demos.demos.len();
    for i in 0..args.ticks {
        let demo = &models.demos.demos[i % n];
        let start = Xi::from_column_slice(demo.x.row(0));
        let goal = Xi::from_column_slice(demo.x.row(demo.len() - 1));
        let mut ctl = ctl0.clone();
        let t0 = std::time::Instant::now();
        let tick = ctl.update(&models.ds, &start, &goal, 0.0, 1.0)?;
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        horizons.push(tick.predicted_s);
        evals.push(tick.evaluations as f64);
    }
    times.sort_by(f64::total_cmp);
    horizons.sort_by(f64::total_cmp);
    let out = BenchTimingReport {
        tick_us_median: quantile(&times, 0.5),
        tick_us_p99: quantile(&times, 0.99),
        horizon_s: quantile(&horizons, 1.0),
        horizon_s_median: quantile(&horizons, 0.5),
        evaluations_mean: evals.iter().sum::<f64>() / evals.len().max(1) as f64,
        sub_dt_s: params.sub_dt(),
    };
    if args.json {
        println!("{}", catchds::outputs::json(&out)?);
    } else {
        println!(
            "timing tick: median {:.1} µs, p99 {:.1} µs, horizons up to {:.2} s (Δt' = {} ms)",
            quantile(&times, 0.5),
            quantile(&times, 0.99),
            quantile(&horizons, 1.0),
            params.sub_dt() * 1e3
        );
    }
    Ok(())
}
