//! `catchds`: the one command-line entry point. See `catchds --help` and the README.

mod cli;

use std::io::IsTerminal as _;

use clap::{Parser, Subcommand};

/// Learn catching motions from demonstrations and catch on time (Kim, Gribovskaya &
/// Billard, Humanoids 2010) on the iCub, as Zenoh services.
#[derive(Debug, Parser)]
#[command(name = "catchds", version, about, long_about = None)]
struct Cli {
    /// Log filter (tracing's EnvFilter syntax); also RUST_LOG [default: warn for `demo`,
    /// whose table and files say what happened, info for the rest].
    #[arg(long, global = true, env = "RUST_LOG")]
    log: Option<String>,
    /// The robot: a description file (JSON, `catchds_robot::RobotDescription`; missing
    /// fields take the iCub v2 defaults) [default: the built-in iCub v2, or the table of
    /// `--version` where a command has one]. Physics, controller and gym of one deployment
    /// must be given the same.
    #[arg(long, global = true, value_name = "FILE")]
    robot_description: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: the iCub catching balls in the paper's three scenes, over Zenoh.
    Demo(cli::demo::DemoArgs),
    /// The controller service: Algorithm 1 behind the robot's Zenoh keys.
    Controller(cli::controller::ControllerArgs),
    /// Learn models from data.
    #[command(subcommand)]
    Train(TrainCommand),
    /// Benchmarks, as JSON or tables (the README gives the figures they are held to).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// iCub right-arm kinematics: forward kinematics and IK.
    #[command(subcommand)]
    Kin(cli::kin::KinCommand),
    /// Generate data sets (catching demonstrations, observed ball throws).
    #[command(subcommand)]
    Record(RecordCommand),
    /// Reproduce the paper's experiments.
    #[command(subcommand)]
    Repro(ReproCommand),
    /// The physics service: the Rapier world behind the robot's Zenoh keys.
    Physics(cli::physics::PhysicsArgs),
    /// One simulated episode in-process, written as a CSV trace (for determinism checks).
    Sim(cli::physics::SimArgs),
    /// A Zenoh router for deployments across machines.
    Router(cli::router::RouterArgs),
    /// List the catchds services alive on the Zenoh network.
    Status(cli::status::StatusArgs),
    /// The gymnasium env server: reset/step/spec queryables per env over Zenoh.
    Gym(cli::gym::GymArgs),
    /// The real iCub: its YARP control board and ball tracker behind the robot's Zenoh keys.
    Yarp(cli::yarp::YarpArgs),
    /// Watch a running system in 3-D: its keys, live, into a Rerun viewer or file (cargo
    /// feature `rerun`).
    View(cli::view::ViewArgs),
}

#[derive(Debug, Subcommand)]
enum TrainCommand {
    /// Learn a dynamical system ξ̇ = f(ξ) from demonstrations (SEDS or plain GMR).
    Ds(cli::train::TrainDsArgs),
    /// Learn the ball's dynamics ẍ = f(ẋ) (Eq. 10) from recorded throws.
    Ball(cli::train::TrainBallArgs),
    /// Learn the surfaces a ball rolls on (plane, edge, rolling dynamics) from recordings.
    Surfaces(cli::train::TrainSurfacesArgs),
}

#[derive(Debug, Subcommand)]
enum RecordCommand {
    /// Human-like catching demonstrations of ξ = [x; o; ρ] (synthetic; see the README).
    Demos(cli::record::RecordDemosArgs),
    /// Ball throws observed in a physics scene, arm at rest (CSV throw,t,x,y,z).
    Throws(cli::record::RecordThrowsArgs),
}

#[derive(Debug, Subcommand)]
enum ReproCommand {
    /// Fig. 3: DS and DMP timed to a target that jumps twice, in space and in time.
    Fig3(cli::repro::Fig3Args),
    /// Arrival-time accuracy over wanted durations 0.3–1.5 s with random target jumps.
    TimingGrid(cli::repro::TimingGridArgs),
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// DS learning on the LASA handwriting set: accuracy and convergence per shape.
    Lasa(cli::bench::learning::LasaArgs),
    /// EM iteration speed and log-likelihood on a CSV of samples.
    Gmm(cli::bench::learning::GmmArgs),
    /// Damped-least-squares IK on random reachable targets.
    Ik(cli::kin::BenchIkArgs),
    /// One timing-controller step on the 7-D SEDS DS (prediction + λ update).
    Timing(cli::bench::timing::BenchTimingArgs),
    /// One DMP integration step (Eq. 7–9): µs per step.
    Dmp(cli::bench::dmp::BenchDmpArgs),
    /// The physics world's 1 ms step on a scene: real-time factor, µs per step.
    Physics(cli::physics::BenchPhysicsArgs),
    /// Ball prediction 0.2/0.4/0.6 s ahead: the learned model against the parabola.
    Ball(cli::bench::ball::BenchBallArgs),
    /// `catchds yarp` on a real YARP test robot: state and command latency, a sustained
    /// 50 Hz stream, the watchdog, yarpdev restarts (run it as `make bench-yarp`).
    Yarp(cli::bench::yarp::BenchYarpArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let default_log = match cli.command {
        Command::Demo(_) => "warn",
        _ => "info",
    };
    let log = cli.log.as_deref().unwrap_or(default_log);
    let (filter, bad_filter) = match tracing_subscriber::EnvFilter::try_new(log) {
        Ok(f) => (f, None),
        Err(e) => (tracing_subscriber::EnvFilter::new(default_log), Some(e)),
    };
    // Colours only for a person at a terminal (https://no-color.org).
    let ansi = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    {
        use tracing_subscriber::Layer as _;
        use tracing_subscriber::layer::SubscriberExt as _;
        use tracing_subscriber::util::SubscriberInitExt as _;
        let lines = tracing_subscriber::fmt::layer()
            .with_ansi(ansi)
            .with_writer(|| catchds::progress::LogWriter)
            .with_filter(filter);
        // The router reads zenoh's access-control decisions (trace events) to log denials.
        let denials = matches!(cli.command, Command::Router(_)).then(|| {
            cli::router::DenialLog.with_filter(
                tracing_subscriber::filter::Targets::new()
                    .with_target(cli::router::ACL_TARGET, tracing::Level::TRACE),
            )
        });
        tracing_subscriber::registry().with(lines).with(denials).init();
    }
    if let Some(e) = bad_filter {
        tracing::warn!("--log {log:?} is not a log filter ({e}); logging at {default_log}");
    }
    // The one robot of this run, built once and passed to every command that needs it.
    let version = match &cli.command {
        Command::Kin(c) => c.version(),
        Command::Bench(BenchCommand::Ik(a)) => a.version(),
        Command::Record(RecordCommand::Demos(a)) => a.version,
        _ => catchds_robot::ArmVersion::V2,
    };
    let uses_robot = matches!(
        &cli.command,
        Command::Demo(_)
            | Command::Controller(_)
            | Command::Kin(_)
            | Command::Physics(_)
            | Command::Sim(_)
            | Command::Gym(_)
            | Command::Yarp(_)
            | Command::Record(_)
            | Command::Bench(
                BenchCommand::Ik(_)
                    | BenchCommand::Physics(_)
                    | BenchCommand::Ball(_)
                    | BenchCommand::Yarp(_)
            )
    );
    let robot = if uses_robot {
        match cli::robot(cli.robot_description.as_deref(), version) {
            Ok(robot) => robot,
            Err(e) => {
                eprintln!("error: {}", report(&e));
                return std::process::ExitCode::FAILURE;
            }
        }
    } else {
        if cli.robot_description.is_some() {
            tracing::warn!("--robot-description is not used by this command");
        }
        catchds_robot::Robot::default()
    };
    let robot = &robot;
    let result = match cli.command {
        Command::Train(TrainCommand::Ds(a)) => cli::train::train_ds(a),
        Command::Bench(BenchCommand::Lasa(a)) => cli::bench::learning::lasa(a),
        Command::Bench(BenchCommand::Gmm(a)) => cli::bench::learning::gmm(a),
        Command::Bench(BenchCommand::Ik(a)) => cli::kin::bench_ik(a, robot),
        Command::Bench(BenchCommand::Timing(a)) => cli::bench::timing::run_bench_timing(a),
        Command::Bench(BenchCommand::Dmp(a)) => cli::bench::dmp::bench_dmp(a),
        Command::Kin(c) => cli::kin::run(c, robot),
        Command::Record(RecordCommand::Demos(a)) => cli::record::record_demos(a, robot),
        Command::Repro(ReproCommand::Fig3(a)) => cli::repro::run_fig3(a),
        Command::Repro(ReproCommand::TimingGrid(a)) => cli::repro::run_timing_grid(a),
        Command::Bench(BenchCommand::Physics(a)) => cli::physics::bench_physics(a, robot),
        Command::Physics(a) => cli::physics::physics(a, robot),
        Command::Demo(a) => cli::demo::run(a, robot),
        Command::Controller(a) => cli::controller::run(a, robot),
        Command::Train(TrainCommand::Ball(a)) => cli::train::train_ball(a),
        Command::Train(TrainCommand::Surfaces(a)) => cli::train::train_surfaces(a),
        Command::Record(RecordCommand::Throws(a)) => cli::record::record_throws(a, robot),
        Command::Bench(BenchCommand::Ball(a)) => cli::bench::ball::bench_ball(a, robot),
        Command::Bench(BenchCommand::Yarp(a)) => cli::bench::yarp::bench_yarp(a, robot),
        Command::Sim(a) => cli::physics::sim(a, robot),
        Command::Router(a) => cli::router::router(a),
        Command::Status(a) => cli::status::status(a),
        Command::Gym(a) => cli::gym::gym(a, robot),
        Command::Yarp(a) => cli::yarp::yarp(a, robot),
        Command::View(a) => cli::view::view(a, robot),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message
/// before it already quotes (many errors print their source, and `{:#}` would repeat it).
fn report(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod report_tests {
    use super::report;

    #[test]
    fn a_cause_the_message_already_quotes_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(io)
            .context("cannot read a.csv: no such file")
            .context("reading a.csv");
        assert_eq!(report(&e), "reading a.csv: cannot read a.csv: no such file");
        let e = anyhow::anyhow!("disk full").context("writing b.json");
        assert_eq!(report(&e), "writing b.json: disk full");
    }
}
