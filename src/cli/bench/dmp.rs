//! `catchds bench dmp`: the speed of one DMP integration step (Eq. 7–9, the full
//! D-dimensional transformation system with its forcing term), for the DMP's speed figure
//! "DMP step (7 dims, 30 basis functions) ≤ 1 µs" and the movement-primitives peer
//! (`bench/peers/dmp_movement_primitives.py`).
//!
//! The DMP is learned from one synthetic minimum-jerk demonstration (1 s, 1 kHz) with a
//! sideways bump in every dimension, so every weight is used. The step is timed over
//! `--steps` steps at Δt = 2 ms (the timing controller's Δt' = Δt/L), motions restarting every
//! 1.5 natural durations ([`Dmp::repeat_motions`]); the figure is the median over
//! [`REPETITIONS`] runs.

use std::time::Instant;

use anyhow::{Context, bail};
use catchds_controller::learning::Demos;
use catchds_controller::timing::{Dmp, DmpParams, minimum_jerk_demo};
use serde::Serialize;

/// State dimensions compiled in (D is a const generic).
pub const SUPPORTED_DIMS: [usize; 6] = [1, 2, 3, 6, 7, 10];
/// Timed runs; the median is reported.
pub const REPETITIONS: usize = 7;
/// Integration step of the timed runs \[s\].
const DT_S: f64 = 0.002;

/// `catchds bench dmp`.
#[derive(Debug, clap::Args)]
pub struct BenchDmpArgs {
    /// State dimension D (one of 1, 2, 3, 6, 7, 10).
    #[arg(long = "dims", default_value_t = 7)]
    pub dims: usize,
    /// Number M of basis functions of the forcing term.
    #[arg(long = "basis", default_value_t = 30)]
    pub basis: usize,
    /// Steps per timed run.
    #[arg(long, default_value_t = 100_000)]
    pub steps: usize,
    /// Print JSON `{"dims", "basis", "steps", "step_us", "step_us_min", "repetitions",
    /// "dt_s"}` instead of a line of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct BenchDmpOut {
    dims: usize,
    basis: usize,
    steps: usize,
    /// Median over the repetitions of one step \[µs\].
    step_us: f64,
    /// Fastest repetition \[µs\].
    step_us_min: f64,
    repetitions: usize,
    dt_s: f64,
}

/// Runs the benchmark and prints its figure.
pub fn bench_dmp(args: BenchDmpArgs) -> anyhow::Result<()> {
    if args.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let times = match args.dims {
        1 => time_steps::<1>(args.basis, args.steps)?,
        2 => time_steps::<2>(args.basis, args.steps)?,
        3 => time_steps::<3>(args.basis, args.steps)?,
        6 => time_steps::<6>(args.basis, args.steps)?,
        7 => time_steps::<7>(args.basis, args.steps)?,
        10 => time_steps::<10>(args.basis, args.steps)?,
        d => bail!("--dims {d} is not compiled in; choose one of {SUPPORTED_DIMS:?}"),
    };
    let mut sorted = times;
    sorted.sort_by(f64::total_cmp);
    let out = BenchDmpOut {
        dims: args.dims,
        basis: args.basis,
        steps: args.steps,
        step_us: catchds_robot::stats::median(&sorted),
        step_us_min: sorted[0],
        repetitions: sorted.len(),
        dt_s: DT_S,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "bench dmp: {} dims × {} basis functions: {:.3} µs per step (median of {}, min {:.3}) over {} steps",
            out.dims, out.basis, out.step_us, out.repetitions, out.step_us_min, out.steps
        );
    }
    Ok(())
}

/// Learns a `D`-dimensional DMP with `basis` functions and times `steps` steps,
/// [`REPETITIONS`] times; returns µs per step of each run.
fn time_steps<const D: usize>(basis: usize, steps: usize) -> anyhow::Result<[f64; REPETITIONS]> {
    let x0: Vec<f64> = (0..D).map(|j| 0.1 * j as f64).collect();
    let goal: Vec<f64> = (0..D).map(|j| 0.3 + 0.05 * j as f64).collect();
    let mut demo = minimum_jerk_demo(&x0, &goal, 1.0, 1001);
    for (i, &t) in demo.t.iter().enumerate() {
        for j in 0..D {
            demo.x.values[i * D + j] += 0.05 * (j as f64 + 1.0) * (std::f64::consts::PI * t).sin().powi(2);
        }
    }
    let demos = Demos {
        columns: (0..D).map(|j| format!("q{j}")).collect(),
        demos: vec![demo],
    };
    let dmp: Dmp<D> = DmpParams::default()
        .basis(basis)
        .fit(&demos)
        .context("learning the benchmark DMP")?;
    let (start, goal) = (dmp.learned_start(), dmp.learned_goal());
    // Warm-up: caches, branch predictors, CPU frequency.
    std::hint::black_box(dmp.repeat_motions(start, &goal, 1.0, DT_S, steps.min(20_000)));
    let mut out = [0.0; REPETITIONS];
    for o in &mut out {
        let dmp = std::hint::black_box(&dmp);
        let t0 = Instant::now();
        let s = dmp.repeat_motions(std::hint::black_box(start), &goal, 1.0, DT_S, steps);
        let el = t0.elapsed();
        std::hint::black_box(s);
        *o = el.as_secs_f64() * 1e6 / steps as f64;
    }
    Ok(out)
}
