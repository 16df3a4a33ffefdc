#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The catcher (Algorithm 1) against the physics, in-process and in lockstep: it catches a
//! throw, rejects one out of reach, refuses bad observations without disturbing its plan,
//! keeps its plan through a 100 ms loss of the ball, plans again after a miss, holds its
//! pose for a while after giving up a reach, and never commands a non-finite or
//! out-of-limit value. The models are trained once from the shipped data
//! (data/catch_demos.csv, data/throws.csv), as `catchds controller` does.

use catchds_robot::Robot;
use std::sync::OnceLock;

use catchds_controller::catching::{Catcher, CatcherConfig, CatcherError, CatcherModels, TickOutput};
use catchds_controller::learning::Demos;
use catchds_controller::learning::{Components, SedsParams, fit};
use catchds_controller::object::{BallModel, BallModelConfig, SurfaceConfig, Surfaces, Throws};
use catchds_controller::timing::TimedDs;
use catchds_physics::scenario::Scenario;
use catchds_physics::sim::Sim;
use catchds_robot::{ArmVersion, RobotDescription};
use catchds_schemas::messages::{BallObservation, Outcome, Phase};

fn models() -> CatcherModels {
    static MODELS: OnceLock<CatcherModels> = OnceLock::new();
    MODELS
        .get_or_init(|| {
            let root = env!("CARGO_MANIFEST_DIR");
            let demos =
                Demos::read_csv(std::path::Path::new(&format!("{root}/data/catch_demos.csv"))).unwrap();
            let params = SedsParams {
                components: Components::Fixed(6),
                seed: 0,
                max_rate: Some(20.0),
                ..SedsParams::default()
            };
            let (ds, _) = fit(&demos.relative_to_end(), &params).unwrap();
            let throws = Throws::load(std::path::Path::new(&format!("{root}/data/throws.csv"))).unwrap();
            let ball = BallModel::fit(&throws, &BallModelConfig::default()).unwrap();
            let rolls = Throws::load(std::path::Path::new(&format!("{root}/data/slope_throws.csv"))).unwrap();
            let surfaces = Surfaces::fit(&rolls, &ball, &SurfaceConfig::default()).unwrap();
            CatcherModels {
                ds: TimedDs::new(&ds).unwrap(),
                ball,
                surfaces,
            }
        })
        .clone()
}

struct Episode {
    outcome: Option<Outcome>,
    phases: Vec<Phase>,
    rejected: bool,
    /// The true ball position when the first reach began.
    ball_at_first_reach: Option<nalgebra::Vector3<f64>>,
    /// The 7 arm joints commanded every tick.
    arm_commands: Vec<[f64; 7]>,
}

/// Runs one episode of `scene`/`seed` with the catcher in the loop, checking every command.
fn run(scene: &str, seed: u64) -> Episode {
    run_with(scene, seed, CatcherConfig::default())
}

fn run_with(scene: &str, seed: u64, cfg: CatcherConfig) -> Episode {
    run_models(scene, seed, cfg, models())
}

fn run_models(scene: &str, seed: u64, cfg: CatcherConfig, models: CatcherModels) -> Episode {
    let limits = RobotDescription::icub(ArmVersion::V2).board_limits();
    let mut catcher = Catcher::new(&Robot::default(), models, cfg).unwrap();
    let scenario = Scenario::builtin(scene).unwrap();
    let mut sim = Sim::new(&Robot::default(), &scenario, seed).unwrap();
    let (mut obs, mut js) = (Vec::new(), Vec::new());
    let mut phases = Vec::new();
    let mut rejected = false;
    let mut ball_at_first_reach = None;
    let mut arm_commands = Vec::new();
    for _ in 0..(scenario.max_duration_s() / 0.02) as usize + 1 {
        sim.drain_ball_observations(&mut obs);
        sim.drain_joint_states(&mut js);
        let now = sim.time_s();
        for o in obs.drain(..) {
            catcher.observe_ball(&o, now).unwrap();
        }
        if let Some(j) = js.drain(..).next_back() {
            catcher.observe_joints(&j).unwrap();
        }
        let out = catcher.tick(now);
        for (i, (c, lim)) in out.command.iter().zip(&limits).enumerate() {
            assert!(c.is_finite(), "joint {i} commanded {c}");
            assert!(
                *c >= lim.min_rad - 1e-12 && *c <= lim.max_rad + 1e-12,
                "joint {i} commanded {c} outside [{}, {}]",
                lim.min_rad,
                lim.max_rad
            );
        }
        if out.phase == Phase::Reach && ball_at_first_reach.is_none() {
            ball_at_first_reach = Some(sim.true_ball().position_m);
        }
        phases.push(out.phase);
        arm_commands.push(std::array::from_fn(|i| out.command[i]));
        rejected |= out.rejected;
        if sim.outcome().is_some() {
            break;
        }
        sim.step_control(&out.command).unwrap();
    }
    Episode {
        outcome: sim.outcome().map(|e| e.outcome),
        phases,
        rejected,
        ball_at_first_reach,
        arm_commands,
    }
}

#[test]
fn the_catcher_catches_a_throw_in_lockstep_physics() {
    // Seed 1 of the throw scene: a catchable throw (the demo's ground truth says so).
    let e = run("throw", 1);
    assert!(e.phases.contains(&Phase::Reach), "never reached");
    assert_eq!(e.outcome, Some(Outcome::Caught), "phases {:?}", e.phases);
}

#[test]
fn a_throw_out_of_reach_is_rejected_and_the_arm_does_not_move() {
    // Seed 2 of the throw scene is aimed out of reach.
    let e = run("throw", 2);
    assert!(e.rejected, "phases {:?}", e.phases);
    assert!(!e.phases.contains(&Phase::Reach));
    assert_eq!(e.outcome, Some(Outcome::Missed));
}

/// How many of `scene`'s `seeds` the catcher with `cfg` catches.
fn caught_in(scene: &str, seeds: std::ops::RangeInclusive<u64>, cfg: CatcherConfig) -> usize {
    seeds
        .filter(|&seed| run_with(scene, seed, cfg).outcome == Some(Outcome::Caught))
        .count()
}

#[test]
fn facing_the_ball_and_turning_the_fingers_downhill_catch_more() {
    // The same twelve throws with the palm facing the ball as closely as the arm allows
    // and the fingers turned where the ball will roll (the defaults), and without: the
    // catch point taken with up to the planner's 20° of tilt, the roll left to the IK.
    let plain = CatcherConfig {
        facing_tilt_rad: CatcherConfig::default().catch.max_tilt_rad,
        roll_horizon_s: 0.0,
        ..CatcherConfig::default()
    };
    let caught = |cfg| caught_in("throw", 1..=12, cfg);
    let (with, without) = (caught(CatcherConfig::default()), caught(plain));
    assert!(with > without, "caught {with} with, {without} without");
}

#[test]
fn lifting_the_little_finger_edge_keeps_more_balls_in_the_hand() {
    // Many of throws 61–80 land on a palm sloping down towards its open little-finger
    // side, where the fingers cannot be turned downhill within the wrist's limits; with
    // the edge lifted (the default) more of them stay in the hand than with the palm as
    // planned.
    let flat = CatcherConfig {
        edge_lift_rad: 0.0,
        ..CatcherConfig::default()
    };
    let caught = |cfg| caught_in("throw", 61..=80, cfg);
    let (lifted, planned) = (caught(CatcherConfig::default()), caught(flat));
    assert!(
        lifted >= planned + 4,
        "caught {lifted} with the edge lifted, {planned} without"
    );
}

#[test]
fn the_free_fit_and_a_learned_floor_catch_more_of_the_wire_s_balls() {
    // The flight model's fit of a ball jerked by its wire is centimetres off, and its
    // prediction falls through the point where the wire stops the ball; the free fit and
    // the floor learned from the ball's turnarounds put the palm where the ball still is.
    let off = CatcherConfig {
        free_fit_factor: 0.0,
        floor_memory_s: 0.0,
        ..CatcherConfig::default()
    };
    let caught = |cfg| caught_in("wire", 1..=30, cfg);
    let (with, without) = (caught(CatcherConfig::default()), caught(off));
    assert!(
        with > without + 3,
        "caught {with} with the free fit and the floor, {without} without"
    );
}

#[test]
fn a_plan_the_ball_no_longer_follows_is_dropped_instead_of_closing_on_nothing() {
    // Slope balls 25, 35, 107, 123 and 179 hit an obstacle after the catcher set off: the
    // planner fails from then on, the kept plan runs to its close time with the ball
    // elsewhere. With the stale-plan check (the default) the catcher returns there and
    // plans again; without it, it closes the hand on nothing.
    let seeds = [25, 35, 107, 123, 179];
    let off = CatcherConfig {
        stale_plan_m: 0.0,
        ..CatcherConfig::default()
    };
    let caught = |cfg: CatcherConfig| {
        seeds
            .iter()
            .filter(|&&seed| run_with("slope", seed, cfg).outcome == Some(Outcome::Caught))
            .count()
    };
    let (with, without) = (caught(CatcherConfig::default()), caught(off));
    assert!(
        with >= without + 3,
        "caught {with} of 5 with the check, {without} without"
    );
}

#[test]
fn a_given_up_reach_holds_its_pose_and_catches_more_slope_balls() {
    // Slope balls an obstacle turns after the catcher set off: the re-plans fail, the
    // reach is given up, and a few ticks later the ball is plannable again, but due sooner
    // than the arm can get there from rest. With the default pause the arm holds the
    // reach's pose for `abort_pause_s` (0.6 s, 30 ticks) unless a new reach starts, and
    // plans from there; with none it heads straight back to rest.
    let straight_back = CatcherConfig {
        abort_pause_s: 0.0,
        ..CatcherConfig::default()
    };
    let pause_ticks = (CatcherConfig::default().abort_pause_s / 0.02).round() as usize;
    let (mut with, mut without, mut given_up) = (0, 0, 0);
    for seed in 86..=125 {
        for (cfg, pauses) in [(CatcherConfig::default(), true), (straight_back, false)] {
            let e = run_with("slope", seed, cfg);
            let caught = (e.outcome == Some(Outcome::Caught)) as usize;
            if pauses {
                with += caught;
            } else {
                without += caught;
            }
            // Every reach that ends in `return` (given up: a missed catch goes through
            // `close` and `hold` first).
            for i in 1..e.phases.len() {
                if !(e.phases[i - 1] == Phase::Reach && e.phases[i] == Phase::Return) {
                    continue;
                }
                given_up += pauses as usize;
                // From the tick that gave up (a stale plan is found after that tick's DS
                // step) to the end of the pause.
                let after: Vec<&[f64; 7]> = e.arm_commands[i + 1..]
                    .iter()
                    .zip(&e.phases[i + 1..])
                    .take(pause_ticks - 1)
                    .take_while(|(_, p)| **p == Phase::Return)
                    .map(|(q, _)| q)
                    .collect();
                if after.is_empty() {
                    continue; // a new reach at once, or the episode ended
                }
                let held = after.iter().all(|q| *q == &e.arm_commands[i]);
                assert_eq!(held, pauses, "seed {seed}, tick {i}: held {held}");
            }
        }
    }
    assert!(given_up >= 5, "only {given_up} reaches given up");
    assert!(
        with >= without + 2,
        "caught {with} of 40 with the pause, {without} without"
    );
}

#[test]
fn no_motion_starts_on_a_catch_point_nearer_the_workspace_edge_than_the_onset_margin() {
    // Throw 1 is caught with the defaults; asked for a catch point 15 cm inside the
    // workspace (more than the planner's points ever have) the arm keeps still in `track`.
    let cfg = CatcherConfig {
        onset_margin_m: 0.15,
        ..CatcherConfig::default()
    };
    let e = run_with("throw", 1, cfg);
    assert!(!e.phases.contains(&Phase::Reach), "reached: {:?}", e.phases);
    assert!(e.phases.contains(&Phase::Track));
    assert_eq!(e.outcome, Some(Outcome::Missed));
}

#[test]
fn settings_out_of_range_are_refused_by_name() {
    for (cfg, field) in [
        (
            CatcherConfig {
                facing_ik_attempts: 0,
                ..CatcherConfig::default()
            },
            "facing_ik_attempts",
        ),
        (
            CatcherConfig {
                edge_lift_rad: 0.6,
                ..CatcherConfig::default()
            },
            "edge_lift_rad",
        ),
        (
            CatcherConfig {
                onset_margin_m: f64::NAN,
                ..CatcherConfig::default()
            },
            "onset_margin_m",
        ),
        (
            CatcherConfig {
                floor_margin_m: 0.5,
                ..CatcherConfig::default()
            },
            "floor_margin_m",
        ),
        (
            CatcherConfig {
                free_fit_factor: f64::NAN,
                ..CatcherConfig::default()
            },
            "free_fit_factor",
        ),
        (
            CatcherConfig {
                stale_plan_m: -0.1,
                ..CatcherConfig::default()
            },
            "stale_plan_m",
        ),
        (
            CatcherConfig {
                abort_pause_s: f64::INFINITY,
                ..CatcherConfig::default()
            },
            "abort_pause_s",
        ),
        (
            CatcherConfig {
                accept_ticks: 0,
                ..CatcherConfig::default()
            },
            "accept_ticks",
        ),
    ] {
        let err = Catcher::new(&Robot::default(), models(), cfg).unwrap_err();
        assert!(
            matches!(err, CatcherError::Config { field: f, .. } if f == field),
            "{field}: {err}"
        );
    }
}

#[test]
fn the_learned_slope_lets_the_catcher_reach_before_the_ball_falls_off_the_edge() {
    // The slope scene's lower edge is at x = −0.55 m (physics/scenarios/slope.toml). With
    // the surface learned from data/slope_throws.csv the catcher predicts the roll and the
    // fall, so it sets off while the ball still rolls and catches some; with the flight
    // model alone it sees a catch only after the ball has left the edge, too late.
    let without = CatcherModels {
        surfaces: Surfaces::none(),
        ..models()
    };
    // Without a surface, the free fit (which follows any smooth motion) would see the roll.
    let flight_only = CatcherConfig {
        free_fit_factor: 0.0,
        ..CatcherConfig::default()
    };
    let (mut early, mut caught, mut caught_without) = (0, 0, 0);
    for seed in 11..=20 {
        let e = run_models("slope", seed, CatcherConfig::default(), models());
        early += e.ball_at_first_reach.is_some_and(|p| p.x < -0.55) as usize;
        caught += (e.outcome == Some(Outcome::Caught)) as usize;
        let e = run_models("slope", seed, flight_only, without.clone());
        assert!(
            e.ball_at_first_reach.is_none_or(|p| p.x > -0.55),
            "seed {seed}: reached with the ball at {:?} without the surface",
            e.ball_at_first_reach
        );
        caught_without += (e.outcome == Some(Outcome::Caught)) as usize;
    }
    assert!(early >= 5, "{early} of 10 reaches began on the slope");
    assert!(
        caught >= 2 && caught_without == 0,
        "caught {caught} with the surface, {caught_without} without"
    );
}

#[test]
fn the_motion_starts_after_accept_ticks_agreeing_verdicts() {
    let track_ticks = |accept: usize| {
        let cfg = CatcherConfig {
            accept_ticks: accept,
            ..CatcherConfig::default()
        };
        let e = run_with("throw", 1, cfg);
        assert!(e.phases.contains(&Phase::Reach), "accept {accept}: never reached");
        e.phases
            .iter()
            .take_while(|p| **p != Phase::Reach)
            .filter(|p| **p == Phase::Track)
            .count()
    };
    let (prompt, patient) = (track_ticks(1), track_ticks(6));
    assert!(
        patient >= prompt + 5,
        "{prompt} track ticks with 1, {patient} with 6"
    );
}

#[test]
fn a_plan_with_a_tilted_palm_waits_for_more_verdicts() {
    // These throws (seeds 13, 31, 48, 73, 81) can be faced at first only with the palm
    // tilted beyond onset_tilt_rad.
    // Without the wait (π) the motion starts on the first catchable verdict; with it, only
    // once tilted_accept_ticks verdicts agree (or a plan needs less tilt). Until the first
    // onset both catchers see the same ball, so the wait can delay the motion, never
    // hasten it.
    let track_ticks = |seed: u64, onset_tilt_rad: f64| {
        let cfg = CatcherConfig {
            onset_tilt_rad,
            ..CatcherConfig::default()
        };
        let e = run_with("throw", seed, cfg);
        e.phases
            .iter()
            .position(|p| *p == Phase::Reach)
            .map(|_| e.phases.iter().take_while(|p| **p != Phase::Reach).count())
    };
    let mut delayed = 0;
    for seed in [13, 31, 48, 73, 81] {
        let prompt = track_ticks(seed, std::f64::consts::PI);
        let patient = track_ticks(seed, CatcherConfig::default().onset_tilt_rad);
        match (prompt, patient) {
            (Some(a), Some(b)) => {
                assert!(
                    b >= a,
                    "seed {seed}: reached after {b} ticks with the wait, {a} without"
                );
                delayed += (b > a) as usize;
            }
            (Some(_), None) => delayed += 1,
            (None, Some(b)) => panic!("seed {seed}: reached after {b} ticks only with the wait"),
            (None, None) => {}
        }
    }
    assert!(delayed >= 3, "{delayed} of 5 throws waited for a tilted plan");
}

/// Number of separate runs of `reach` in an episode's phases.
fn reaches(e: &Episode) -> usize {
    e.phases
        .windows(2)
        .filter(|w| w[0] != Phase::Reach && w[1] == Phase::Reach)
        .count()
}

#[test]
fn after_a_miss_the_catcher_plans_again_and_reaches_once_more() {
    // Seed 1 of the wire scene: the ball, jerked up by the wire, leaves the closing hand.
    // Algorithm 1 judges catchability every tick, so the catcher reaches again; with
    // re-planning off it stays at rest after the first attempt. The wait for tilted plans
    // is off in both runs: with it the second reach of this seed, for the falling ball,
    // would come too late to start (the wire scene's cost of that wait, see
    // CatcherConfig::onset_tilt_rad).
    let prompt = CatcherConfig {
        onset_tilt_rad: std::f64::consts::PI,
        ..CatcherConfig::default()
    };
    let once = run_with(
        "wire",
        1,
        CatcherConfig {
            replan_after_reject: false,
            ..prompt
        },
    );
    assert_eq!(reaches(&once), 1, "phases {:?}", once.phases);
    let again = run_with("wire", 1, prompt);
    assert!(reaches(&again) >= 2, "phases {:?}", again.phases);
}

/// Runs a throw until the catcher is reaching; returns the two identical catchers and sim.
/// One control period: `c` is given what the sensors saw since the last one (every ball
/// observation, the newest joint state), ticks, and the simulation runs its command.
fn tick_and_step(c: &mut Catcher, sim: &mut Sim) -> TickOutput {
    let (mut obs, mut js) = (Vec::new(), Vec::new());
    sim.drain_ball_observations(&mut obs);
    sim.drain_joint_states(&mut js);
    let now = sim.time_s();
    for o in &obs {
        c.observe_ball(o, now).unwrap();
    }
    if let Some(j) = js.last() {
        c.observe_joints(j).unwrap();
    }
    let out = c.tick(now);
    sim.step_control(&out.command).unwrap();
    out
}

fn reaching_pair(seed: u64) -> (Catcher, Catcher, Sim) {
    let scenario = Scenario::builtin("throw").unwrap();
    let mut sim = Sim::new(&Robot::default(), &scenario, seed).unwrap();
    let mut a = Catcher::new(&Robot::default(), models(), CatcherConfig::default()).unwrap();
    for _ in 0..100 {
        let out = tick_and_step(&mut a, &mut sim);
        if out.phase == Phase::Reach {
            let b = a.clone();
            return (a, b, sim);
        }
    }
    panic!("seed {seed} never reached");
}

#[test]
fn bad_observations_are_refused_without_disturbing_the_plan() {
    let (mut clean, mut dirty, mut sim) = reaching_pair(1);
    let (mut obs, mut js) = (Vec::new(), Vec::new());
    for k in 0..8 {
        sim.drain_ball_observations(&mut obs);
        sim.drain_joint_states(&mut js);
        let now = sim.time_s();
        for o in &obs {
            clean.observe_ball(o, now).unwrap();
            dirty.observe_ball(o, now).unwrap();
        }
        if let Some(last) = obs.last() {
            let nan = BallObservation::new(now, [f64::NAN, 0.0, 0.0]);
            assert!(dirty.observe_ball(&nan, now).is_err(), "NaN accepted");
            let stale = BallObservation::new(now - 1.0, last.position_m);
            assert!(dirty.observe_ball(&stale, now).is_err(), "stale accepted");
            let old = BallObservation::new(last.stamp_s - 0.005, last.position_m);
            assert!(dirty.observe_ball(&old, now).is_err(), "out-of-order accepted");
        }
        obs.clear();
        if let Some(j) = js.drain(..).next_back() {
            clean.observe_joints(&j).unwrap();
            dirty.observe_joints(&j).unwrap();
        }
        let a = clean.tick(now);
        let b = dirty.tick(now);
        assert_eq!(a, b, "tick {k}: the refused observations changed the output");
        sim.step_control(&a.command).unwrap();
    }
}

#[test]
fn losing_the_ball_for_100_ms_keeps_the_last_plan() {
    let (mut c, _, mut sim) = reaching_pair(1);
    let (mut obs, mut js) = (Vec::new(), Vec::new());
    let mut target = None;
    for k in 0..5 {
        sim.drain_ball_observations(&mut obs);
        sim.drain_joint_states(&mut js);
        let now = sim.time_s();
        // Ticks 0 and 1 see the ball; ticks 2–4 (100 ms with the latency) do not.
        if k < 2 {
            for o in &obs {
                c.observe_ball(o, now).unwrap();
            }
        }
        obs.clear();
        if let Some(j) = js.drain(..).next_back() {
            c.observe_joints(&j).unwrap();
        }
        let out = c.tick(now);
        assert!(
            matches!(out.phase, Phase::Reach | Phase::Close),
            "tick {k}: {:?}",
            out.phase
        );
        if k == 1 {
            target = Some(out.target);
        }
        if let (true, Some(t)) = (k > 1, target) {
            let moved = (0..3).map(|i| (out.target[i] - t[i]).powi(2)).sum::<f64>().sqrt();
            assert!(moved < 0.01, "tick {k}: the plan moved {moved} m without a ball");
            assert!(out.catchable, "tick {k}: the plan was dropped");
        }
        sim.step_control(&out.command).unwrap();
    }
}

/// The arm joints of a 16-joint board vector.
fn arm(q: &[f64]) -> [f64; 7] {
    std::array::from_fn(|i| q[i])
}

#[test]
fn a_reset_beside_an_arm_away_from_rest_returns_it_at_the_return_speed_instead_of_jumping() {
    // A reach under way, then a reset (as the controller service resets on a state clock
    // that went back) with the arm still where the reach took it.
    let (mut c, _, mut sim) = reaching_pair(1);
    for _ in 0..10 {
        tick_and_step(&mut c, &mut sim);
    }
    let mut js = Vec::new();
    sim.drain_joint_states(&mut js);
    let measured = js.last().unwrap().clone();
    let rest: Vec<f64> = c.rest().iter().skip(3).copied().collect();
    let away = (0..7)
        .map(|i| (measured.q[i] - rest[i]).abs())
        .fold(0.0, f64::max);
    assert!(away > 0.1, "the reach left the arm only {away} rad from rest");

    let cfg = CatcherConfig::default();
    let step = cfg.return_speed_rad_s * cfg.dt_s + 1e-9;
    let check = |c: &mut Catcher, what: &str| {
        c.observe_joints(&measured).unwrap();
        let mut now = sim.time_s();
        let first = c.tick(now);
        assert_eq!(first.phase, Phase::Return, "{what}: first phase");
        for i in 0..7 {
            let d = (first.command[i] - measured.q[i]).abs();
            assert!(d <= step, "{what}: joint {i} commanded {d} rad from where it is");
        }
        let mut prev = arm(&first.command);
        for _ in 0..2000 {
            now += cfg.dt_s;
            let out = c.tick(now);
            let q = arm(&out.command);
            for i in 0..7 {
                assert!((q[i] - prev[i]).abs() <= step, "{what}: joint {i} jumped");
            }
            prev = q;
            if out.phase == Phase::Wait {
                for i in 0..7 {
                    assert!((q[i] - rest[i]).abs() < 1e-9, "{what}: waits off rest");
                }
                return;
            }
        }
        panic!("{what}: never back at rest");
    };
    c.reset();
    check(&mut c, "after reset");
    // A catcher started beside the same arm does the same.
    let mut fresh = Catcher::new(&Robot::default(), models(), CatcherConfig::default()).unwrap();
    check(&mut fresh, "new catcher");
}

/// Regression: the stability certificate was checked only for files labelled `seds`, so an
/// unstable DS relabelled `gmr` ran on the arm. Whatever the label, `Catcher::new` refuses
/// an uncertified DS; `Catcher::new_uncertified` is the explicit way round for experiments.
#[test]
fn the_catcher_refuses_an_uncertified_ds_whatever_its_file_says() {
    let root = env!("CARGO_MANIFEST_DIR");
    let demos = Demos::read_csv(std::path::Path::new(&format!("{root}/data/catch_demos.csv"))).unwrap();
    let params = SedsParams {
        components: Components::Fixed(1),
        seed: 0,
        ..SedsParams::default()
    };
    let (ds, _) = fit(&demos.relative_to_end(), &params).unwrap();
    let mut file = catchds_controller::model::DsFile::from_ds(&ds, None);
    let d = file.dim;
    for m in &mut file.means {
        for v in &mut m[d..] {
            *v = -*v;
        }
    }
    for c in &mut file.covariances {
        for i in 0..2 * d {
            for j in 0..2 * d {
                if (i < d) != (j < d) {
                    c[i][j] = -c[i][j];
                }
            }
        }
    }
    file.method = catchds_controller::learning::Method::Gmr;
    let unstable = file
        .into_ds("unstable.json")
        .expect("a gmr file is not judged on load");
    let mut m = models();
    m.ds = TimedDs::new(&unstable).unwrap();
    let err = Catcher::new(&Robot::default(), m.clone(), CatcherConfig::default()).unwrap_err();
    assert!(matches!(err, CatcherError::Uncertified(_)), "{err}");
    assert!(err.to_string().contains("--allow-uncertified"), "{err}");
    assert!(Catcher::new_uncertified(&Robot::default(), m, CatcherConfig::default()).is_ok());
}

/// Phases of one catcher ticked at 50 Hz with an ideal arm (the joints read the last
/// command) while `throws` fly one after the other, `gap_s` apart, from t = 1000 s.
fn in_a_row(throws: &[catchds_controller::object::Throw], gap_s: f64) -> Vec<(f64, Phase)> {
    in_a_row_from(throws, gap_s, 1000.0)
}

/// [`in_a_row`] from `t0`.
fn in_a_row_from(throws: &[catchds_controller::object::Throw], gap_s: f64, t0: f64) -> Vec<(f64, Phase)> {
    use catchds_schemas::messages::JointState;
    let mut c = Catcher::new(&Robot::default(), models(), CatcherConfig::default()).unwrap();
    let mut obs: Vec<BallObservation> = Vec::new();
    let mut start = t0;
    for th in throws {
        for (t, p) in th.t_s.iter().zip(&th.position_m) {
            obs.push(BallObservation::new(start + t - th.t_s[0], [p.x, p.y, p.z]));
        }
        start += th.t_s.last().unwrap() - th.t_s[0] + gap_s;
    }
    let mut q = [0.0; 16];
    q[..7].copy_from_slice(&c.rest().as_slice()[3..]);
    let mut phases = Vec::new();
    let mut k = 0;
    for i in 0..((start - t0 + 1.0) / 0.02) as usize {
        let now = t0 - 1.0 + 0.02 * i as f64;
        c.observe_joints(&JointState::new(now, q, [0.0; 16])).unwrap();
        // 1 µs: above the spacing of doubles near Unix time (2.4e-7 s).
        while k < obs.len() && obs[k].stamp_s <= now + 1e-6 {
            c.observe_ball(&obs[k], now).unwrap();
            k += 1;
        }
        let out = c.tick(now);
        q = out.command;
        phases.push((now, out.phase));
    }
    phases
}

/// The times the catcher started to close the hand.
fn closes(phases: &[(f64, Phase)]) -> Vec<f64> {
    phases
        .windows(2)
        .filter(|w| w[1].1 == Phase::Close && w[0].1 != Phase::Close)
        .map(|w| w[1].0)
        .collect()
}

/// Regression: on the robot there is no episode reset between throws, and a fall left over
/// from the first flight, seen turning at the start of the second, made the launch height
/// the floor: every throw after the first was rejected as out of reach.
#[test]
fn throws_one_after_another_are_each_caught_as_if_alone() {
    let root = env!("CARGO_MANIFEST_DIR");
    let throws = Throws::load(std::path::Path::new(&format!("{root}/data/throws.csv"))).unwrap();
    let alone: Vec<usize> = throws.throws[..3]
        .iter()
        .map(|th| closes(&in_a_row(std::slice::from_ref(th), 3.0)).len())
        .collect();
    assert_eq!(
        alone,
        [1, 1, 1],
        "each of the first three shipped throws is caught alone"
    );
    let row = closes(&in_a_row(&throws.throws[..3], 3.0));
    assert_eq!(row.len(), 3, "closed at {row:?}");
}

/// A robot's clock is Unix time (about 1.77e9 s, doubles 2.4e-7 s apart): the catcher plans
/// on it as on a clock that starts near 0.
#[test]
fn the_catcher_catches_on_unix_time_as_on_a_clock_from_zero() {
    let root = env!("CARGO_MANIFEST_DIR");
    let throws = Throws::load(std::path::Path::new(&format!("{root}/data/throws.csv"))).unwrap();
    let near = closes(&in_a_row_from(&throws.throws[..3], 3.0, 100.0));
    let unix = closes(&in_a_row_from(&throws.throws[..3], 3.0, 1.7665e9));
    assert_eq!(near.len(), 3);
    assert_eq!(unix.len(), near.len());
    for (a, b) in near.iter().zip(&unix) {
        assert!(
            ((a - 100.0) - (b - 1.7665e9)).abs() < 0.021,
            "closed at {a} vs {b}: more than a tick apart"
        );
    }
}
