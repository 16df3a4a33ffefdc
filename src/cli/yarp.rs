//! `catchds yarp`: the robot's YARP network behind the Zenoh keys
//! ([`catchds_yarp::adapter`]), and `catchds yarp tracker`, a ball-tracker stand-in that
//! plays recorded throws on a YARP port (for the test robot of `scripts/yarp_robot.sh`).

use catchds_robot::Robot;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use catchds_controller::object::Throws;
use catchds_schemas::keys::RobotName;
use catchds_yarp::adapter::{self, AdapterConfig, AdapterStats, BallFormat};
use catchds_yarp::bottle::Value;
use catchds_yarp::name::NameServer;
use catchds_yarp::port::OutputPort;
use catchds_yarp::wire::Envelope;

use super::ZenohArgs;

/// `catchds yarp`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct YarpArgs {
    #[command(subcommand)]
    command: Option<YarpCommand>,
    #[command(flatten)]
    adapter: AdapterArgs,
}

#[derive(Debug, clap::Subcommand)]
enum YarpCommand {
    /// A ball-tracker stand-in: plays recorded throws (CSV throw,t,x,y,z, root frame,
    /// metres) on a YARP port as `x y z` Bottles stamped by their envelope.
    Tracker(TrackerArgs),
}

/// Where YARP's name server is.
#[derive(Debug, Clone, clap::Args)]
struct NameServerArgs {
    /// The YARP name server, HOST:PORT [default: what YARP's yarp.conf says, in
    /// $YARP_CONFIG_HOME or ~/.config/yarp].
    #[arg(long = "yarp-name-server", value_name = "HOST:PORT")]
    name_server: Option<String>,
}

impl NameServerArgs {
    fn locate(&self) -> anyhow::Result<NameServer> {
        NameServer::locate(self.name_server.as_deref()).map_err(anyhow::Error::from)
    }
}

#[derive(Debug, clap::Args)]
struct AdapterArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    #[command(flatten)]
    name_server: NameServerArgs,
    /// The `{robot}` key segment the adapter serves.
    #[arg(long, default_value = "icub")]
    robot: String,
    /// The robot's YARP prefix: the boards are `{prefix}/right_arm` and `{prefix}/torso`.
    #[arg(long = "yarp-prefix", default_value = "/icub")]
    prefix: String,
    /// The YARP port carrying the ball's position, e.g. /pf3dTracker/data:o [default: none,
    /// no ball observations].
    #[arg(long = "ball-port", value_name = "PORT")]
    ball_port: Option<String>,
    /// Indices of x, y, z in the ball port's Bottle.
    #[arg(
        long = "ball-fields",
        value_name = "X,Y,Z",
        value_delimiter = ',',
        default_value = "0,1,2"
    )]
    ball_fields: Vec<usize>,
    /// Factor from the ball port's unit to metres (0.001 for millimetres).
    #[arg(long = "ball-scale", default_value_t = 1.0, allow_negative_numbers = true)]
    ball_scale: f64,
    /// Index of a field that is 0 when the tracker does not see the ball [default: none].
    #[arg(long = "ball-visible-field")]
    ball_visible: Option<usize>,
    /// Fastest an arm joint's reference may move [deg/s].
    #[arg(
        long = "max-speed",
        default_value_t = 150.0,
        value_name = "DEG_PER_S",
        allow_negative_numbers = true
    )]
    max_speed: f64,
    /// Hold the arm when no command has come for this long [ms].
    #[arg(long = "watchdog-ms", default_value_t = 100)]
    watchdog_ms: u64,
    /// Do not read the torso board.
    #[arg(long = "no-torso")]
    no_torso: bool,
}

#[derive(Debug, clap::Args)]
struct TrackerArgs {
    #[command(flatten)]
    name_server: NameServerArgs,
    /// The throws to play.
    #[arg(long, default_value = catchds::models::THROWS)]
    throws: PathBuf,
    /// The port to write them on.
    #[arg(long, default_value = "/pf3dTracker/data:o")]
    port: String,
    /// Seconds between two throws.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    gap: f64,
    /// How many throws to play [default: all in the file, once].
    #[arg(long)]
    count: Option<usize>,
    /// Play the file again and again.
    #[arg(long = "loop")]
    repeat: bool,
    /// Input port to connect to (repeatable); readers may also ask the port to connect.
    #[arg(long = "connect", value_name = "PORT")]
    connect: Vec<String>,
}

/// Runs `catchds yarp`.
pub fn yarp(args: YarpArgs, arm: &Robot) -> anyhow::Result<()> {
    match args.command {
        Some(YarpCommand::Tracker(t)) => tracker(t),
        None => run_adapter(args.adapter, arm),
    }
}

fn run_adapter(a: AdapterArgs, arm: &Robot) -> anyhow::Result<()> {
    let ns = a.name_server.locate()?;
    if a.watchdog_ms == 0 || a.watchdog_ms > 10_000 {
        bail!("--watchdog-ms {}: give 1 to 10000 ms", a.watchdog_ms);
    }
    if !(a.max_speed.is_finite() && a.max_speed > 0.0) {
        bail!("--max-speed {}: give a positive speed in deg/s", a.max_speed);
    }
    let [x, y, z] = a.ball_fields[..] else {
        bail!(
            "--ball-fields {:?}: give three indices, X,Y,Z (e.g. 0,1,2)",
            a.ball_fields
        );
    };
    if !(a.ball_scale.is_finite() && a.ball_scale > 0.0) {
        bail!("--ball-scale {}: give a positive factor to metres", a.ball_scale);
    }
    let cfg = AdapterConfig {
        robot: RobotName::new(&a.robot).map_err(anyhow::Error::from)?,
        arm: arm.clone(),
        prefix: a.prefix.clone(),
        ball_port: a.ball_port.clone(),
        ball_format: BallFormat {
            fields: [x, y, z],
            scale_to_m: a.ball_scale,
            visible_field: a.ball_visible,
        },
        max_speed_deg_s: a.max_speed,
        watchdog: Duration::from_millis(a.watchdog_ms),
        torso: !a.no_torso,
    };
    tracing::info!(name_server = %ns.addr(), prefix = a.prefix.as_str(), "YARP name server");
    let rt = catchds::net::runtime()?;
    let session = rt.block_on(a.zenoh.open())?;
    let stats = Arc::new(AdapterStats::default());
    let handle = rt.handle().clone();
    adapter::run(&session, &ns, &cfg, stats.clone(), move || {
        handle.block_on(catchds::net::shutdown_signal());
    })?;
    eprintln!("yarp: {}", stats.summary());
    rt.block_on(async { session.close().await })
        .map_err(catchds::net::zenoh_error)?;
    Ok(())
}

fn tracker(a: TrackerArgs) -> anyhow::Result<()> {
    if !(a.gap.is_finite() && a.gap >= 0.0) {
        bail!("--gap {}: give seconds", a.gap);
    }
    let throws = Throws::load(&a.throws).with_context(|| format!("reading {}", a.throws.display()))?;
    if throws.is_empty() {
        bail!("{} holds no throws", a.throws.display());
    }
    let ns = a.name_server.locate()?;
    let port = OutputPort::open(&ns, &a.port).with_context(|| format!("opening {}", a.port))?;
    for input in &a.connect {
        port.connect_to(input)
            .with_context(|| format!("connecting {} to {input}", a.port))?;
    }
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let stop = stop.clone();
        std::thread::spawn(move || {
            if let Ok(rt) = tokio::runtime::Builder::new_current_thread().enable_all().build() {
                rt.block_on(catchds::net::shutdown_signal());
            }
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
        });
    }
    let stopped = || stop.load(std::sync::atomic::Ordering::Relaxed);
    let count = a.count.unwrap_or(throws.len());
    eprintln!(
        "tracker: {} on {}, {count} throws from {}",
        a.port,
        ns.addr(),
        a.throws.display()
    );
    let mut seq = 0i64;
    let mut played = 0usize;
    'outer: loop {
        for th in throws.throws.iter().cycle().take(count) {
            // Wait for a reader, re-registering if the name server restarted.
            let mut waited = Instant::now();
            while port.connections() == 0 {
                if stopped() {
                    break 'outer;
                }
                if waited.elapsed() > Duration::from_millis(500) {
                    let _ = port.reregister();
                    waited = Instant::now();
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let start = Instant::now();
            let t0 = th.t_s[0];
            for (t, p) in th.t_s.iter().zip(&th.position_m) {
                let due = start + Duration::from_secs_f64(t - t0);
                if let Some(w) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(w);
                }
                if stopped() {
                    break 'outer;
                }
                seq += 1;
                let env = Envelope {
                    count: seq,
                    time_s: adapter::unix_now_s(),
                };
                port.write(
                    &[Value::Float64(p.x), Value::Float64(p.y), Value::Float64(p.z)],
                    Some(env),
                );
            }
            played += 1;
            eprintln!(
                "tracker: throw {} played ({} points, {played} in all)",
                th.id,
                th.len()
            );
            let until = Instant::now() + Duration::from_secs_f64(a.gap);
            while Instant::now() < until {
                if stopped() {
                    break 'outer;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        if !a.repeat {
            break;
        }
    }
    eprintln!("tracker: {played} throws played");
    Ok(())
}
