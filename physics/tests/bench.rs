#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The benchmark functions run and report sane structure (timings are not asserted: the
//! machines are shared; `cargo run --release --example bench_physics` prints them).

use catchds_physics::{Scenario, bench_breakdown, bench_scenario};

#[test]
fn the_breakdown_and_the_scenario_benchmarks_run() {
    let robot = catchds_robot::Robot::default();
    let parts = bench_breakdown(&robot, 0.2).unwrap();
    let names: Vec<&str> = parts.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "arm multibody",
            "arm + fingers (awake)",
            "arm + fingers (asleep: ball away)",
            "arm + fingers + ball (throw scene)"
        ]
    );
    let bodies: Vec<usize> = parts.iter().map(|(_, r)| r.bodies).collect();
    assert_eq!(bodies, [9, 19, 19, 19]);
    for (name, r) in &parts {
        assert_eq!(r.periods, 10, "{name}");
        assert!(
            r.step_us_median > 0.0 && r.step_us_p99 >= r.step_us_median && r.realtime_factor > 0.0,
            "{name}: {r:?}"
        );
    }
    let wire = bench_scenario(&robot, &Scenario::builtin("wire").unwrap(), 1, 0.2).unwrap();
    assert_eq!(wire.bodies, 20, "the wire's anchor is a body");
}
