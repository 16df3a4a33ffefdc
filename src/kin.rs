//! `catchds kin …` and `catchds bench ik` (issue 4). Placeholder until the kinematics land.

/// `catchds kin` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum KinCommand {}

/// `catchds bench ik` arguments.
#[derive(Debug, clap::Args)]
pub struct BenchIkArgs {}

/// Runs a `kin` subcommand.
pub fn run(cmd: KinCommand) -> anyhow::Result<()> {
    match cmd {}
}

/// Runs `bench ik`.
pub fn bench_ik(_args: BenchIkArgs) -> anyhow::Result<()> {
    anyhow::bail!("bench ik is not implemented yet")
}
