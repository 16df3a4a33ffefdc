//! `catchds bench ball`: ball prediction 0.2/0.4/0.6 s ahead, the learned model against the
//! parabola, on throws recorded in a scene.

use anyhow::bail;
use catchds::scenes::load as load_scenario;
use catchds::throws::record_many;
use catchds_controller::object::{BallEvalConfig, evaluate};
use catchds_robot::Robot;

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
pub fn bench_ball(args: BenchBallArgs, arm: &Robot) -> anyhow::Result<()> {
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
    let pb = catchds::progress::show(indicatif::ProgressBar::new_spinner());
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
    let (train, _) = record_many(arm, &scenario, args.train, args.seed).map_err(object)?;
    let (test, truth) = record_many(arm, &scenario, args.test, args.seed + 100_000).map_err(object)?;
    pb.finish_and_clear();
    // The recorded stamps are measurement times; the predictor at t₀ has only what the
    // sensor delivered by then, i.e. what was measured by t₀ − latency.
    let eval_cfg = BallEvalConfig {
        latency_s: scenario.sensors.latency_s,
        ..BallEvalConfig::default()
    };
    let eval = evaluate(&train, &test, Some(&truth), &eval_cfg)?;
    let b = scenario.world.ball;
    let v = BenchBallReport {
        object: ObjectRow {
            radius_m: b.radius_m,
            mass_kg: b.mass_kg,
            drag_coefficient: b.drag_coefficient,
            drag_per_mass_per_m: b.drag_per_mass(),
        },
        learned: horizon_errors(&eval.learned),
        parabola: horizon_errors(&eval.parabola),
        model_k: eval.model_k,
        train_throws: train.len(),
        test_throws: eval.test_throws,
    };
    if args.json {
        println!("{}", catchds::outputs::json(&v)?);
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

/// `bench ball --json`.
#[derive(serde::Serialize)]
struct BenchBallReport {
    object: ObjectRow,
    /// `err_m_{horizon}` (mean) and `p95_m_{horizon}` per prediction horizon \[m\].
    learned: std::collections::BTreeMap<String, f64>,
    parabola: std::collections::BTreeMap<String, f64>,
    model_k: usize,
    train_throws: usize,
    test_throws: usize,
}

/// The scene's ball.
#[derive(serde::Serialize)]
struct ObjectRow {
    radius_m: f64,
    mass_kg: f64,
    drag_coefficient: f64,
    drag_per_mass_per_m: f64,
}

fn horizon_errors(p: &catchds_controller::object::PredictorEval) -> std::collections::BTreeMap<String, f64> {
    let mut m = std::collections::BTreeMap::new();
    for h in &p.horizons {
        m.insert(format!("err_m_{}", h.horizon_s), h.mean_m);
        m.insert(format!("p95_m_{}", h.horizon_s), h.p95_m);
    }
    m
}
