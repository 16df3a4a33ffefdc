//! `catchds bench lasa` and `catchds bench gmm`: the DS learner's accuracy and speed figures.
//!
//! `bench lasa` trains on all 7 demonstrations of each shape, all 1000 samples each (no
//! subsampling), and reports the metrics of `catchds_controller::learning::lasa_scores`
//! (vrmse, demo_converged, grid_converged, dtwd, sea) and `fit_s`, the wall time of
//! learning.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, bail};
use catchds_controller::learning::GmmParams;
use catchds_controller::learning::Method;
use catchds_controller::learning::lasa_scores;
use catchds_controller::learning::{Components, SedsParams, fit};
use catchds_controller::learning::{Demos, Table};
use serde::Serialize;

/// Arguments of `catchds bench lasa`.
#[derive(Debug, clap::Args)]
pub struct LasaArgs {
    /// Directory of LASA CSVs written by `scripts/lasa_export.py` (`make lasa`).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Comma-separated shape names (default: every CSV in DIR).
    #[arg(long, value_delimiter = ',')]
    shapes: Vec<String>,
    /// `seds` or `gmr`.
    #[arg(long, default_value = "seds")]
    method: Method,
    /// Number of components.
    #[arg(long, default_value_t = 6)]
    k: usize,
    /// Seed of the EM initialisation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Slowest contraction rate ε [1/s] (SEDS; default 0.5 / mean demo duration).
    #[arg(long)]
    min_rate: Option<f64>,
    /// Rounds of gating refinement (SEDS only; 0 keeps the EM gating).
    #[arg(long, default_value_t = 40)]
    refine_rounds: usize,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Metrics of one shape.
#[derive(Debug, Clone, Serialize)]
pub struct ShapeResult {
    shape: String,
    #[serde(flatten)]
    figures: Figures,
}

/// The figures of one shape, or their means over the shapes.
#[derive(Debug, Clone, Serialize)]
struct Figures {
    vrmse: f64,
    demo_converged: f64,
    grid_converged: f64,
    dtwd: f64,
    sea: f64,
    fit_s: f64,
}

fn list_shapes(dir: &Path) -> anyhow::Result<Vec<String>> {
    let mut shapes: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| {
            format!(
                "reading {} (run `make lasa` to export the data set)",
                dir.display()
            )
        })?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let p = e.path();
            (p.extension()? == "csv").then(|| p.file_stem()?.to_str().map(str::to_string))?
        })
        .collect();
    shapes.sort();
    if shapes.is_empty() {
        bail!(
            "no .csv files in {} (run `make lasa` to export the data set)",
            dir.display()
        );
    }
    Ok(shapes)
}

fn progress(n: usize, show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let pb = catchds::progress::show(indicatif::ProgressBar::new(n as u64));
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix("lasa");
    pb
}

fn mean_of(results: &[ShapeResult], f: impl Fn(&ShapeResult) -> f64) -> f64 {
    results.iter().map(f).sum::<f64>() / results.len().max(1) as f64
}

/// Runs `catchds bench lasa`.
pub fn lasa(args: LasaArgs) -> anyhow::Result<()> {
    let available = list_shapes(&args.data)?;
    let shapes = if args.shapes.is_empty() {
        available.clone()
    } else {
        for s in &args.shapes {
            if !available.contains(s) {
                bail!(
                    "unknown shape {s:?}; {} has: {}",
                    args.data.display(),
                    available.join(", ")
                );
            }
        }
        args.shapes.clone()
    };
    let pb = progress(shapes.len(), !args.json);
    let mut results = Vec::with_capacity(shapes.len());
    for shape in &shapes {
        pb.set_message(shape.clone());
        let demos = Demos::read_csv(&args.data.join(format!("{shape}.csv")))?;
        let params = SedsParams {
            components: Components::Fixed(args.k),
            method: args.method,
            seed: args.seed,
            min_rate: args.min_rate,
            refine_iters: args.refine_rounds,
            ..SedsParams::default()
        };
        let t0 = Instant::now();
        let (ds, _) = fit(&demos, &params).with_context(|| format!("learning {shape}"))?;
        let fit_s = t0.elapsed().as_secs_f64();
        let sc = lasa_scores(&ds, &demos);
        results.push(ShapeResult {
            shape: shape.clone(),
            figures: Figures {
                vrmse: sc.vrmse,
                demo_converged: sc.demo_converged,
                grid_converged: sc.grid_converged,
                dtwd: sc.dtwd,
                sea: sc.sea,
                fit_s,
            },
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    let mean = Figures {
        vrmse: mean_of(&results, |r| r.figures.vrmse),
        demo_converged: mean_of(&results, |r| r.figures.demo_converged),
        grid_converged: mean_of(&results, |r| r.figures.grid_converged),
        dtwd: mean_of(&results, |r| r.figures.dtwd),
        sea: mean_of(&results, |r| r.figures.sea),
        fit_s: mean_of(&results, |r| r.figures.fit_s),
    };
    if args.json {
        #[derive(Serialize)]
        struct LasaReport<'a, M: Serialize, R: Serialize> {
            method: M,
            k: usize,
            shapes: &'a [R],
            mean: &'a Figures,
        }
        let out = LasaReport {
            method: &args.method,
            k: args.k,
            shapes: &results,
            mean: &mean,
        };
        println!("{}", catchds::outputs::json(&out)?);
    } else {
        println!(
            "{:<18} {:>9} {:>6} {:>6} {:>8} {:>10} {:>6}",
            "shape", "vrmse", "demo", "grid", "dtwd", "sea", "fit_s"
        );
        for r in &results {
            println!(
                "{:<18} {:>9.3} {:>6.2} {:>6.2} {:>8.3} {:>10.1} {:>6.2}",
                r.shape,
                r.figures.vrmse,
                r.figures.demo_converged,
                r.figures.grid_converged,
                r.figures.dtwd,
                r.figures.sea,
                r.figures.fit_s
            );
        }
        println!(
            "{:<18} {:>9.3} {:>6.3} {:>6.3} {:>8.3} {:>10.1} {:>6.2}",
            "mean", mean.vrmse, mean.demo_converged, mean.grid_converged, mean.dtwd, mean.sea, mean.fit_s,
        );
        println!(
            "method {}, K = {}; vrmse mm/s, dtwd mm, sea mm²",
            args.method, args.k
        );
    }
    Ok(())
}

/// Arguments of `catchds bench gmm`.
#[derive(Debug, clap::Args)]
pub struct GmmArgs {
    /// CSV with a header row; every column is a feature.
    #[arg(long, value_name = "FILE")]
    data: PathBuf,
    /// Number of components.
    #[arg(long)]
    k: usize,
    /// EM iterations to run after initialisation (exactly; no early stop).
    #[arg(long, default_value_t = 100)]
    iters: usize,
    /// Seed of the initialisation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads of the EM pass (results do not depend on it).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Runs `catchds bench gmm`.
pub fn gmm(args: GmmArgs) -> anyhow::Result<()> {
    if args.iters == 0 {
        bail!("--iters must be at least 1");
    }
    let data = Table::read_csv(&args.data)?;
    let params = GmmParams::new(args.k)
        .seed(args.seed)
        .threads(args.threads)
        .tol(0.0);
    let mut em = params.initialize(&data)?;
    let t0 = Instant::now();
    for _ in 0..args.iters {
        em.step(&data)?;
    }
    let em_s = t0.elapsed().as_secs_f64();
    let g = em.into_gmm(&data);
    #[derive(Serialize)]
    struct EmReport {
        n: usize,
        d: usize,
        k: usize,
        iters: usize,
        threads: usize,
        em_iter_us: f64,
        loglik_per_sample: f64,
    }
    let out = EmReport {
        n: data.n(),
        d: data.d,
        k: args.k,
        iters: args.iters,
        threads: args.threads,
        em_iter_us: em_s / args.iters as f64 * 1e6,
        loglik_per_sample: g.report.loglik_per_sample,
    };
    if args.json {
        println!("{}", catchds::outputs::json(&out)?);
    } else {
        println!(
            "EM on {} × {} samples, K = {}: {:.1} µs per iteration over {} iterations, log-likelihood per sample {:.6}",
            data.n(),
            data.d,
            args.k,
            em_s / args.iters as f64 * 1e6,
            args.iters,
            g.report.loglik_per_sample
        );
    }
    Ok(())
}
