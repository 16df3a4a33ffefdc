//! Diagnostic: runs the catcher on the in-process physics (as the gym's expert does) and
//! prints, after the first ball–hand contact, the ball in the palm frame every control
//! period: the palm surface's velocity under the ball, the ball's position and velocity, gravity, the hand closure and every contact
//! (`*`: touching). `cargo run --release -p catchds-bridge --example catch_trace -- [scenario
//! name or TOML file]
//! [seeds] [--ticks | --phases | --exits] [--from S] [--bound B] [--rolling-resistance MU]`: seeds S … S + seeds − 1 (S = 1 unless
//! given); `--ticks` tick times by phase, `--phases` the catcher's phase every period,
//! `--exits` one line per seed: how the ball met the palm (the palm's slope from
//! horizontal, how far the palm and the plan's palm direction were from −v̂, the ball's
//! velocity along the palm and the palm centre's velocity, palm frame, just before the
//! touch) and where (palm frame) and when it left the hand, then how many were caught.
//! `--bound no-roll` runs the upper bound of a palm that stops all rolling
//! (`SkinConfig::no_roll_bound`), `--bound rigid` the palm without its skin, and
//! `--bound true-path` plans on the ball's true path instead of the prediction (the same
//! seed simulated first with the arm held at rest, cut at the ball's first touch of the
//! hand; the catcher's own prediction takes over from the first touch), as in
//! `controller/CATCHER.md`. `--rolling-resistance MU` sets the palm skin's μ_r
//! (`SkinConfig::rolling_resistance`, 0.3 by default), for the sweep in `physics/CONTACT.md`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use catchds_bridge::expert::Expert;
use catchds_controller::catching::{Catcher, CatcherConfig};
use catchds_physics::{HandPart, Scenario, Sim};
use catchds_robot::Robot;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("throw", String::as_str);
    let scen = if name.ends_with(".toml") {
        Scenario::load(name).unwrap()
    } else {
        Scenario::builtin(name).unwrap()
    };
    let mut scen = scen;
    let bound = args
        .iter()
        .position(|a| a == "--bound")
        .map(|i| args.get(i + 1).map_or("", String::as_str));
    let true_path = match bound {
        None => false,
        Some("no-roll") => {
            scen.world.hand.skin.no_roll_bound = true;
            false
        }
        Some("rigid") => {
            scen.world.hand.skin.rolling_resistance = 0.0;
            false
        }
        Some("true-path") => true,
        Some(other) => panic!("--bound takes no-roll, rigid or true-path, not {other:?}"),
    };
    if let Some(i) = args.iter().position(|a| a == "--rolling-resistance") {
        assert!(
            matches!(bound, None | Some("true-path")),
            "--rolling-resistance sets the skin that --bound {} replaces: give one of them",
            bound.unwrap_or_default()
        );
        let mu: f64 = args
            .get(i + 1)
            .and_then(|s| s.parse().ok())
            .filter(|m: &f64| m.is_finite() && *m >= 0.0)
            .expect("--rolling-resistance takes a coefficient ≥ 0 (the skin's μ_r)");
        scen.world.hand.skin.rolling_resistance = mu;
    }
    let seeds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let models = catchds_bridge::models::load(std::path::Path::new("target/models")).unwrap();
    let proto = Catcher::new(&Robot::default(), models, CatcherConfig::default()).unwrap();
    let flag = |f: &str| args.iter().skip(3).any(|a| a == f);
    let quiet = flag("--ticks");
    let phases = flag("--phases");
    // One line per seed: where (palm frame) and when the ball left the hand.
    let exits = flag("--exits");
    let from: u64 = args
        .iter()
        .position(|a| a == "--from")
        .and_then(|i| args.get(i + 1))
        .map_or(1, |s| s.parse().expect("--from takes a seed number"));
    let mut caught = 0usize;
    let quiet = quiet || exits;
    let mut times: Vec<(f64, String)> = Vec::new();
    for seed in from..from + seeds {
        let mut sim = Sim::new(&Robot::default(), &scen, seed).unwrap();
        let mut ex = Expert::new(&proto);
        if true_path {
            ex.catcher_mut()
                .set_true_path(Some(truth_at_rest(&scen, seed).into()));
        }
        let (mut balls, mut states, mut contacts) = (Vec::new(), Vec::new(), Vec::new());
        let mut touched = None;
        // How the ball met the palm, for `--exits`.
        let mut touch = String::new();
        let mut last_v = nalgebra::Vector3::zeros();
        let mut exit: Option<String> = None;
        let mut ever_grasped = false;
        let mut last_in_palm = (nalgebra::Vector3::zeros(), 0.0);
        let mut last_surface = nalgebra::Vector3::zeros();
        let mut cmd = sim.hold_command();
        if !quiet {
            println!("== seed {seed}");
        }
        // The whole episode: the wire scene's ball may be caught only after several tries.
        for _ in 0..(scen.max_duration_s() / 0.02) as usize + 1 {
            sim.drain_ball_observations(&mut balls);
            sim.drain_joint_states(&mut states);
            let nballs = balls.len();
            let t_feed = std::time::Instant::now();
            ex.feed(&balls, &states);
            let us = t_feed.elapsed().as_secs_f64() * 1e6;
            if let Some(t) = ex.last().filter(|_| quiet) {
                times.push((us, format!("{:?}", t.phase)));
            }
            balls.clear();
            states.clear();
            if let Some(t) = ex.last() {
                cmd = t.command;
            }
            sim.step_control(&cmd).unwrap();
            if let Some(t) = ex.last().filter(|_| phases) {
                let b = sim.true_ball().position_m;
                println!(
                    "t {:.2} obs {nballs} refused {} {:?} catchable {} rejected {} T {:.2} ball ({:+.2},{:+.2},{:+.2})",
                    sim.time_s(),
                    ex.refused(),
                    t.phase,
                    t.catchable,
                    t.rejected,
                    t.duration_s,
                    b.x,
                    b.y,
                    b.z
                );
            }
            let w = sim.world();
            contacts.clear();
            w.hand_contacts(&mut contacts);
            if touched.is_none() && !contacts.is_empty() {
                touched = Some(sim.time_s());
                ex.catcher_mut().set_true_path(None);
                let palm = w.palm_pose();
                let normal = palm.rotation.column(2).into_owned();
                let against = -last_v.normalize();
                let plan = ex.last().map_or(f64::NAN, |t| {
                    let o = nalgebra::Vector3::new(t.target[3], t.target[4], t.target[5]);
                    o.angle(&against).to_degrees()
                });
                let (v, off) = last_in_palm;
                touch = format!(
                    "slope {:.0} deg, palm {off:.0} deg off -v (plan {plan:.0}), along palm ({:+.2},{:+.2}) m/s, palm moving ({:+.2},{:+.2},{:+.2}) m/s,",
                    normal.z.clamp(-1.0, 1.0).acos().to_degrees(),
                    v.x,
                    v.y,
                    last_surface.x,
                    last_surface.y,
                    last_surface.z
                );
                if !quiet {
                    println!(
                        "incoming v in palm frame ({:+.2},{:+.2},{:+.2}) |v| {:.2}, palm normal vs -v {:.1} deg; palm centre moving ({:+.2},{:+.2},{:+.2})",
                        v.x,
                        v.y,
                        v.z,
                        v.norm(),
                        off,
                        last_surface.x,
                        last_surface.y,
                        last_surface.z
                    );
                }
            }
            {
                let palm = w.palm_pose();
                let v = w.ball_state().velocity_m_s;
                let vp = palm.rotation.transpose() * v;
                last_in_palm = (vp, (-vp.z / vp.norm()).acos().to_degrees());
                last_v = v;
                last_surface = palm.rotation.transpose() * w.palm_point_velocity(&palm.position_m);
            }
            if let Some(t0) = touched.filter(|_| exits) {
                let palm = w.palm_pose();
                let b = w.ball_state();
                let p = palm.rotation.transpose() * (b.position_m - palm.position_m);
                ever_grasped |= sim.grasped();
                if p.norm() > 0.07 && exit.is_none() {
                    let g = palm.rotation.transpose() * nalgebra::Vector3::new(0.0, 0.0, -1.0);
                    exit = Some(format!(
                        "left after {:.2} s at ({:+.3},{:+.3},{:+.3}) g ({:+.2},{:+.2},{:+.2}) grasped before {ever_grasped}",
                        sim.time_s() - t0,
                        p.x,
                        p.y,
                        p.z,
                        g.x,
                        g.y,
                        g.z
                    ));
                }
            }
            if let Some(t0) = touched.filter(|_| !quiet) {
                let palm = w.palm_pose();
                let rt = palm.rotation.transpose();
                let b = w.ball_state();
                let p = rt * (b.position_m - palm.position_m);
                let v = rt * b.velocity_m_s;
                let g = rt * nalgebra::Vector3::new(0.0, 0.0, -1.0);
                let parts: Vec<String> = contacts
                    .iter()
                    .map(|c| {
                        let n = rt * c.normal;
                        let name = match c.part {
                            HandPart::Palm => "palm".to_string(),
                            HandPart::Finger(k) => format!("f{k}"),
                        };
                        let t = if c.touching() { "*" } else { "" };
                        format!(
                            "{name}{t}({:+.2},{:+.2},{:+.2} gap {:.1}mm)",
                            n.x,
                            n.y,
                            n.z,
                            c.gap_m * 1e3
                        )
                    })
                    .collect();
                let under = palm.position_m + palm.rotation * nalgebra::Vector3::new(p.x, p.y, 0.0);
                let pv = rt * w.palm_point_velocity(&under);
                print!("palm under ball moving ({:+.2},{:+.2},{:+.2}) ", pv.x, pv.y, pv.z);
                let closure = 1.0
                    - catchds_robot::hand::Hand::icub(catchds_robot::hand::ClosedPreset::Real)
                        .grasp_of(w.hand_q())
                        .unwrap_or(1.0);
                print!("closure {closure:.2} ");
                println!(
                    "t {:.2} phase {:?} ball@palm ({:+.3},{:+.3},{:+.3}) v ({:+.2},{:+.2},{:+.2}) g ({:+.2},{:+.2},{:+.2}) hand_q0..3 {:.2} {:.2} {:.2} {:.2} grasped {} {}",
                    sim.time_s(),
                    ex.last().map(|t| t.phase),
                    p.x,
                    p.y,
                    p.z,
                    v.x,
                    v.y,
                    v.z,
                    g.x,
                    g.y,
                    g.z,
                    w.hand_q()[0],
                    w.hand_q()[1],
                    w.hand_q()[4],
                    w.hand_q()[6],
                    sim.grasped(),
                    parts.join(" ")
                );
                if sim.time_s() - t0 > 0.3 {
                    break;
                }
            }
            if sim.outcome().is_some() {
                if exits {
                    let o = sim.outcome().map(|o| o.outcome);
                    caught += usize::from(o == Some(catchds_schemas::messages::Outcome::Caught));
                    println!(
                        "seed {seed} {o:?} touched {} {touch} {}",
                        touched.is_some(),
                        exit.clone().unwrap_or_default()
                    );
                }
                if quiet {
                    break;
                }
                println!(
                    "outcome {:?}",
                    sim.outcome().map(|o| (o.outcome, o.reason.clone()))
                );
                break;
            }
        }
    }
    if exits {
        println!(
            "caught {caught} of {seeds} (seeds {from}–{})",
            (from + seeds).saturating_sub(1)
        );
    }
    if quiet {
        // Tick wall time by the phase the tick ended in: p50, p99, max over all seeds.
        let mut phases: Vec<String> = times.iter().map(|(_, p)| p.clone()).collect();
        phases.sort();
        phases.dedup();
        for ph in phases {
            let mut v: Vec<f64> = times.iter().filter(|(_, p)| *p == ph).map(|(t, _)| *t).collect();
            v.sort_by(f64::total_cmp);
            let q = |f: f64| v[((v.len() - 1) as f64 * f) as usize];
            println!(
                "{ph:>7}: {:>6} ticks, p50 {:>7.0} us, p99 {:>7.0} us, max {:>7.0} us",
                v.len(),
                q(0.5),
                q(0.99),
                q(1.0)
            );
        }
    }
}

/// The ball's true states every 20 ms of `seed`'s episode with the arm held at rest, up to
/// its first touch of the hand.
fn truth_at_rest(scen: &Scenario, seed: u64) -> Vec<catchds_controller::object::PathPoint> {
    let mut sim = Sim::new(&Robot::default(), scen, seed).unwrap();
    let hold = sim.hold_command();
    let mut path = Vec::new();
    let mut contacts = Vec::new();
    for _ in 0..(scen.max_duration_s() / 0.02) as usize + 1 {
        let b = sim.true_ball();
        path.push(catchds_controller::object::PathPoint {
            t_s: sim.time_s(),
            position_m: b.position_m,
            velocity_m_s: b.velocity_m_s,
        });
        sim.step_control(&hold).unwrap();
        contacts.clear();
        sim.world().hand_contacts(&mut contacts);
        if contacts.iter().any(|c| c.touching()) || sim.outcome().is_some() {
            break;
        }
    }
    path
}
