//! `catchds train ds|ball|surfaces`: learn a DS from a demonstration CSV, the ball's
//! dynamics (Eq. 10) or the surfaces it rolls on from recorded throws, and write the model
//! file.

use std::path::PathBuf;

use anyhow::Context as _;
use catchds_controller::learning::Demos;
use catchds_controller::learning::Method;
use catchds_controller::learning::{Components, SedsParams, fit};
use catchds_controller::model::save_ds;
use catchds_controller::object::{BallModel, BallModelConfig, SurfaceConfig, Surfaces, Throws};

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
    catchds::outputs::file("--out", &args.out)?;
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
        #[derive(serde::Serialize)]
        struct TrainOut<'a> {
            method: catchds_controller::learning::Method,
            dim: usize,
            #[serde(flatten)]
            report: &'a catchds_controller::learning::TrainReport,
            certified_stable: bool,
            max_sym_eigenvalue: &'a [f64],
            out: &'a std::path::Path,
        }
        let out = TrainOut {
            method: ds.method,
            dim: ds.dim(),
            report: &report,
            certified_stable: certified,
            max_sym_eigenvalue: &cert.max_sym_eigenvalue,
            out: &args.out,
        };
        println!("{}", catchds::outputs::json(&out)?);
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
/// `catchds train ball`.
#[derive(Debug, clap::Args)]
pub struct TrainBallArgs {
    /// Throws CSV `throw,t,x,y,z` (from `catchds record throws`).
    #[arg(long, value_name = "FILE")]
    throws: PathBuf,
    /// Number of Gaussian components; leave it out to choose it by BIC (K ≤ 5).
    #[arg(long, value_parser = components)]
    k: Option<usize>,
    /// Seed of the EM initialisation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Model file to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// `train ball --k`: a positive number of components (none given: BIC).
fn components(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(k) if k > 0 => Ok(k),
        _ => Err(format!(
            "{s:?}: give a positive number, or leave --k out to choose K by BIC"
        )),
    }
}

/// Runs `catchds train ball`.
pub fn train_ball(args: TrainBallArgs) -> anyhow::Result<()> {
    let throws = Throws::load(&args.throws)?;
    catchds::outputs::file("--out", &args.out)?;
    let cfg = BallModelConfig {
        k: args.k,
        seed: args.seed,
        ..BallModelConfig::default()
    };
    let model = BallModel::fit(&throws, &cfg)?;
    model.save(&args.out)?;
    match model.report() {
        Some(r) => eprintln!(
            "ball model: K = {}{} from {} throws ({} samples), log-likelihood {:.3}/sample → {}",
            r.k,
            if r.k_by_bic { " (BIC)" } else { "" },
            r.throws,
            r.samples,
            r.loglik_per_sample,
            args.out.display()
        ),
        None => eprintln!("ball model: K = {} → {}", model.k(), args.out.display()),
    }
    Ok(())
}

/// Arguments of `catchds train surfaces`.
#[derive(Debug, clap::Args)]
pub struct TrainSurfacesArgs {
    /// Recordings CSV `throw,t,x,y,z` of a scene where the ball rolls (from `catchds record
    /// throws --scenario slope`).
    #[arg(long, value_name = "FILE")]
    throws: PathBuf,
    /// The flight model the rolling is told apart from (from `catchds train ball`).
    #[arg(long, value_name = "FILE")]
    ball: PathBuf,
    /// Surface file to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// Runs `catchds train surfaces`.
pub fn train_surfaces(args: TrainSurfacesArgs) -> anyhow::Result<()> {
    let throws = Throws::load(&args.throws)?;
    let flight = BallModel::load(&args.ball)?;
    catchds::outputs::file("--out", &args.out)?;
    let surfaces = Surfaces::fit(&throws, &flight, &SurfaceConfig::default())
        .with_context(|| format!("learning the surfaces of {}", args.throws.display()))?;
    surfaces.save(&args.out)?;
    eprintln!(
        "{} → {}",
        catchds::models::describe_surfaces(&surfaces),
        args.out.display()
    );
    Ok(())
}
