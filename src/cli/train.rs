//! `catchds train ds`: learn a DS from a demonstration CSV and write its model file.

use std::path::PathBuf;

use anyhow::Context as _;
use catchds_controller::learning::Demos;
use catchds_controller::learning::Method;
use catchds_controller::learning::{Components, SedsParams, fit};
use catchds_controller::model::save_ds;

/// Arguments of `catchds train ds`.
#[derive(Debug, clap::Args)]
pub struct TrainDsArgs {
    /// Demonstration CSV: `demo,t,<state columns…>` (any dimension).
    #[arg(long, value_name = "FILE")]
    demos: PathBuf,
    /// `seds` (certified stable) or `gmr` (unconstrained).
    #[arg(long, default_value = "seds")]
    method: Method,
    /// Number of Gaussian components, or `auto` (BIC up to 10).
    #[arg(long, default_value = "6")]
    k: Components,
    /// Seed of the EM initialisation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Slowest contraction rate ε [1/s] (SEDS only; default 0.5 / mean demo duration).
    #[arg(long, allow_negative_numbers = true)]
    min_rate: Option<f64>,
    /// Rounds of gating refinement (SEDS only; 0 keeps the EM gating).
    #[arg(long, default_value_t = 40)]
    refine_rounds: usize,
    /// Fit every N-th sample of each demonstration.
    #[arg(long, default_value_t = 1)]
    subsample: usize,
    /// Model file to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Print the training report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Runs `catchds train ds`.
pub fn train_ds(args: TrainDsArgs) -> anyhow::Result<()> {
    let demos = Demos::read_csv(&args.demos)?;
    crate::outputs::file("--out", &args.out)?;
    tracing::info!(
        demos = demos.demos.len(),
        dim = demos.dim(),
        file = %args.demos.display(),
        "loaded demonstrations"
    );
    let params = SedsParams {
        components: args.k,
        method: args.method,
        seed: args.seed,
        min_rate: args.min_rate,
        refine_iters: args.refine_rounds,
        subsample: args.subsample,
        ..SedsParams::default()
    };
    let (ds, report) =
        fit(&demos, &params).with_context(|| format!("learning from {}", args.demos.display()))?;
    let cert = ds.certificate();
    let certified = ds.stability_certificate(0.0).is_ok();
    save_ds(&ds, Some(report.clone()), &args.out)?;
    if args.json {
        let out = serde_json::json!({
            "method": ds.method,
            "k": report.k,
            "dim": ds.dim(),
            "samples": report.samples,
            "vrmse": report.vrmse,
            "iterations": report.iterations,
            "min_rate": report.min_rate,
            "fit_s": report.fit_s,
            "certified_stable": certified,
            "max_sym_eigenvalue": cert.max_sym_eigenvalue,
            "out": args.out,
        });
        println!("{out}");
    } else {
        println!(
            "{} DS, K = {}, {}-D, {} samples: velocity RMSE {:.4} (data units/s), fit {:.2} s, {}",
            ds.method,
            report.k,
            ds.dim(),
            report.samples,
            report.vrmse,
            report.fit_s,
            if certified {
                "certified globally asymptotically stable"
            } else {
                "NOT certified stable (unconstrained GMR)"
            }
        );
        println!("wrote {}", args.out.display());
    }
    Ok(())
}
