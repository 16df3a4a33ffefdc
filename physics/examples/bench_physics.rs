//! Prints what `catchds_physics::{bench_breakdown, bench_scenario}` measure:
//! `cargo run -p catchds-physics --release --example bench_physics [SECONDS]` (default 20 s
//! of simulated time per line): the cost breakdown (arm, + fingers, + ball in the throw
//! scene), then each built-in scenario.

use catchds_physics::{BenchReport, Scenario, bench_breakdown, bench_scenario};

fn line(name: &str, r: &BenchReport) {
    println!(
        "{name:<40} {{\"realtime_factor\": {:.1}, \"step_us_median\": {:.2}, \"step_us_p99\": {:.2}, \"bodies\": {}, \"contacts_max\": {}, \"periods\": {}}}",
        r.realtime_factor, r.step_us_median, r.step_us_p99, r.bodies, r.contacts_max, r.periods
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: f64 = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 20.0,
    };
    let robot = catchds_robot::Robot::default();
    for (name, r) in bench_breakdown(&robot, seconds)? {
        line(&name, &r);
    }
    for name in Scenario::builtin_names() {
        let r = bench_scenario(&robot, &Scenario::builtin(name)?, 1, seconds)?;
        line(&format!("scenario {name}"), &r);
    }
    Ok(())
}
