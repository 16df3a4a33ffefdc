//! `catchds record demos`: the synthetic human-like catching demonstrations
//! (`catchds_controller::learning`).

use std::path::PathBuf;

use anyhow::Context as _;
use catchds_controller::learning;
use catchds_robot::ArmVersion;
use catchds_robot::kinematics::ArmKinematics;

/// Arguments of `catchds record demos`.
#[derive(Debug, clap::Args)]
pub struct RecordDemosArgs {
    /// Number of demonstrations (the paper recorded 40).
    #[arg(long, default_value_t = 40)]
    count: usize,
    /// Seed: the same seed gives the same file, byte for byte.
    #[arg(long, default_value_t = 2010)]
    seed: u64,
    /// iCub arm version of the kinematics used to place the catch points: v1, v2 or v3.
    #[arg(long, default_value = "v2")]
    version: ArmVersion,
    /// CSV to write (`demo,t,x,y,z,ox,oy,oz,rho`).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// Runs `catchds record demos`.
pub fn record_demos(args: RecordDemosArgs) -> anyhow::Result<()> {
    let kin = ArmKinematics::icub(args.version);
    let d = learning::generate(args.count, args.seed, &kin)?;
    if let Some(dir) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&args.out, d.to_csv()).with_context(|| format!("writing {}", args.out.display()))?;
    let durations: Vec<f64> = d.demos.iter().map(|m| m.duration()).collect();
    let (lo, hi) = durations
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    println!(
        "wrote {} synthetic catching demonstrations (seed {}, durations {:.2}–{:.2} s) to {}",
        d.demos.len(),
        args.seed,
        lo,
        hi,
        args.out.display()
    );
    Ok(())
}
