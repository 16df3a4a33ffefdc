//! Prints what `catchds_physics::bench_steps` measures: `cargo run -p catchds-physics
//! --release --example bench_steps [SECONDS [SOLVER_ITERATIONS]]` (defaults: 20 s of simulated
//! time, the default configuration's iterations).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: f64 = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 20.0,
    };
    let mut config = catchds_physics::WorldConfig::default();
    if let Some(s) = std::env::args().nth(2) {
        config.solver_iterations = s.parse()?;
    }
    let r = catchds_physics::bench_steps(&catchds_robot::Robot::default(), config, seconds)?;
    println!(
        "{{\"realtime_factor\": {:.1}, \"step_us_median\": {:.2}, \"step_us_p99\": {:.2}, \"bodies\": {}, \"contacts_max\": {}, \"periods\": {}}}",
        r.realtime_factor, r.step_us_median, r.step_us_p99, r.bodies, r.contacts_max, r.periods
    );
    Ok(())
}
