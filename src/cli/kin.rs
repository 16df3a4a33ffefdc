//! `catchds kin fk`, `catchds kin ik`, `catchds kin limits` and `catchds bench ik`: the iCub right-arm
//! palm kinematics and the damped-least-squares IK of `catchds_controller::{kinematics, ik}`
//! from the command line. Joint values in radians, positions in metres, iCub root frame.
//!
//! `bench ik`: N targets are the FK (position + palm direction) of random configurations
//! drawn uniformly within the control-board limits (torso blocked at 0 unless
//! `--free-torso`). Each is solved twice: from a warm start 0.3 rad away (the target
//! configuration plus a random joint-space offset of Euclidean norm 0.3 rad over the free
//! joints, then projected into the limits) and from the rest posture (−30°, 30°, 0, 45°, 0,
//! 0, 0). Success = residual ≤ 1 mm and ≤ 2°. Per start mode it reports `success_rate`,
//! `iters_p50`/`iters_p95` (DLS iterations per solve, restarts included), `iter_us` (solve
//! time / iterations), `solve_us_median`, and the restarts used.

use std::time::Instant;

use anyhow::{Context as _, bail};
use catchds_controller::arm::{IkConfig, IkError, IkSolver, IkTarget};
use catchds_controller::arm::{ReachConfig, ReachModel};
use catchds_robot::kinematics::{ArmKinematics, DOF, JointVector};
use catchds_robot::rng::Rng;
use catchds_robot::{ARM_DOF, ArmDescription, ArmVersion, Robot, TORSO_DOF, TorsoLock};
use serde::Serialize;

/// `catchds kin` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum KinCommand {
    /// Forward kinematics of the palm frame: position, rotation, palm direction.
    Fk(FkArgs),
    /// Damped-least-squares IK for a palm position and palm direction. Prints the solution;
    /// on an unreachable target it prints the closest pose found (JSON: "reachable": false)
    /// and exits with status 1.
    Ik(IkArgs),
    /// The right arm's control-board joints (7 arm, 9 hand) and their limits: the range
    /// every command to the arm is held in.
    Limits(LimitsArgs),
}

/// `catchds kin limits` arguments.
#[derive(Debug, clap::Args)]
pub struct LimitsArgs {
    /// One JSON object: `{"joints": [{"name", "min_rad", "max_rad"}, ...]}`, board order.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    arm: ArmArgs,
}

/// Which built-in arm (`--robot-description FILE` overrides it).
#[derive(Debug, Clone, clap::Args)]
pub struct ArmArgs {
    /// iCub arm table: v1, v2 or v3 (ignored with --robot-description).
    #[arg(long, default_value = "v2", value_parser = parse_version)]
    pub version: ArmVersion,
}

/// The arm an IK solver works on: `--version` (or `--robot-description`), and `--free-torso`.
#[derive(Debug, clap::Args)]
pub struct SolverArmArgs {
    /// Let IK move the three torso joints (blocked at 0 by default).
    #[arg(long)]
    free_torso: bool,
    #[command(flatten)]
    arm: ArmArgs,
}

impl SolverArmArgs {
    /// `robot`'s arm, torso free or blocked.
    fn arm(&self, robot: &Robot) -> ArmDescription {
        arm_of(robot, self.free_torso)
    }
}

/// `catchds kin fk` arguments.
#[derive(Debug, clap::Args)]
pub struct FkArgs {
    /// The 7 arm joints (rad), comma-separated: shoulder pitch, roll, yaw, elbow, wrist
    /// pro-supination, pitch, yaw.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
    q: Vec<f64>,
    /// Torso pitch, roll, yaw (rad).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "0,0,0"
    )]
    torso: Vec<f64>,
    #[command(flatten)]
    arm: ArmArgs,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// `catchds kin ik` arguments.
#[derive(Debug, clap::Args)]
pub struct IkArgs {
    /// Wanted palm position x,y,z (m), root frame.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
    position: Vec<f64>,
    /// Wanted palm direction ox,oy,oz (unit vector, the normal leaving the palm).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
    palm: Vec<f64>,
    /// Start configuration (rad): 7 arm joints, or 10 with the torso first (default: rest
    /// posture −30°, 30°, 0, 45°, 0, 0, 0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    q0: Option<Vec<f64>>,
    #[command(flatten)]
    solver_arm: SolverArmArgs,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// `catchds bench ik` arguments.
#[derive(Debug, clap::Args)]
pub struct BenchIkArgs {
    /// Number of random reachable targets.
    #[arg(long, default_value_t = 10_000)]
    targets: usize,
    /// Seed of the targets and warm starts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    solver_arm: SolverArmArgs,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn parse_version(s: &str) -> Result<ArmVersion, String> {
    s.parse().map_err(|e| format!("{e}"))
}

fn arm_of(robot: &Robot, free_torso: bool) -> ArmDescription {
    let mut arm = robot.description().arm.clone();
    if free_torso {
        arm.torso = TorsoLock::free();
    }
    arm
}

impl KinCommand {
    /// The built-in arm table its `--version` asks for.
    pub fn version(&self) -> ArmVersion {
        match self {
            KinCommand::Fk(a) => a.arm.version,
            KinCommand::Ik(a) => a.solver_arm.arm.version,
            KinCommand::Limits(a) => a.arm.version,
        }
    }
}

impl BenchIkArgs {
    /// The built-in arm table its `--version` asks for.
    pub fn version(&self) -> ArmVersion {
        self.solver_arm.arm.version
    }
}

/// Runs a `kin` subcommand on `robot` (built from `--robot-description` or `--version`).
pub fn run(cmd: KinCommand, robot: &Robot) -> anyhow::Result<()> {
    match cmd {
        KinCommand::Fk(a) => fk(a, robot),
        KinCommand::Ik(a) => ik(a, robot),
        KinCommand::Limits(a) => limits(a, robot),
    }
}

#[derive(Debug, Serialize)]
struct LimitOut<'a> {
    name: &'a str,
    min_rad: f64,
    max_rad: f64,
}

fn limits(args: LimitsArgs, robot: &Robot) -> anyhow::Result<()> {
    let names = robot.description().board_joint_names();
    let joints: Vec<LimitOut> = names
        .iter()
        .zip(robot.board_limits())
        .map(|(name, l)| LimitOut {
            name,
            min_rad: l.min_rad,
            max_rad: l.max_rad,
        })
        .collect();
    if args.json {
        #[derive(Serialize)]
        struct LimitsReport<'a> {
            joints: &'a [LimitOut<'a>],
        }
        println!("{}", catchds::outputs::json(&LimitsReport { joints: &joints })?);
    } else {
        for (i, j) in joints.iter().enumerate() {
            println!(
                "{i:>2} {:<24} {:+9.4} … {:+9.4} rad  ({:+7.1}° … {:+7.1}°)",
                j.name,
                j.min_rad,
                j.max_rad,
                j.min_rad.to_degrees(),
                j.max_rad.to_degrees()
            );
        }
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct FkOut {
    position: [f64; 3],
    rotation: [[f64; 3]; 3],
    palm_direction: [f64; 3],
}

fn fk(args: FkArgs, robot: &Robot) -> anyhow::Result<()> {
    if args.q.len() != ARM_DOF {
        bail!(
            "--q has {} values; give the {ARM_DOF} arm joints in radians, comma-separated",
            args.q.len()
        );
    }
    if args.torso.len() != TORSO_DOF {
        bail!(
            "--torso has {} values; give pitch,roll,yaw in radians",
            args.torso.len()
        );
    }
    let kin = ArmKinematics::new(&arm_of(robot, true))?;
    let all: Vec<f64> = args.torso.iter().chain(&args.q).copied().collect();
    let q = kin.joint_vector(&all)?;
    if !kin.is_admissible(&q, 1e-9) {
        tracing::warn!("q is outside the joint limits; FK computed anyway");
    }
    let pose = kin.fk(&q);
    let r = pose.rotation;
    let out = FkOut {
        position: pose.position_m.into(),
        rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
        palm_direction: pose.palm_direction().into(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        let [x, y, z] = out.position;
        println!("palm position [m]   {x:+.6} {y:+.6} {z:+.6}");
        for (i, row) in out.rotation.iter().enumerate() {
            let label = if i == 0 { "rotation (columns x y z)" } else { "" };
            println!("{label:<24}  {:+.6} {:+.6} {:+.6}", row[0], row[1], row[2]);
        }
        let [ox, oy, oz] = out.palm_direction;
        println!("palm direction o    {ox:+.6} {oy:+.6} {oz:+.6}");
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct IkOut {
    q: [f64; ARM_DOF],
    torso: [f64; TORSO_DOF],
    position_error_m: f64,
    direction_error_rad: f64,
    iterations: usize,
    restarts: usize,
    reachable: bool,
}

fn ik(args: IkArgs, robot: &Robot) -> anyhow::Result<()> {
    let kin = ArmKinematics::new(&args.solver_arm.arm(robot))?;
    let solver = IkSolver::new(kin.clone(), IkConfig::default())?;
    let target = IkTarget::from_slices(&args.position, &args.palm).map_err(|e| {
        if let IkError::NotUnit { norm } = e {
            let unit: Vec<String> = args.palm.iter().map(|v| format!("{:.6}", v / norm)).collect();
            anyhow::anyhow!("{e}; here: --palm={}", unit.join(","))
        } else {
            anyhow::Error::from(e)
        }
    })?;
    let q0 = match &args.q0 {
        Some(v) => kin.joint_vector(v).context("--q0")?,
        None => kin.rest(),
    };
    let sol = solver.solve(&target, &q0);
    let out = IkOut {
        q: catchds_robot::kinematics::arm_joints(&sol.q),
        torso: std::array::from_fn(|i| sol.q[i]),
        position_error_m: sol.position_error_m,
        direction_error_rad: sol.direction_error_rad,
        iterations: sol.iterations,
        restarts: sol.restarts,
        reachable: sol.reachable,
    };
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        let list = |v: &[f64]| v.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(",");
        println!("q [rad]      {}", list(&out.q));
        println!("torso [rad]  {}", list(&out.torso));
        println!(
            "residual     {:.3} mm, {:.3}°  ({} iterations, {} restarts)",
            out.position_error_m * 1e3,
            out.direction_error_rad.to_degrees(),
            out.iterations,
            out.restarts
        );
        println!(
            "{}",
            if out.reachable {
                "reachable"
            } else {
                "UNREACHABLE: closest pose found"
            }
        );
    }
    if !out.reachable {
        // The closest pose is printed above (or in the JSON, with "reachable": false).
        bail!(
            "the target is unreachable: the closest pose misses it by {:.1} mm and {:.1}°",
            out.position_error_m * 1e3,
            out.direction_error_rad.to_degrees()
        );
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct ModeReport {
    success_rate: f64,
    iters_p50: usize,
    iters_p95: usize,
    iter_us: f64,
    solve_us_median: f64,
    solve_us_p95: f64,
    restarts_total: usize,
    solves_with_restarts: usize,
    failures: usize,
}

#[derive(Debug, Serialize)]
struct ReachReport {
    build_ms: f64,
    samples: usize,
    voxel_m: f64,
    voxels: usize,
    occupied_voxels: usize,
    targets_inside_rate: f64,
    targets_reachable_rate: f64,
    query_us: f64,
}

#[derive(Debug, Serialize)]
struct BenchOut {
    targets: usize,
    seed: u64,
    arm: String,
    warm_start_distance_rad: f64,
    warm: ModeReport,
    rest: ModeReport,
    reach: ReachReport,
}

const WARM_DISTANCE_RAD: f64 = 0.3;

fn percentile<T: Copy>(sorted: &[T], p: f64) -> T {
    sorted[catchds_robot::stats::nearest_rank(sorted.len(), p)]
}

fn run_mode(
    solver: &IkSolver,
    targets: &[IkTarget],
    starts: &[JointVector],
    pb: &indicatif::ProgressBar,
) -> ModeReport {
    let n = targets.len();
    let mut iters = Vec::with_capacity(n);
    let mut times_us = Vec::with_capacity(n);
    let (mut ok, mut restarts_total, mut with_restarts) = (0, 0, 0);
    let mut total_s = 0.0;
    for (t, q0) in targets.iter().zip(starts) {
        let t0 = Instant::now();
        let sol = solver.solve(t, q0);
        let dt = t0.elapsed().as_secs_f64();
        total_s += dt;
        times_us.push(dt * 1e6);
        iters.push(sol.iterations);
        ok += usize::from(sol.position_error_m <= 1e-3 && sol.direction_error_rad <= 2f64.to_radians());
        restarts_total += sol.restarts;
        with_restarts += usize::from(sol.restarts > 0);
        pb.inc(1);
    }
    let total_iters: usize = iters.iter().sum();
    iters.sort_unstable();
    times_us.sort_by(f64::total_cmp);
    ModeReport {
        success_rate: ok as f64 / n as f64,
        iters_p50: percentile(&iters, 0.5),
        iters_p95: percentile(&iters, 0.95),
        iter_us: total_s * 1e6 / total_iters.max(1) as f64,
        solve_us_median: percentile(&times_us, 0.5),
        solve_us_p95: percentile(&times_us, 0.95),
        restarts_total,
        solves_with_restarts: with_restarts,
        failures: n - ok,
    }
}

/// Builds the default reach model and queries it at every target (position + direction).
fn bench_reach(kin: &ArmKinematics, targets: &[IkTarget]) -> anyhow::Result<ReachReport> {
    let cfg = ReachConfig::default();
    let t0 = Instant::now();
    let model = ReachModel::build(kin, &cfg)?;
    let build_ms = t0.elapsed().as_secs_f64() * 1e3;
    let (voxels, occupied_voxels) = model.voxels();
    let (mut inside, mut reachable) = (0usize, 0usize);
    let t0 = Instant::now();
    for t in targets {
        let r = model.query(t.position_m(), Some(t.palm_direction()));
        inside += usize::from(r.margin_m >= 0.0);
        reachable += usize::from(r.reachable);
    }
    let query_us = t0.elapsed().as_secs_f64() * 1e6 / targets.len() as f64;
    Ok(ReachReport {
        build_ms,
        samples: cfg.samples,
        voxel_m: cfg.voxel_m,
        voxels,
        occupied_voxels,
        targets_inside_rate: inside as f64 / targets.len() as f64,
        targets_reachable_rate: reachable as f64 / targets.len() as f64,
        query_us,
    })
}

/// Runs `bench ik`.
pub fn bench_ik(args: BenchIkArgs, robot: &Robot) -> anyhow::Result<()> {
    if args.targets == 0 {
        bail!("--targets must be at least 1");
    }
    let kin = ArmKinematics::new(&args.solver_arm.arm(robot))?;
    let solver = IkSolver::new(kin.clone(), IkConfig::default())?;
    // Forked so that the targets never replay the reach model's own samples (seed 1).
    let mut rng = Rng::new(args.seed).fork(0x1c);
    let n = args.targets;
    let mut targets = Vec::with_capacity(n);
    let mut warm = Vec::with_capacity(n);
    for _ in 0..n {
        let qt = kin.random_configuration(&mut rng);
        targets.push(IkTarget::from_pose(&kin.fk(&qt)));
        // A random direction over the free joints, scaled to 0.3 rad.
        let mut d = JointVector::zeros();
        loop {
            for i in 0..DOF {
                if kin.is_free(i) {
                    d[i] = rng.normal();
                }
            }
            if d.norm() > 1e-6 {
                break;
            }
        }
        warm.push(kin.project(&(qt + d * (WARM_DISTANCE_RAD / d.norm()))));
    }
    let rest = vec![kin.rest(); n];

    let pb = if args.json {
        indicatif::ProgressBar::hidden()
    } else {
        let pb = catchds::progress::show(indicatif::ProgressBar::new(2 * n as u64));
        pb.set_style(
            indicatif::ProgressStyle::with_template("bench ik [{bar:30}] {pos}/{len} ({elapsed})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        pb
    };
    let warm_report = run_mode(&solver, &targets, &warm, &pb);
    let rest_report = run_mode(&solver, &targets, &rest, &pb);
    pb.finish_and_clear();
    let reach = bench_reach(&kin, &targets)?;

    let out = BenchOut {
        targets: n,
        seed: args.seed,
        arm: robot.description().arm.name.clone(),
        warm_start_distance_rad: WARM_DISTANCE_RAD,
        warm: warm_report,
        rest: rest_report,
        reach,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "bench ik: {n} targets (seed {}), {}, success = ≤ 1 mm and ≤ 2°",
            args.seed, out.arm
        );
        println!(
            "{:<6} {:>9} {:>6} {:>6} {:>8} {:>11} {:>9} {:>9}",
            "start", "success", "p50", "p95", "iter µs", "solve µs p50", "restarts", "failures"
        );
        for (name, r) in [("warm", &out.warm), ("rest", &out.rest)] {
            println!(
                "{:<6} {:>8.2}% {:>6} {:>6} {:>8.2} {:>11.1} {:>9} {:>9}",
                name,
                r.success_rate * 100.0,
                r.iters_p50,
                r.iters_p95,
                r.iter_us,
                r.solve_us_median,
                r.restarts_total,
                r.failures
            );
        }
        let r = &out.reach;
        println!(
            "reach model: built in {:.0} ms ({} samples, {} of {} voxels occupied); targets inside {:.2}%, reachable with their palm direction {:.2}%; {:.2} µs/query",
            r.build_ms,
            r.samples,
            r.occupied_voxels,
            r.voxels,
            r.targets_inside_rate * 100.0,
            r.targets_reachable_rate * 100.0,
            r.query_us
        );
    }
    Ok(())
}
