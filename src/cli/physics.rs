//! `catchds physics` (the physics service), `catchds sim` (one episode to a CSV trace) and
//! `catchds bench physics`.

use catchds_robot::Robot;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use catchds_physics::scenario::Scenario;
use catchds_physics::service::{Clock, ServiceConfig};
use catchds_physics::sim::Sim;
use catchds_robot::BOARD_DOF;
use catchds_schemas::keys::RobotName;

use catchds::net::shutdown_signal;
use catchds::scenes::load as load_scenario;

use super::ZenohArgs;

/// The physics service's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockArg {
    /// One 20 ms control period per 20 ms of wall time.
    Realtime,
    /// Advance only when a `sim/step` query asks (gym bridge, demo, tests).
    Lockstep,
}

/// `catchds physics`: the Rapier world as a Zenoh service.
#[derive(Debug, clap::Args)]
pub struct PhysicsArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// The `{robot}` key segment (`icubSim` for simulation).
    #[arg(long, default_value = "icubSim")]
    robot: String,
    /// Simulation clock: the wall clock, or one period per query.
    #[arg(long, value_enum, default_value_t = ClockArg::Realtime)]
    clock: ClockArg,
    /// Scenario: a built-in name (throw, slope, wire) or a TOML file.
    #[arg(long, default_value = "throw")]
    scenario: String,
    /// More scenario files a reset may name (repeatable).
    #[arg(long = "extra-scenario", value_name = "FILE")]
    extra: Vec<PathBuf>,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Realtime clock: start the next episode this many seconds after one ends; a negative
    /// value waits for a reset instead.
    #[arg(
        long,
        default_value_t = 1.0,
        value_name = "SECONDS",
        allow_negative_numbers = true
    )]
    auto_reset: f64,
}

/// Runs `catchds physics`.
pub fn physics(args: PhysicsArgs, arm: &Robot) -> anyhow::Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    let extra = args
        .extra
        .iter()
        .map(|p| Scenario::load(p).with_context(|| format!("loading scenario file {}", p.display())))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut cfg = ServiceConfig::new(arm.clone(), scenario);
    cfg.robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    cfg.clock = match args.clock {
        ClockArg::Realtime => Clock::Realtime,
        ClockArg::Lockstep => Clock::Lockstep,
    };
    cfg.extra_scenarios = extra;
    cfg.seed = args.seed;
    if !(args.auto_reset.is_finite() && args.auto_reset <= catchds_physics::service::MAX_WAIT_S) {
        anyhow::bail!(
            "--auto-reset {}: give seconds (at most {:e}), or a negative value to wait for a reset",
            args.auto_reset,
            catchds_physics::service::MAX_WAIT_S
        );
    }
    cfg.auto_reset_s = (args.auto_reset >= 0.0).then_some(args.auto_reset);
    catchds::net::runtime()?.block_on(async move {
        let session = args.zenoh.open().await?;
        let stats = catchds_physics::service::run(&session, cfg, shutdown_signal()).await?;
        eprintln!(
            "physics: {} periods, {} episodes, {} commands accepted, {} refused, {} watchdog holds, {} faults",
            stats.periods,
            stats.episodes,
            stats.commands_accepted,
            stats.commands_refused,
            stats.watchdog_trips,
            stats.faults
        );
        session.close().await.map_err(catchds::net::zenoh_error)?;
        Ok(())
    })
}

/// `catchds sim`: one episode in-process, written as a CSV trace.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Scenario: a built-in name (throw, slope, wire) or a TOML file.
    #[arg(long, default_value = "throw")]
    scenario: String,
    /// Seed of the episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Simulated duration, in seconds (at most an hour).
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    duration: f64,
    /// Hold the start posture (the default when no command file is given).
    #[arg(long, conflicts_with = "command_file")]
    hold: bool,
    /// Commands: CSV `t,q0,…,q15` (seconds, radians, board order, rows by time); at each
    /// 20 ms period the last row with t ≤ the period's start is in force.
    #[arg(long, value_name = "FILE")]
    command_file: Option<PathBuf>,
    /// Where to write the trace (one row per 20 ms period, floats printed exactly).
    #[arg(long, value_name = "FILE", required_unless_present = "record")]
    trace: Option<PathBuf>,
    /// Also record the episode in 3-D for Rerun (`rerun FILE.rrd` opens it; cargo feature
    /// `rerun`): the arm, the ball and the scene every 20 ms period.
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
}

fn read_commands(path: &Path) -> anyhow::Result<Vec<(f64, [f64; BOARD_DOF])>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    // `#` lines are comments, whatever they hold (a quote in one must not open a field):
    // blanked before the rows are split, so the line numbers stay the file's.
    let text: String = text
        .lines()
        .map(|l| if l.trim_start().starts_with('#') { "" } else { l })
        .collect::<Vec<_>>()
        .join("\n");
    let mut rows = Vec::new();
    for (k, row) in catchds_controller::learning::csv_rows(&text).enumerate() {
        let (line, rec) = row.map_err(|(line, why)| anyhow::anyhow!("{}:{line}: {why}", path.display()))?;
        let first = rec.get(0).unwrap_or_default();
        if k == 0 && line == 1 && first.starts_with('t') {
            continue;
        }
        let n = line - 1;
        let values: Vec<&str> = rec.iter().collect();
        if values.len() != 1 + BOARD_DOF {
            bail!(
                "{}:{}: {} columns; a command row is t and 16 joint targets (17 columns)",
                path.display(),
                n + 1,
                values.len()
            );
        }
        let mut v = [0.0; 1 + BOARD_DOF];
        for (i, s) in values.iter().enumerate() {
            v[i] = s
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .with_context(|| {
                    format!(
                        "{}:{}: column {}: {s:?} is not a finite number",
                        path.display(),
                        n + 1,
                        i + 1
                    )
                })?;
        }
        if let Some((t_prev, _)) = rows.last()
            && v[0] < *t_prev
        {
            bail!("{}:{}: rows must be ordered by t", path.display(), n + 1);
        }
        let mut q = [0.0; BOARD_DOF];
        q.copy_from_slice(&v[1..]);
        rows.push((v[0], q));
    }
    Ok(rows)
}

/// The longest `sim --duration` and `bench physics --seconds` [s]: an hour of simulated
/// time, whose trace (about 600 bytes per control period) is about 100 MB.
const MAX_SIMULATED_S: f64 = 3600.0;

/// Checks a simulated duration given as `flag`: positive, finite, at most [`MAX_SIMULATED_S`].
fn simulated_seconds(flag: &str, s: f64) -> anyhow::Result<()> {
    if !(s.is_finite() && s > 0.0 && s <= MAX_SIMULATED_S) {
        bail!("{flag} {s}: give a positive number of seconds, at most {MAX_SIMULATED_S}");
    }
    Ok(())
}

/// Runs `catchds sim`.
pub fn sim(args: SimArgs, arm: &Robot) -> anyhow::Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    simulated_seconds("--duration", args.duration)?;
    let commands = match &args.command_file {
        Some(p) => read_commands(p)?,
        None => Vec::new(),
    };
    if let Some(trace) = &args.trace {
        catchds::outputs::file("--trace", trace)?;
    }
    let mut sim = Sim::new(arm, &scenario, args.seed)?;
    let mut recording = match &args.record {
        Some(path) => Some(SimRecording::new(path, arm, &sim)?),
        None => None,
    };
    let mut command = sim.hold_command();
    let periods = (args.duration / catchds_physics::CONTROL_DT_S).round() as usize;
    let mut out = String::with_capacity(periods * 600);
    out.push_str(&sim.trace_header());
    out.push('\n');
    sim.write_trace_row(&mut out);
    out.push('\n');
    if let Some(r) = &mut recording {
        r.period(&sim)?;
    }
    let mut next = 0;
    for _ in 0..periods {
        while next < commands.len() && commands[next].0 <= sim.time_s() + 1e-9 {
            command = commands[next].1;
            next += 1;
        }
        sim.step_control(&command)?;
        sim.write_trace_row(&mut out);
        out.push('\n');
        if let Some(r) = &mut recording {
            r.period(&sim)?;
        }
    }
    if let Some(trace) = &args.trace {
        let mut file =
            std::fs::File::create(trace).with_context(|| format!("creating {}", trace.display()))?;
        file.write_all(out.as_bytes())?;
    }
    if let Some(r) = recording {
        r.finish(&sim)?;
    }
    let outcome = sim.outcome().map_or_else(
        || "episode still running".to_string(),
        |e| format!("{:?} at {:.3} s: {}", e.outcome, e.time_s, e.reason),
    );
    eprintln!(
        "sim {} seed {}: {} periods → {} ({outcome})",
        scenario.name,
        args.seed,
        periods,
        [args.trace.as_ref(), args.record.as_ref()]
            .into_iter()
            .flatten()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" and ")
    );
    Ok(())
}

/// `sim --record`: the episode, every control period, into a Rerun recording.
#[cfg(feature = "rerun")]
struct SimRecording {
    recorder: catchds::viz::Recorder,
    path: PathBuf,
}

#[cfg(feature = "rerun")]
impl SimRecording {
    fn new(path: &Path, arm: &Robot, sim: &Sim) -> anyhow::Result<Self> {
        use catchds::viz::{Recorder, Sink};
        catchds::outputs::file("--record", path)?;
        let rec = catchds::viz::open(&Sink::File(path.to_path_buf()), false)?;
        let world = sim.world();
        let parts = world.parts();
        let mut recorder = Recorder::new(rec, arm, &parts, world.config().ball.radius_m)?;
        let root = format!("sim/{}/seed_{}", sim.scenario().name, sim.seed());
        recorder.begin_trial(&root, &parts, &[])?;
        Ok(Self {
            recorder,
            path: path.to_path_buf(),
        })
    }

    /// The state at the end of a period: the true ball, the wire's anchor, the joints.
    fn period(&mut self, sim: &Sim) -> anyhow::Result<()> {
        let t = sim.time_s();
        // The ball first, as the physics service publishes: the state's hand-to-ball
        // distance is to the ball of its instant.
        let b = sim.true_ball().position_m;
        self.recorder.ball(t, &[b.x, b.y, b.z])?;
        if let Some(a) = sim.anchor_position() {
            self.recorder.anchor(t, &[a.x, a.y, a.z])?;
        }
        let js = sim.world().joint_state();
        let state = catchds_schemas::messages::JointState::new(t, js.q_rad, js.qd_rad_s);
        self.recorder.joint_state(&state)?;
        Ok(())
    }

    fn finish(mut self, sim: &Sim) -> anyhow::Result<()> {
        if let Some(end) = sim.outcome() {
            self.recorder.event(&end.to_event(0))?;
        }
        self.recorder.finish()?;
        tracing::info!("recorded {}", self.path.display());
        Ok(())
    }
}

/// `sim --record` without Rerun: refused before the episode runs.
#[cfg(not(feature = "rerun"))]
struct SimRecording;

#[cfg(not(feature = "rerun"))]
impl SimRecording {
    fn new(_path: &Path, _arm: &Robot, _sim: &Sim) -> anyhow::Result<Self> {
        Err(super::rerun_unavailable("sim --record"))
    }

    fn period(&mut self, _sim: &Sim) -> anyhow::Result<()> {
        Ok(())
    }

    fn finish(self, _sim: &Sim) -> anyhow::Result<()> {
        Ok(())
    }
}

/// `catchds bench physics`.
#[derive(Debug, clap::Args)]
pub struct BenchPhysicsArgs {
    /// Scenario: a built-in name or a TOML file.
    #[arg(long, default_value = "throw")]
    scenario: String,
    /// Simulated seconds to time (at most an hour).
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    seconds: f64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also time the parts: arm multibody alone, + hand, + ball contacts.
    #[arg(long)]
    breakdown: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// One row of `bench physics --json`.
#[derive(serde::Serialize)]
struct BenchRow {
    realtime_factor: f64,
    step_us_median: f64,
    step_us_p99: f64,
    bodies: usize,
    contacts_max: usize,
}

impl From<&catchds_physics::BenchReport> for BenchRow {
    fn from(r: &catchds_physics::BenchReport) -> Self {
        Self {
            realtime_factor: r.realtime_factor,
            step_us_median: r.step_us_median,
            step_us_p99: r.step_us_p99,
            bodies: r.bodies,
            contacts_max: r.contacts_max,
        }
    }
}

/// `bench physics --json`: the scene's row, and with `--breakdown` one per part.
#[derive(serde::Serialize)]
struct BenchPhysicsReport {
    #[serde(flatten)]
    scene: BenchRow,
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    breakdown: std::collections::BTreeMap<String, BenchRow>,
}

/// Runs `catchds bench physics`.
pub fn bench_physics(args: BenchPhysicsArgs, arm: &Robot) -> anyhow::Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    simulated_seconds("--seconds", args.seconds)?;
    let report = catchds_physics::bench::bench_scenario(arm, &scenario, args.seed, args.seconds)?;
    let parts = if args.breakdown {
        catchds_physics::bench::bench_breakdown(arm, args.seconds)?
    } else {
        Vec::new()
    };
    if args.json {
        let out = BenchPhysicsReport {
            scene: BenchRow::from(&report),
            breakdown: parts
                .iter()
                .map(|(name, r)| (name.clone(), BenchRow::from(r)))
                .collect(),
        };
        println!("{}", catchds::outputs::json(&out)?);
    } else {
        println!(
            "{}: {:.1} µs median, {:.1} µs p99 per 1 ms step → {:.1}× real time; {} bodies, ≤ {} contact pairs",
            scenario.name,
            report.step_us_median,
            report.step_us_p99,
            report.realtime_factor,
            report.bodies,
            report.contacts_max
        );
        for (name, r) in &parts {
            println!(
                "  {name:<28} {:>6.1} µs median {:>6.1} µs p99 ({:.1}×)",
                r.step_us_median, r.step_us_p99, r.realtime_factor
            );
        }
    }
    Ok(())
}
