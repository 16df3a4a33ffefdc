//! `catchds`: the one command-line entry point. See `catchds --help` and the README.

mod bench;
mod bench_dmp;
mod kin;
mod net;
mod plot;
mod record;
mod repro;
mod train;

use clap::{Parser, Subcommand};

/// Learn catching motions from demonstrations and catch on time (Kim, Gribovskaya &
/// Billard, Humanoids 2010) on the iCub, as Zenoh services.
#[derive(Debug, Parser)]
#[command(name = "catchds", version, about, long_about = None)]
struct Cli {
    /// Log filter (tracing's EnvFilter syntax); also RUST_LOG.
    #[arg(long, global = true, default_value = "info", env = "RUST_LOG")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Learn models from data.
    #[command(subcommand)]
    Train(TrainCommand),
    /// Benchmarks, with the figures of the issues, as JSON or tables.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// iCub right-arm kinematics: forward kinematics and IK.
    #[command(subcommand)]
    Kin(kin::KinCommand),
    /// Generate data sets (synthetic catching demonstrations).
    #[command(subcommand)]
    Record(RecordCommand),
    /// Reproduce the paper's experiments.
    #[command(subcommand)]
    Repro(ReproCommand),
    /// List the catchds services alive on the Zenoh network.
    Status(net::StatusArgs),
}

#[derive(Debug, Subcommand)]
enum TrainCommand {
    /// Learn a dynamical system ξ̇ = f(ξ) from demonstrations (SEDS or plain GMR).
    Ds(train::TrainDsArgs),
}

#[derive(Debug, Subcommand)]
enum RecordCommand {
    /// Human-like catching demonstrations of ξ = [x; o; ρ] (synthetic; see the README).
    Demos(record::RecordDemosArgs),
}

#[derive(Debug, Subcommand)]
enum ReproCommand {
    /// Fig. 3: DS and DMP timed to a target that jumps twice, in space and in time.
    Fig3(repro::Fig3Args),
    /// Arrival-time accuracy over wanted durations 0.3–1.5 s with random target jumps.
    TimingGrid(repro::TimingGridArgs),
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// DS learning on the LASA handwriting set: accuracy and convergence per shape.
    Lasa(bench::LasaArgs),
    /// EM iteration speed and log-likelihood on a CSV of samples.
    Gmm(bench::GmmArgs),
    /// Damped-least-squares IK on random reachable targets.
    Ik(kin::BenchIkArgs),
    /// One timing-controller step on the 7-D SEDS DS (prediction + λ update).
    Timing(repro::BenchTimingArgs),
    /// One DMP integration step (Eq. 7–9): µs per step.
    Dmp(bench_dmp::BenchDmpArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_new(&cli.log)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Train(TrainCommand::Ds(a)) => train::train_ds(a),
        Command::Bench(BenchCommand::Lasa(a)) => bench::lasa(a),
        Command::Bench(BenchCommand::Gmm(a)) => bench::gmm(a),
        Command::Bench(BenchCommand::Ik(a)) => kin::bench_ik(a),
        Command::Bench(BenchCommand::Timing(a)) => repro::run_bench_timing(a),
        Command::Bench(BenchCommand::Dmp(a)) => bench_dmp::bench_dmp(a),
        Command::Kin(c) => kin::run(c),
        Command::Record(RecordCommand::Demos(a)) => record::record_demos(a),
        Command::Repro(ReproCommand::Fig3(a)) => repro::run_fig3(a),
        Command::Repro(ReproCommand::TimingGrid(a)) => repro::run_timing_grid(a),
        Command::Status(a) => net::status(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
