//! `catchds controller` (the controller service), `catchds record throws`,
//! `catchds train ball` and `catchds bench ball`.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use anyhow::{Context as _, bail};
use catchds_controller::catching::CatcherConfig;
use catchds_controller::object::{
    BallEvalConfig, BallModel, BallModelConfig, PathPoint, SurfaceConfig, Surfaces, Throw, Throws, evaluate,
};
use catchds_physics::scenario::Scenario;
use catchds_physics::sim::Sim;
use catchds_schemas::keys::RobotName;
use catchds_schemas::messages::BallObservation;
use nalgebra::Vector3;

use crate::controller_service::{self, ControllerConfig, ControllerStats};
use crate::net::ZenohArgs;
use crate::physics_cmd::{load_scenario, shutdown_signal};

/// `catchds controller`: the catcher as a Zenoh service.
#[derive(Debug, clap::Args)]
pub struct ControllerArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// The `{robot}` key segment: `icubSim` (simulation) or `icub` (hardware).
    #[arg(long, default_value = "icubSim")]
    robot: String,
    /// Model directory (`ds.json`, `ball.json`, `surfaces.json`), relative to the working
    /// directory (default: target/models); missing models are trained from the shipped
    /// data/ and written there.
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Consecutive "catchable" verdicts before the arm moves: 1 starts at once (a plan
    /// with the palm tilted beyond 11° waits for 10 anyway); more leaves more uncatchable
    /// balls alone but starts later and catches fewer (controller/CATCHER.md).
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    accept_ticks: usize,
    #[command(flatten)]
    uncertified: crate::models::UncertifiedArgs,
}

/// Runs `catchds controller`.
pub fn controller(args: ControllerArgs) -> anyhow::Result<()> {
    let catcher = CatcherConfig {
        accept_ticks: args.accept_ticks,
        ..CatcherConfig::default()
    };
    let robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    let uncertified = args.uncertified.policy(&robot)?;
    let models = crate::models::load_or_train(&crate::models::dir(&args.models), uncertified)?;
    let rt = crate::net::runtime()?;
    rt.block_on(async move {
        let session = args.zenoh.open().await?;
        let stats = Arc::new(Mutex::new(ControllerStats::default()));
        let cfg = ControllerConfig {
            robot,
            models,
            catcher,
            uncertified,
        };
        controller_service::run(&session, cfg, stats.clone(), shutdown_signal()).await?;
        let s = stats.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let (p50, p99) = crate::demo::percentiles(&s.tick_us);
        eprintln!(
            "controller: {} ticks (p50 {p50:.0} µs, p99 {p99:.0} µs), {} episodes, {} observations and {} states refused",
            s.ticks, s.episodes, s.observations_refused, s.states_refused
        );
        session.close().await.map_err(crate::net::zenoh_error)?;
        Ok(())
    })
}

/// What one recorded throw gives: what the sensors saw, and the truth every 10 ms.
pub struct Recorded {
    /// Observed positions (noisy, delayed, only inside the measuring region).
    pub observed: Throw,
    /// True ball centre every 10 ms (control periods and their interpolated midpoints).
    pub truth: Throw,
}

/// The right shoulder in the root frame \[m\] (ICUB.md) and a sphere around it that holds
/// the arm at rest: a velocity jump of the ball inside it is a contact with the resting arm.
pub(crate) const SHOULDER_M: Vector3<f64> = Vector3::new(-0.011, 0.110, 0.175);
pub(crate) const ARM_SPAN_M: f64 = 0.5;

/// Records one throw of `scenario` with the arm holding its rest posture: observations
/// of the ball's motion, scene contacts included (the slope, its obstacles, the wire: they
/// are the motion a per-scene model learns), until the ball first touches the robot or the
/// ground, or the episode ends. A touch shows as a velocity the flight law cannot explain,
/// near the resting arm (and not while the ball hangs on the wire) or near the ground.
pub fn record_throw(scenario: &Scenario, seed: u64, id: &str) -> anyhow::Result<Recorded> {
    let mut sim = Sim::new(scenario, seed)?;
    let hold = sim.hold_command();
    let mut obs: Vec<BallObservation> = Vec::new();
    let mut observed = Throw {
        id: id.to_string(),
        t_s: Vec::new(),
        position_m: Vec::new(),
    };
    let mut truth = Throw {
        id: id.to_string(),
        t_s: Vec::new(),
        position_m: Vec::new(),
    };
    let max_periods = (scenario.max_duration_s() / catchds_physics::CONTROL_DT_S).ceil() as usize;
    let ground = scenario.world.ground_z_m + scenario.world.ball.radius_m + 0.01;
    let mut cut = f64::INFINITY;
    let law = catchds_physics::ball::rk4_flight;
    let gravity = Vector3::new(0.0, 0.0, -scenario.world.gravity_m_s2);
    let k = scenario.world.ball.drag_per_mass();
    for _ in 0..max_periods {
        // The truth at every period boundary, and halfway (10 ms, the observations' grid,
        // where the evaluation's t₀ + H fall): the cubic Hermite interpolant of the true
        // states at the two boundaries, exact to ~h⁴/384·x⁗ (≪ 1 µm). The evaluation
        // interpolates linearly in between; over 20 ms that alone was off by |ẍ| h²/8, 0.5 mm
        // (gravity) to 0.8 mm (a beach ball's gravity and drag), at every scored time.
        let t_before = sim.time_s();
        let before = sim.true_ball();
        truth.t_s.push(t_before);
        truth.position_m.push(before.position_m);
        sim.step_control(&hold)?;
        sim.drain_ball_observations(&mut obs);
        // A contact (robot, ground, scene) shows as a velocity the flight law cannot
        // explain; contacts last a millisecond, so the contact list after the period would
        // miss most of them.
        let after = sim.true_ball();
        let free = law(before, &gravity, k, 0.001, catchds_physics::STEPS_PER_CONTROL);
        let jump = (after.velocity_m_s - free.velocity_m_s).norm() > 0.05;
        let near_arm = (before.position_m - SHOULDER_M).norm() < ARM_SPAN_M && !sim.on_wire();
        let near_ground = before.position_m.z.min(after.position_m.z) < ground + 0.05;
        if jump && (near_arm || near_ground) {
            cut = cut.min(t_before);
            break;
        }
        let at = |t_s: f64, b: &catchds_physics::BallState| PathPoint {
            t_s,
            position_m: b.position_m,
            velocity_m_s: b.velocity_m_s,
        };
        let (a, b) = (at(t_before, &before), at(sim.time_s(), &after));
        let mid = a.hermite(&b, 0.5 * (a.t_s + b.t_s));
        truth.t_s.push(mid.t_s);
        truth.position_m.push(mid.position_m);
        if sim.outcome().is_some() || sim.true_ball().position_m.z < ground {
            break;
        }
    }
    sim.drain_ball_observations(&mut obs);
    let cut = sim
        .outcome()
        .and_then(|e| e.contact_time_s)
        .unwrap_or(f64::INFINITY)
        .min(sim.outcome().map_or(f64::INFINITY, |e| e.time_s))
        .min(cut);
    for o in obs.iter().filter(|o| o.stamp_s < cut) {
        observed.t_s.push(o.stamp_s);
        observed.position_m.push(Vector3::from(o.position_m));
    }
    truth.t_s.retain(|t| *t < cut);
    truth.position_m.truncate(truth.t_s.len());
    Ok(Recorded { observed, truth })
}

/// `catchds record throws`.
#[derive(Debug, clap::Args)]
pub struct RecordThrowsArgs {
    /// Scenario: a built-in name or a TOML file.
    #[arg(long, default_value = "throw")]
    scenario: String,
    /// Number of throws (the paper uses 5–6).
    #[arg(long, default_value_t = 6)]
    count: usize,
    /// Seed of the first throw (throw i uses seed + i).
    #[arg(long, default_value_t = 2010)]
    seed: u64,
    /// CSV to write: `throw,t,x,y,z`, positions as observed.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// Records `count` throws that were observed at least 0.3 s (out-of-reach throws included).
fn record_many(scenario: &Scenario, count: usize, seed: u64) -> anyhow::Result<(Throws, Throws)> {
    let mut observed = Vec::new();
    let mut truth = Vec::new();
    let mut s = seed;
    let mut tries = 0;
    while observed.len() < count {
        tries += 1;
        if tries > count * 10 + 20 {
            bail!(
                "only {} of {count} throws of `{}` were observed for 0.3 s or more; check the scenario's measuring region",
                observed.len(),
                scenario.name
            );
        }
        let r = record_throw(scenario, s, &format!("{}", observed.len() + 1))?;
        s += 1;
        let span = match (r.observed.t_s.first(), r.observed.t_s.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        if span >= 0.3 {
            observed.push(r.observed);
            truth.push(r.truth);
        }
    }
    Ok((Throws { throws: observed }, Throws { throws: truth }))
}

/// Runs `catchds record throws`.
pub fn record_throws(args: RecordThrowsArgs) -> anyhow::Result<()> {
    if args.count == 0 || args.count > 10_000 {
        bail!("--count {}: give 1..=10000 throws", args.count);
    }
    let scenario = load_scenario(&args.scenario)?;
    crate::outputs::file("--out", &args.out)?;
    let (observed, _) = record_many(&scenario, args.count, args.seed)?;
    observed.save(&args.out)?;
    eprintln!(
        "recorded {} throws of `{}` ({} observations) → {}",
        observed.len(),
        scenario.name,
        observed.observations(),
        args.out.display()
    );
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
    crate::outputs::file("--out", &args.out)?;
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
    crate::outputs::file("--out", &args.out)?;
    let surfaces = Surfaces::fit(&throws, &flight, &SurfaceConfig::default())
        .with_context(|| format!("learning the surfaces of {}", args.throws.display()))?;
    surfaces.save(&args.out)?;
    eprintln!("{} → {}", describe_surfaces(&surfaces), args.out.display());
    Ok(())
}

/// One line on learned surfaces.
pub fn describe_surfaces(surfaces: &Surfaces) -> String {
    let mut out = String::new();
    for s in surfaces.as_slice() {
        let [lo, edge] = s.downhill_m();
        out += &format!(
            "surface: {:.1}° plane, {:.2} m long to its edge, rolling model K = {}",
            s.angle_deg(),
            edge - lo,
            s.roll().k()
        );
        if let Some(r) = surfaces.report() {
            out += &format!(
                " ({} rolling samples of {} recordings, plane RMS {:.1} mm, edge from {} departures ± {:.1} mm)",
                r.rolling_samples,
                r.throws,
                r.plane_rms_m * 1e3,
                r.edge_estimates,
                r.edge_mad_m * 1e3
            );
        }
    }
    out
}

/// `--object radius=R,mass=M,drag=C`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectSpec {
    radius_m: Option<f64>,
    mass_kg: Option<f64>,
    drag: Option<f64>,
}

impl std::str::FromStr for ObjectSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut o = ObjectSpec {
            radius_m: None,
            mass_kg: None,
            drag: None,
        };
        if s.trim().is_empty() {
            return Err("give at least one of radius=R, mass=M, drag=C".into());
        }
        for part in s.split(',').filter(|p| !p.trim().is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| format!("{part:?}: write key=value (radius=R,mass=M,drag=C)"))?;
            let v: f64 = v
                .trim()
                .parse()
                .ok()
                .filter(|x: &f64| x.is_finite() && *x > 0.0)
                .ok_or_else(|| format!("{part:?}: the value must be a positive number"))?;
            let slot = match k.trim() {
                "radius" => &mut o.radius_m,
                "mass" => &mut o.mass_kg,
                "drag" => &mut o.drag,
                other => return Err(format!("unknown object key {other:?}: use radius, mass, drag")),
            };
            if slot.replace(v).is_some() {
                return Err(format!("{:?} is given twice", k.trim()));
            }
        }
        Ok(o)
    }
}

/// `catchds bench ball`.
#[derive(Debug, clap::Args)]
pub struct BenchBallArgs {
    /// Scenario the throws come from.
    #[arg(long, default_value = "throw")]
    scenario: String,
    /// The object: radius (m), mass (kg) and drag coefficient C_d (default: the scene's
    /// ball), e.g. `radius=0.2,mass=0.1,drag=0.47` for a beach ball.
    #[arg(long)]
    object: Option<ObjectSpec>,
    /// Training throws (the paper uses 5–6).
    #[arg(long, default_value_t = 6)]
    train: usize,
    /// Held-out throws.
    #[arg(long, default_value_t = 20)]
    test: usize,
    /// Seed.
    #[arg(long, default_value_t = 2010)]
    seed: u64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `catchds bench ball`.
pub fn bench_ball(args: BenchBallArgs) -> anyhow::Result<()> {
    if args.train == 0 || args.test == 0 {
        bail!(
            "--train {} --test {}: give at least one throw of each",
            args.train,
            args.test
        );
    }
    let mut scenario = load_scenario(&args.scenario)?;
    if let Some(o) = args.object {
        let b = &mut scenario.world.ball;
        if let Some(r) = o.radius_m {
            b.radius_m = r;
        }
        if let Some(m) = o.mass_kg {
            b.mass_kg = m;
        }
        if let Some(c) = o.drag {
            b.drag_coefficient = c;
        }
    }
    scenario.validate()?;
    let pb = crate::progress::show(indicatif::ProgressBar::new_spinner());
    pb.set_message(format!(
        "recording {} + {} throws of `{}`",
        args.train, args.test, scenario.name
    ));
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    let object = |e: anyhow::Error| {
        let b = &scenario.world.ball;
        e.context(format!(
            "simulating throws of the object r = {} m, m = {} kg, C_d = {} (an object this light or large for its mass can make the simulation diverge)",
            b.radius_m, b.mass_kg, b.drag_coefficient
        ))
    };
    let (train, _) = record_many(&scenario, args.train, args.seed).map_err(object)?;
    let (test, truth) = record_many(&scenario, args.test, args.seed + 100_000).map_err(object)?;
    pb.finish_and_clear();
    // The recorded stamps are measurement times; the predictor at t₀ has only what the
    // sensor delivered by then, i.e. what was measured by t₀ − latency.
    let eval_cfg = BallEvalConfig {
        latency_s: scenario.sensors.latency_s,
        ..BallEvalConfig::default()
    };
    let eval = evaluate(&train, &test, Some(&truth), &eval_cfg)?;
    let b = scenario.world.ball;
    let errs = |p: &catchds_controller::object::PredictorEval| {
        let mut m = serde_json::Map::new();
        for h in &p.horizons {
            m.insert(format!("err_m_{}", h.horizon_s), serde_json::json!(h.mean_m));
            m.insert(format!("p95_m_{}", h.horizon_s), serde_json::json!(h.p95_m));
        }
        serde_json::Value::Object(m)
    };
    let v = serde_json::json!({
        "object": {
            "radius_m": b.radius_m,
            "mass_kg": b.mass_kg,
            "drag_coefficient": b.drag_coefficient,
            "drag_per_mass_per_m": b.drag_per_mass(),
        },
        "learned": errs(&eval.learned),
        "parabola": errs(&eval.parabola),
        "model_k": eval.model_k,
        "train_throws": train.len(),
        "test_throws": eval.test_throws,
    });
    if args.json {
        println!("{v}");
    } else {
        println!(
            "object r = {} m, m = {} kg, C_d = {} (k = {:.4} /m); K = {}, {} training / {} held-out throws",
            b.radius_m,
            b.mass_kg,
            b.drag_coefficient,
            b.drag_per_mass(),
            eval.model_k,
            train.len(),
            eval.test_throws
        );
        println!(
            "{:>8} {:>14} {:>14} {:>8}",
            "ahead", "learned [mm]", "parabola [mm]", "ratio"
        );
        for (l, p) in eval.learned.horizons.iter().zip(&eval.parabola.horizons) {
            println!(
                "{:>7.1}s {:>14.1} {:>14.1} {:>7.2}×",
                l.horizon_s,
                l.mean_m * 1e3,
                p.mean_m * 1e3,
                p.mean_m / l.mean_m
            );
        }
        let unscored: Vec<String> = eval
            .learned
            .horizons
            .iter()
            .filter(|h| h.count == 0)
            .map(|h| format!("{} s", h.horizon_s))
            .collect();
        if !unscored.is_empty() {
            println!(
                "NaN: no held-out throw stays in flight long enough to score a prediction {} ahead",
                unscored.join(", ")
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::ObjectSpec;

    #[test]
    fn an_object_spec_is_read_or_refused_with_the_reason() {
        let o: ObjectSpec = "radius=0.2, mass=0.1,drag=0.47".parse().unwrap();
        assert_eq!(
            (o.radius_m, o.mass_kg, o.drag),
            (Some(0.2), Some(0.1), Some(0.47))
        );
        let o: ObjectSpec = "mass=0.05".parse().unwrap();
        assert_eq!((o.radius_m, o.mass_kg, o.drag), (None, Some(0.05), None));
        for (spec, why) in [
            ("", "at least one"),
            (" ", "at least one"),
            ("radius=0.2,radius=0.3", "given twice"),
            ("radius", "key=value"),
            ("radius=-1", "positive number"),
            ("radius=nan", "positive number"),
            ("colour=1", "unknown object key"),
        ] {
            let err = spec.parse::<ObjectSpec>().unwrap_err();
            assert!(err.contains(why), "{spec:?}: {err}");
        }
    }
}
