//! `catchds record demos`: catching demonstrations ξ = [x; o; ρ], either the synthetic
//! human-like ones (`catchds_controller::learning`), or, with `--from-keys`, recorded from
//! a robot's `right_arm/state` while a person moves its arm (on the iCub, in its compliant
//! mode, through `catchds yarp`).
//! (the recorder is [`catchds::record`], which says how the stream is split).
//!
//! Also `catchds record throws`: ball throws observed in a scene, arm at rest.

use catchds_robot::Robot;
use std::io::BufRead as _;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, bail};
use catchds::record::{Recorder, Split};
use catchds::scenes::load as load_scenario;
use catchds::throws::record_many;
use catchds_controller::learning::{self, Demos};
use catchds_robot::ArmVersion;
use catchds_schemas::codec;
use catchds_schemas::keys::{self, RobotName};
use catchds_schemas::messages::JointState;

use super::ZenohArgs;

/// Arguments of `catchds record demos`.
#[derive(Debug, clap::Args)]
pub struct RecordDemosArgs {
    /// Number of demonstrations [default: 40 synthetic ones (the paper recorded 40); from
    /// the keys, until Ctrl-C].
    #[arg(long)]
    count: Option<usize>,
    /// Seed: the same seed gives the same file, byte for byte (synthetic only).
    #[arg(long, default_value_t = 2010)]
    seed: u64,
    /// iCub arm version of the kinematics: v1, v2 or v3 (ignored with --robot-description).
    #[arg(long, default_value = "v2")]
    pub version: ArmVersion,
    /// CSV to write (`demo,t,x,y,z,ox,oy,oz,rho`).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Record from `catchds/{robot}/right_arm/state` instead of generating.
    #[arg(long = "from-keys")]
    from_keys: bool,
    /// The `{robot}` key segment to record from.
    #[arg(long, default_value = "icub")]
    robot: String,
    /// How to split the stream into demonstrations.
    #[arg(long, value_enum, default_value_t = Split::Rest)]
    split: Split,
    /// A demonstration starts when the palm moves faster than this [m/s].
    #[arg(long = "move-speed", default_value_t = 0.05)]
    move_speed: f64,
    /// ... and ends when it has stayed slower than half of it this long [s].
    #[arg(long = "rest-s", default_value_t = 0.3)]
    rest_s: f64,
    /// Stop recording after this many seconds [default: no limit].
    #[arg(long = "max-s")]
    max_s: Option<f64>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Runs `catchds record demos`.
pub fn record_demos(args: RecordDemosArgs, arm: &Robot) -> anyhow::Result<()> {
    catchds::outputs::file("--out", &args.out)?;
    if args.from_keys {
        return record_from_keys(args, arm);
    }
    let d = learning::generate(args.count.unwrap_or(40), args.seed, arm.kinematics())?;
    write(&args.out, &d)?;
    let durations: Vec<f64> = d.demos.iter().map(|m| m.duration()).collect();
    let (lo, hi) = durations
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    println!(
        "wrote {} synthetic catching demonstrations (seed {}, durations {:.2}–{:.2} s) to {}",
        d.demos.len(),
        args.seed,
        lo,
        hi,
        args.out.display()
    );
    Ok(())
}

fn write(out: &std::path::Path, d: &Demos) -> anyhow::Result<()> {
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(out, d.to_csv()).with_context(|| format!("writing {}", out.display()))
}

fn record_from_keys(args: RecordDemosArgs, arm: &Robot) -> anyhow::Result<()> {
    if !(args.move_speed.is_finite() && args.move_speed > 0.0) {
        bail!("--move-speed {}: give a speed in m/s", args.move_speed);
    }
    if !(args.rest_s.is_finite() && args.rest_s > 0.0) {
        bail!("--rest-s {}: give seconds", args.rest_s);
    }
    let robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    let mut rec = Recorder::new(arm, args.split, args.move_speed, args.rest_s);
    let count = args.count.unwrap_or(usize::MAX);
    let rt = catchds::net::runtime()?;
    let out = args.out.clone();
    rt.block_on(async {
        let session = args.zenoh.open().await?;
        let states = session
            .declare_subscriber(keys::joint_state(&robot))
            .await
            .map_err(catchds::net::zenoh_error)?;
        let (keys_tx, mut keys_rx) = tokio::sync::mpsc::unbounded_channel();
        if args.split == Split::Key {
            std::thread::spawn(move || {
                for line in std::io::stdin().lock().lines() {
                    if line.is_err() || keys_tx.send(()).is_err() {
                        break;
                    }
                }
            });
            eprintln!("record: press Enter to start a demonstration, Enter again to end it; Ctrl-C to stop");
        } else {
            eprintln!(
                "record: listening on {}; move the arm from rest to a catch and stop (faster than {} m/s starts a demonstration, {} s at rest ends it); Ctrl-C to stop",
                keys::joint_state(&robot),
                args.move_speed,
                args.rest_s
            );
        }
        let limit = tokio::time::sleep(Duration::from_secs_f64(args.max_s.unwrap_or(1e9).max(0.0)));
        let shutdown = catchds::net::shutdown_signal();
        tokio::pin!(limit, shutdown);
        let mut seen = 0u64;
        while rec.demos.len() < count {
            let done = tokio::select! {
                () = &mut shutdown => break,
                () = &mut limit => break,
                Some(()) = keys_rx.recv() => rec.toggle(),
                s = states.recv_async() => {
                    let Ok(s) = s else { break };
                    seen += 1;
                    match codec::decode::<JointState>(&s.payload().to_bytes()) {
                        Ok(js) => rec.push(&js).unwrap_or_else(|e| {
                            tracing::warn!("a joint state skipped: {e}");
                            false
                        }),
                        Err(e) => {
                            tracing::warn!("a joint state refused: {e}");
                            false
                        }
                    }
                }
            };
            if done && let Some(d) = rec.demos.last() {
                let travel = (0..3).map(|k| (d[d.len() - 1].1[k] - d[0].1[k]).powi(2)).sum::<f64>().sqrt();
                eprintln!(
                    "record: demonstration {}: {:.2} s, {} samples, the palm {:.2} m from where it started, ρ {:.2} → {:.2}",
                    rec.demos.len(),
                    d[d.len() - 1].0 - d[0].0,
                    d.len(),
                    travel,
                    d[0].1[6],
                    d[d.len() - 1].1[6]
                );
            }
        }
        if seen == 0 {
            tracing::warn!("no joint state arrived on {}", keys::joint_state(&robot));
        }
        session.close().await.map_err(catchds::net::zenoh_error)?;
        anyhow::Ok(())
    })?;
    if rec.demos.is_empty() {
        bail!("no demonstration recorded; nothing written to {}", out.display());
    }
    write(&out, &rec.to_demos())?;
    println!(
        "wrote {} demonstrations recorded from {} to {}",
        rec.demos.len(),
        keys::joint_state(&robot),
        out.display()
    );
    Ok(())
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

/// Runs `catchds record throws`.
pub fn record_throws(args: RecordThrowsArgs, arm: &Robot) -> anyhow::Result<()> {
    if args.count == 0 || args.count > 10_000 {
        bail!("--count {}: give 1..=10000 throws", args.count);
    }
    let scenario = load_scenario(&args.scenario)?;
    catchds::outputs::file("--out", &args.out)?;
    let (observed, _) = record_many(arm, &scenario, args.count, args.seed)?;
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
