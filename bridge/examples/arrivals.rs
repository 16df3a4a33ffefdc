//! Diagnostic: how balls arrive at the palm, and which of them the hand keeps. Runs the
//! catcher on the in-process physics (as the gym's expert does) and, at each episode's
//! first ball–hand contact, reads the ball's velocity in the palm frame of that moment
//! (x along the fingers, y towards the little finger, z out of the palm): the arrival
//! angle between the palm normal and −v, and the sideways speed along x and y. It also
//! reads the plan the arm was following: how far its palm direction was from the ball's
//! true −v̂ at contact.
//!
//! `cargo run --release -p catchds-bridge --example arrivals -- [scenario] [first seed]
//! [last seed] [--each]` (default `throw 1 200`; `--each` adds one line per episode). It
//! needs the models in `target/models` (`catchds demo` writes them).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use catchds_robot::Robot;
use std::collections::BTreeMap;

use catchds_bridge::expert::Expert;
use catchds_controller::catching::{Catcher, CatcherConfig};
use catchds_physics::{Scenario, Sim};
use catchds_schemas::messages::Outcome;
use nalgebra::Vector3;

/// Angle between two vectors \[deg\].
fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a.dot(b) / (a.norm() * b.norm()))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// What the first contact of one episode looked like.
struct Arrival {
    seed: u64,
    caught: bool,
    angle_deg: f64,
    /// Ball velocity in the palm frame just before the contact \[m/s\].
    v_palm: Vector3<f64>,
    /// Angle between the plan's palm direction and the ball's true −v̂ \[deg\].
    plan_deg: f64,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = args.get(1).map_or("throw", String::as_str);
    let first: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let last: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(200);
    let each = args.iter().any(|a| a == "--each");
    let scenario = Scenario::builtin(scene).unwrap();
    let models = catchds_bridge::models::load(std::path::Path::new("target/models")).unwrap();
    let prototype = Catcher::new(&Robot::default(), models, CatcherConfig::default()).unwrap();
    let mut arrivals = Vec::new();
    let mut untouched = (0, 0);
    let mut contacts = Vec::new();
    for seed in first..=last {
        let mut sim = Sim::new(&Robot::default(), &scenario, seed).unwrap();
        let mut expert = Expert::new(&prototype);
        let (mut balls, mut states) = (Vec::new(), Vec::new());
        let mut command = sim.hold_command();
        let mut arrival = None;
        for _ in 0..(scenario.max_duration_s() / 0.02) as usize + 1 {
            sim.drain_ball_observations(&mut balls);
            sim.drain_joint_states(&mut states);
            expert.feed(&balls, &states);
            balls.clear();
            states.clear();
            if let Some(t) = expert.last() {
                command = t.command;
            }
            if sim.outcome().is_some() {
                break;
            }
            // The control period steps 20 physics steps; the velocity before the period of
            // the first contact is the one the ball arrives with.
            let v_before = sim.true_ball().velocity_m_s;
            sim.step_control(&command).unwrap();
            contacts.clear();
            sim.world().hand_contacts(&mut contacts);
            // A grasp within the period switches the ball–hand contacts off.
            if arrival.is_none() && (!contacts.is_empty() || sim.grasped()) {
                let palm = sim.world().palm_pose();
                let normal: Vector3<f64> = palm.rotation.column(2).into_owned();
                let planned = expert
                    .last()
                    .map(|t| Vector3::new(t.target[3], t.target[4], t.target[5]));
                arrival = Some((
                    angle_deg(&normal, &-v_before),
                    palm.rotation.transpose() * v_before,
                    planned.map_or(f64::NAN, |o| angle_deg(&o, &-v_before)),
                ));
            }
        }
        let caught = sim.outcome().map(|e| e.outcome) == Some(Outcome::Caught);
        match arrival {
            Some((angle_deg, v_palm, plan_deg)) => arrivals.push(Arrival {
                seed,
                caught,
                angle_deg,
                v_palm,
                plan_deg,
            }),
            None => {
                untouched.0 += 1;
                untouched.1 += caught as usize;
            }
        }
    }
    if each {
        println!("seed outcome arrival_deg plan_deg v_x v_y v_z");
        for a in &arrivals {
            let outcome = if a.caught { "caught" } else { "missed" };
            println!(
                "{} {outcome} {:.1} {:.1} {:+.2} {:+.2} {:+.2}",
                a.seed, a.angle_deg, a.plan_deg, a.v_palm.x, a.v_palm.y, a.v_palm.z
            );
        }
    }
    println!(
        "{scene} seeds {first}–{last}: {} episodes touched the hand, {} kept; {} never touched it ({} of them caught)",
        arrivals.len(),
        arrivals.iter().filter(|a| a.caught).count(),
        untouched.0,
        untouched.1
    );
    let table = |title: &str, key: &dyn Fn(&Arrival) -> String| {
        let mut rows: BTreeMap<String, (usize, usize)> = BTreeMap::new();
        for a in &arrivals {
            let row = rows.entry(key(a)).or_default();
            row.0 += 1;
            row.1 += a.caught as usize;
        }
        println!("{title}");
        for (k, (n, kept)) in rows {
            println!("  {k:<28} {kept:>4} of {n:>4} kept");
        }
    };
    let bin = |deg: f64| match deg {
        d if d < 5.0 => " 0–5°",
        d if d < 10.0 => " 5–10°",
        d if d < 15.0 => "10–15°",
        d if d.is_nan() => "no plan",
        _ => "15° or more",
    };
    table("by arrival angle (palm normal against −v):", &|a| {
        bin(a.angle_deg).to_string()
    });
    table("by the plan's palm direction against the true −v:", &|a| {
        bin(a.plan_deg).to_string()
    });
    table(
        "by sideways speed along the fingers (x; − towards the wrist):",
        &|a| match a.v_palm.x {
            x if x < -0.3 => "a: below −0.3 m/s".to_string(),
            x if x < 0.0 => "b: −0.3 to 0 m/s".to_string(),
            x if x < 0.3 => "c: 0 to 0.3 m/s".to_string(),
            _ => "d: 0.3 m/s or more".to_string(),
        },
    );
}
