#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Scenarios: the built-ins parse and validate, bad files get
//! typed errors naming what is wrong, and the three scenes do what the paper's experiments
//! do (throws partly out of reach, a ball rolling off a slope through the workspace, a
//! ball bouncing on a wire that never reaches the ground).

mod common;

use catchds_controller::arm::{ReachConfig, ReachModel};
use catchds_physics::ball::{BallState, rk4_flight};
use catchds_physics::{
    EpisodeConfig, SCENE_STREAM, Scenario, ScenarioError, Scene, SceneInit, Sim, SlopeScene, ThrowScene,
    WireScene, WorldConfig,
};
use catchds_robot::ArmVersion;
use catchds_robot::Robot;
use catchds_robot::kinematics::ArmKinematics;
use catchds_robot::rng::Rng;
use catchds_schemas::messages::Outcome;
use nalgebra::Vector3;

#[test]
fn the_built_ins_parse_validate_and_write_out_the_documented_defaults() {
    assert_eq!(Scenario::builtin_names(), &["throw", "slope", "wire"]);
    for name in Scenario::builtin_names() {
        let s = Scenario::builtin(name).unwrap();
        s.validate().unwrap();
        assert_eq!(s.name, *name);
        assert_eq!(s.scene.kind(), *name);
        assert_eq!(s.world, WorldConfig::default());
        let expected = match *name {
            "throw" => Scene::Throw(ThrowScene::default()),
            "slope" => Scene::Slope(SlopeScene::default()),
            _ => Scene::Wire(WireScene::default()),
        };
        assert_eq!(s.scene, expected, "{name}: the file's values are the defaults");
        let e = EpisodeConfig {
            max_duration_s: s.episode.max_duration_s,
            ..EpisodeConfig::default()
        };
        assert_eq!(s.episode, e);
        assert_eq!(s.max_duration_s(), s.scene.default_max_duration_s());
    }
    let d: Vec<f64> = ["throw", "slope", "wire"]
        .iter()
        .map(|n| Scenario::builtin(n).unwrap().max_duration_s())
        .collect();
    assert_eq!(d, [3.0, 6.0, 8.0]);
}

#[test]
fn a_minimal_file_gets_the_defaults() {
    let s = Scenario::from_toml("mini", "[scene]\nkind = \"slope\"\n").unwrap();
    assert_eq!(s.scene, Scene::Slope(SlopeScene::default()));
    assert_eq!(s.max_duration_s(), 6.0);
    let s = Scenario::from_toml(
        "tweak",
        "[scene]\nkind = \"throw\"\noutside_fraction = 0.0\n[world.ball]\ndrag_coefficient = 0.0\n[sensors]\nnoise_std_m = 0.01\n",
    )
    .unwrap();
    match &s.scene {
        Scene::Throw(t) => assert_eq!(t.outside_fraction, 0.0),
        other => panic!("{other:?}"),
    }
    assert_eq!(s.world.ball.drag_coefficient, 0.0);
    assert_eq!(s.sensors.noise_std_m, 0.01);
}

fn parse_error(text: &str) -> String {
    match Scenario::from_toml("bad", text) {
        Err(ScenarioError::Parse { name, message }) => {
            assert_eq!(name, "bad");
            message
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn unknown_fields_are_refused_with_a_message_naming_them() {
    let m = parse_error("[scene]\nkind = \"throw\"\nspeed_m_s = 5.0\n");
    assert!(m.contains("speed_m_s"), "{m}");
    let m = parse_error("[scene]\nkind = \"wire\"\n[sensors]\nnoise = 0.01\n");
    assert!(m.contains("noise"), "{m}");
    let m = parse_error("name = \"x\"\n[scene]\nkind = \"wire\"\n");
    assert!(m.contains("name"), "{m}");
    let m = parse_error("[scene]\nkind = \"juggle\"\n");
    assert!(m.contains("juggle"), "{m}");
    let m = parse_error("[episode]\nhold_s = 0.5\n");
    assert!(m.contains("scene"), "a missing scene must be named: {m}");
    let m = parse_error("[scene]\nkind = \"throw\"\n[world.ball]\nradius = 0.03\n");
    assert!(m.contains("radius"), "{m}");
}

#[test]
fn an_unknown_built_in_is_a_typed_error_listing_the_known_ones() {
    let e = Scenario::builtin("juggle").unwrap_err();
    assert_eq!(
        e,
        ScenarioError::UnknownBuiltin {
            name: "juggle".into(),
            known: "throw, slope, wire".into()
        }
    );
    assert!(e.to_string().contains("throw, slope, wire"), "{e}");
}

#[test]
fn out_of_range_values_are_refused_naming_the_field() {
    let field = |text: &str| match Scenario::from_toml("v", text) {
        Err(ScenarioError::Invalid { field, .. }) => field,
        other => panic!("expected an invalid-value error, got {other:?}"),
    };
    assert_eq!(
        field("[scene]\nkind = \"throw\"\nflight_time_s = [1.0, 0.5]\n"),
        "scene.flight_time_s"
    );
    assert_eq!(
        field("[scene]\nkind = \"throw\"\noutside_fraction = 1.5\n"),
        "scene.outside_fraction"
    );
    assert_eq!(
        field("[scene]\nkind = \"slope\"\nangle_deg = 90.0\n"),
        "scene.angle_deg"
    );
    assert_eq!(
        field("[scene]\nkind = \"wire\"\nrope_length_m = -1.0\n"),
        "scene.rope_length_m"
    );
    assert_eq!(
        field("[scene]\nkind = \"wire\"\n[sensors]\nrate_hz = 30.0\n"),
        "sensors.rate_hz"
    );
    assert_eq!(
        field("[scene]\nkind = \"wire\"\n[episode]\nrelease_closure = 0.9\n"),
        "episode.release_closure"
    );
    match Scenario::from_toml("w", "[scene]\nkind = \"wire\"\n[world.ball]\nmass_kg = 0.0\n") {
        Err(ScenarioError::World { .. }) => {}
        other => panic!("{other:?}"),
    }
    // Sim::new refuses an invalid scenario too (it may have been edited after parsing).
    let mut s = Scenario::builtin("wire").unwrap();
    s.episode.hold_s = f64::NAN;
    assert!(Sim::new(&Robot::default(), &s, 1).is_err());
}

#[test]
fn load_names_the_scenario_after_the_file_and_errors_name_the_file() {
    let dir = common::scratch("scenario-test");
    let good = dir.join("gentle_wire.toml");
    std::fs::write(&good, "[scene]\nkind = \"wire\"\namplitude_m = [0.01, 0.02]\n").unwrap();
    let s = Scenario::load(&good).unwrap();
    assert_eq!(s.name, "gentle_wire");
    let bad = dir.join("typo.toml");
    std::fs::write(&bad, "[scene]\nkind = \"wire\"\namplitud_m = [0.01, 0.02]\n").unwrap();
    match Scenario::load(&bad) {
        Err(ScenarioError::File { path, message }) => {
            assert!(path.ends_with("typo.toml"), "{path}");
            assert!(message.contains("amplitud_m"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    match Scenario::load(dir.join("missing.toml")) {
        Err(e @ ScenarioError::File { .. }) => assert!(e.to_string().contains("missing.toml"), "{e}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_same_seed_gives_the_same_initial_conditions_bit_for_bit() {
    for name in Scenario::builtin_names() {
        let s = Scenario::builtin(name).unwrap();
        let a = Sim::new(&Robot::default(), &s, 42).unwrap();
        let b = Sim::new(&Robot::default(), &s, 42).unwrap();
        let c = Sim::new(&Robot::default(), &s, 43).unwrap();
        assert_eq!(a.scene_init(), b.scene_init(), "{name}");
        assert_ne!(a.scene_init(), c.scene_init(), "{name}");
        let (pa, pb) = (a.true_ball(), b.true_ball());
        assert_eq!(pa.position_m.map(f64::to_bits), pb.position_m.map(f64::to_bits));
    }
}

#[test]
fn throws_come_from_3_m_and_the_configured_fraction_is_aimed_out_of_reach() {
    let kin = ArmKinematics::icub(ArmVersion::V2);
    let reach = ReachModel::build(&kin, &ReachConfig::default()).unwrap();
    let scene = ThrowScene::default();
    let world = WorldConfig::default();
    let g = Vector3::new(0.0, 0.0, -world.gravity_m_s2);
    let n = 1000;
    let (mut outside, mut min_inside_margin, mut max_outside_margin) = (0, f64::INFINITY, f64::NEG_INFINITY);
    let (mut vmin, mut vmax) = (f64::INFINITY, 0.0f64);
    for seed in 0..n {
        let t = scene.sample(&world, &mut Rng::new(seed).fork(SCENE_STREAM));
        assert!((-3.2..=-2.8).contains(&t.release_m.x));
        assert!((0.6..=1.0).contains(&t.flight_time_s));
        let margin = reach.query(&t.aim_m, None).margin_m;
        if t.aimed_outside {
            outside += 1;
            max_outside_margin = max_outside_margin.max(margin);
        } else {
            min_inside_margin = min_inside_margin.min(margin);
        }
        let v = t.velocity_m_s.norm();
        (vmin, vmax) = (vmin.min(v), vmax.max(v));
        if seed < 50 {
            // The solved velocity reaches the aim with drag.
            let end = rk4_flight(
                BallState {
                    position_m: t.release_m,
                    velocity_m_s: t.velocity_m_s,
                },
                &g,
                world.ball.drag_per_mass(),
                1e-4,
                (t.flight_time_s / 1e-4).round() as usize,
            );
            assert!(
                (end.position_m - t.aim_m).norm() < 2e-3,
                "seed {seed}: misses by {}",
                (end.position_m - t.aim_m).norm()
            );
        }
    }
    let frac = outside as f64 / n as f64;
    println!(
        "throws: {frac:.3} aimed out of reach; inside margin ≥ {min_inside_margin:.3} m, outside margin ≤ {max_outside_margin:.3} m; speed {vmin:.2}–{vmax:.2} m/s"
    );
    assert!((frac - 0.3).abs() < 0.045, "fraction aimed outside {frac}");
    assert!(
        min_inside_margin > 0.0,
        "an in-reach aim is out of reach (margin {min_inside_margin} m)"
    );
    assert!(
        max_outside_margin < -0.1,
        "an out-of-reach aim is within reach (margin {max_outside_margin} m)"
    );
    assert!(vmin > 2.5 && vmax < 7.5, "speeds {vmin}–{vmax} m/s");
    // A scenario without out-of-reach throws has none.
    let all_in = ThrowScene {
        outside_fraction: 0.0,
        ..ThrowScene::default()
    };
    assert!((0..200).all(|s| !all_in.sample(&world, &mut Rng::new(s)).aimed_outside));
}

#[test]
fn a_thrown_ball_flies_through_its_aim_point() {
    // With the arm at rest, aims beside the resting hand are reached within 1 cm.
    let s = Scenario::builtin("throw").unwrap();
    let mut checked = 0;
    for seed in 0..20 {
        let mut sim = Sim::new(&Robot::default(), &s, seed).unwrap();
        let SceneInit::Throw(t) = *sim.scene_init() else {
            panic!("not a throw")
        };
        let palm = sim.world().palm_pose().position_m;
        if (t.aim_m - palm).norm() < 0.15 {
            continue; // the hand would be in the way
        }
        let hold = sim.hold_command();
        let mut closest = f64::INFINITY;
        let mut prev = sim.true_ball().position_m;
        while sim.time_s() < t.flight_time_s + 0.1 {
            sim.step_control(&hold).unwrap();
            // Distance from the aim to the chord between 20 ms samples (the arc is within
            // g·dt²/8 = 0.5 mm of it).
            let p = sim.true_ball().position_m;
            let d = p - prev;
            let s = ((t.aim_m - prev).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            closest = closest.min((prev + d * s - t.aim_m).norm());
            prev = p;
        }
        assert!(closest < 0.01, "seed {seed}: passes {closest} m from the aim");
        checked += 1;
    }
    assert!(checked >= 5);
}

#[test]
fn the_slope_ball_rolls_off_the_edge_and_falls_through_the_workspace() {
    let s = Scenario::builtin("slope").unwrap();
    let Scene::Slope(slope) = &s.scene else { panic!() };
    let mut through = 0;
    for seed in 0..10 {
        let mut sim = Sim::new(&Robot::default(), &s, seed).unwrap();
        let SceneInit::Slope(layout) = sim.scene_init().clone() else {
            panic!()
        };
        assert_eq!(layout.obstacles.len(), slope.obstacles, "seed {seed}");
        for (i, (a, ra)) in layout.obstacles.iter().enumerate() {
            assert!((a.y - slope.edge_m[1]).abs() + ra + slope.obstacle_gap_m <= 0.5 * slope.width_m + 1e-12);
            for (b, rb) in &layout.obstacles[i + 1..] {
                assert!((a - b).norm() - ra - rb >= slope.obstacle_gap_m);
            }
        }
        // Park the arm out of the way (hanging down) so the ball falls freely.
        let mut cmd = sim.hold_command();
        cmd[..7].copy_from_slice(&[0.0, 0.3, 0.0, 0.3, 0.0, 0.0, 0.0]);
        let mut in_ws = false;
        let mut left_edge = false;
        while sim.outcome().is_none() {
            sim.step_control(&cmd).unwrap();
            let p = sim.true_ball().position_m;
            left_edge |= p.x > slope.edge_m[0] + 0.05;
            in_ws |= p.x > -0.45 && p.x < -0.05 && p.y > 0.0 && p.y < 0.45 && p.z > -0.2 && p.z < 0.35;
        }
        let end = sim.outcome().unwrap();
        assert!(left_edge, "seed {seed}: the ball never rolled off ({end:?})");
        assert_eq!(end.reason, "ball hit the ground", "seed {seed}");
        assert!(
            end.time_s > 0.8 && end.time_s < 5.0,
            "seed {seed}: {} s",
            end.time_s
        );
        through += in_ws as usize;
    }
    println!("slope: {through}/10 balls fell through the workspace box");
    assert!(through >= 6, "only {through}/10 balls fell through the workspace");
}

#[test]
fn the_wire_ball_bounces_in_reach_and_never_reaches_the_ground() {
    let s = Scenario::builtin("wire").unwrap();
    let Scene::Wire(wire) = &s.scene else { panic!() };
    for seed in 0..3 {
        let mut sim = Sim::new(&Robot::default(), &s, seed).unwrap();
        // Arm hanging down, out of the way.
        let mut cmd = sim.hold_command();
        cmd[..7].copy_from_slice(&[0.0, 0.3, 0.0, 0.3, 0.0, 0.0, 0.0]);
        let (mut slack, mut taut, mut zmin, mut zmax) = (0, 0, f64::INFINITY, f64::NEG_INFINITY);
        let mut sway: f64 = 0.0;
        while sim.outcome().is_none() {
            sim.step_control(&cmd).unwrap();
            let p = sim.true_ball().position_m;
            let a = sim.anchor_position().expect("anchor");
            let d = (a - p).norm();
            assert!(
                d < wire.rope_length_m + 0.01,
                "seed {seed}: rope stretched to {d} m"
            );
            if d < wire.rope_length_m - 0.01 {
                slack += 1;
            } else {
                taut += 1;
            }
            (zmin, zmax) = (zmin.min(p.z), zmax.max(p.z));
            sway = sway
                .max((p.x - wire.anchor_m[0]).abs())
                .max((p.y - wire.anchor_m[1]).abs());
        }
        let end = sim.outcome().unwrap();
        println!(
            "wire seed {seed}: z {zmin:.3}..{zmax:.3} m, sway {sway:.3} m, slack {slack} / taut {taut} periods, {end:?}"
        );
        assert!(
            sway < 0.2,
            "seed {seed}: the ball swung {sway} m away from under the anchor"
        );
        assert_eq!(end.outcome, Outcome::Missed);
        assert_eq!(end.reason, "time limit of 8 s reached");
        assert!(sim.on_wire());
        assert!(
            slack > 5 && taut > 50,
            "seed {seed}: the ball should fly (slack rope) and hang (taut)"
        );
        assert!(zmax - zmin > 0.08, "seed {seed}: bounces only {} m", zmax - zmin);
        assert!(zmin > 0.0, "seed {seed}: the ball sank to {zmin} m");
    }
}
