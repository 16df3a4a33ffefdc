//! `catchds bench yarp`: the iCub adapter's figures against a real YARP test robot
//! ([`catchds_yarp::testbot`]): state latency and rate, command latency to the board's
//! encoders, a sustained 50 Hz stream (commands dropped, the adapter's memory), the
//! watchdog's hold time, and how soon state flows after yarpdev restarts.
//!
//! The robot's processes and `catchds yarp` are started here, on loopback; YARP binds
//! every interface, so run it in a network namespace (`make bench-yarp` does).
//! `fakeMotionControl` stamps its envelopes 0, so the adapter stamps each state when it
//! arrives and the state latency is measured from that stamp: the board-to-adapter leg
//! (loopback TCP) is not in it.

use catchds_robot::Robot;
use std::io::{BufRead as _, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use catchds_robot::stats::quantile;
use catchds_schemas::codec;
use catchds_schemas::keys::{self, RobotName};
use catchds_schemas::messages::{JointCommand, JointState};
use catchds_yarp::adapter::unix_now_s;
use catchds_yarp::board::Board;
use catchds_yarp::testbot::{self, Part, TestRobot};
use serde::Serialize;
use zenoh::Wait as _;

/// `catchds bench yarp`.
#[derive(Debug, clap::Args)]
pub struct BenchYarpArgs {
    /// The YARP build [default: $CATCHDS_YARP or ~/.cache/catchds/yarp, as `make yarp`].
    #[arg(long)]
    yarp: Option<PathBuf>,
    /// Seconds of the sustained 50 Hz command stream.
    #[arg(long, default_value_t = 600.0)]
    duration: f64,
    /// Command-latency probes.
    #[arg(long, default_value_t = 300)]
    probes: usize,
    /// Watchdog trials.
    #[arg(long = "watchdog-trials", default_value_t = 20)]
    watchdog_trials: usize,
    /// yarpdev restarts.
    #[arg(long, default_value_t = 5)]
    restarts: usize,
    /// Also write the report as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Percentiles of a sample, in milliseconds.
#[derive(Debug, Serialize)]
struct Millis {
    n: usize,
    p50: f64,
    p99: f64,
    max: f64,
}

impl Millis {
    fn of(samples_s: &[f64]) -> Self {
        let mut v: Vec<f64> = samples_s.iter().map(|s| s * 1e3).collect();
        v.sort_by(f64::total_cmp);
        Self {
            n: v.len(),
            p50: quantile(&v, 0.5),
            p99: quantile(&v, 0.99),
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }
}

impl std::fmt::Display for Millis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms (n = {})",
            self.p50, self.p99, self.max, self.n
        )
    }
}

#[derive(Debug, Serialize)]
struct Report {
    state_rate_hz: f64,
    state_latency: Millis,
    state_gap: Millis,
    command_to_encoders: Millis,
    command_to_state: Millis,
    sustained_s: f64,
    sustained_published: u64,
    published_total: u64,
    sent_to_board_total: u64,
    adapter_rss_kib: Vec<u64>,
    watchdog_hold_after_last_command: Millis,
    state_after_yarpdev_restart: Millis,
    state_after_yarpdev_spawn: Millis,
    adapter_summary: String,
}

/// The adapter as a child process; its log lines are read as they come, with their time.
struct Adapter {
    child: Child,
    lines: Arc<Mutex<Vec<(Instant, String)>>>,
}

impl Adapter {
    fn spawn(ns: &str, config: &std::path::Path, robot: &std::path::Path) -> anyhow::Result<Self> {
        let exe = std::env::current_exe().context("finding this binary")?;
        let mut child = Command::new(exe)
            .args(["yarp", "--yarp-name-server", ns, "--zenoh-config"])
            .arg(config)
            .arg("--robot-description")
            .arg(robot)
            .env("RUST_LOG", "info,zenoh=warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .context("starting catchds yarp")?;
        let lines: Arc<Mutex<Vec<(Instant, String)>>> = Arc::default();
        let err = child.stderr.take().context("its stderr")?;
        let l2 = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                l2.lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((Instant::now(), line));
            }
        });
        Ok(Self { child, lines })
    }

    fn wait_line(&self, what: &str, after: usize, timeout: Duration) -> anyhow::Result<(usize, Instant)> {
        let deadline = Instant::now() + timeout;
        loop {
            {
                let l = self.lines.lock().unwrap_or_else(|e| e.into_inner());
                if let Some(i) = l.iter().skip(after).position(|(_, s)| s.contains(what)) {
                    return Ok((after + i, l[after + i].0));
                }
            }
            if Instant::now() > deadline {
                bail!("catchds yarp never logged {what:?}");
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn line_count(&self) -> usize {
        self.lines.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    fn rss_kib(&self) -> u64 {
        std::fs::read_to_string(format!("/proc/{}/status", self.child.id()))
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("VmRSS:"))
                    .and_then(|l| l.split_whitespace().nth(1).and_then(|n| n.parse().ok()))
            })
            .unwrap_or(0)
    }

    /// SIGTERM; returns the commands it sent to the board, from its summary line.
    fn stop(mut self) -> anyhow::Result<(u64, String)> {
        let pid = self.child.id().to_string();
        Command::new("kill").args(["-TERM", &pid]).status()?;
        self.child.wait()?;
        std::thread::sleep(Duration::from_millis(100));
        let l = self.lines.lock().unwrap_or_else(|e| e.into_inner());
        let summary = l
            .iter()
            .find(|(_, s)| s.starts_with("yarp: "))
            .map(|(_, s)| s.clone())
            .context("no summary line from catchds yarp")?;
        let n = summary
            .split(" commands (")
            .next()
            .and_then(|head| head.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .with_context(|| format!("reading {summary:?}"))?;
        Ok((n, summary))
    }
}

impl Drop for Adapter {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

type States = Arc<Mutex<Vec<(f64, JointState)>>>;

fn latest(states: &States) -> Option<JointState> {
    states
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .last()
        .map(|(_, s)| s.clone())
}

/// Runs `catchds bench yarp`.
pub fn bench_yarp(a: BenchYarpArgs, arm: &Robot) -> anyhow::Result<()> {
    if !(a.duration.is_finite() && a.duration >= 1.0) {
        bail!("--duration {}: give at least 1 s", a.duration);
    }
    let dir = a.yarp.clone().unwrap_or_else(testbot::default_dir);
    let work = std::env::temp_dir().join(format!("catchds-bench-yarp-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let mut robot = TestRobot::start(&dir, &work, "/icub")?;
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0")?;
        l.local_addr()?.port()
    };
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let config = work.join("zenoh.json5");
    std::fs::write(
        &config,
        format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [\"{endpoint}\"] }}, scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }} }}"
        ),
    )?;
    // The adapter clamps into the same robot's limits as this benchmark's home posture.
    let description = work.join("robot.json");
    std::fs::write(&description, serde_json::to_string(arm.description())?)?;
    let ns = robot.name_server_addr().to_string();
    let adapter = Adapter::spawn(&ns, &config, &description)?;
    adapter.wait_line("board reached", 0, Duration::from_secs(20))?;
    let mut zc = zenoh::Config::default();
    for (k, v) in [
        ("scouting/multicast/enabled", "false".to_owned()),
        ("scouting/gossip/enabled", "false".to_owned()),
        ("listen/endpoints", "[]".to_owned()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
    ] {
        zc.insert_json5(k, &v).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let session = zenoh::open(zc).wait().map_err(catchds::net::zenoh_error)?;
    let robot_name = RobotName::hardware();
    let states: States = Arc::default();
    let s2 = states.clone();
    let _sub = session
        .declare_subscriber(keys::joint_state(&robot_name))
        .callback(move |s| {
            let at = unix_now_s();
            if let Ok(js) = codec::decode::<JointState>(&s.payload().to_bytes()) {
                s2.lock().unwrap_or_else(|e| e.into_inner()).push((at, js));
            }
        })
        .wait()
        .map_err(catchds::net::zenoh_error)?;
    let publisher = session
        .declare_publisher(keys::joint_command(&robot_name))
        .wait()
        .map_err(catchds::net::zenoh_error)?;
    let seq = std::cell::Cell::new(0u64);
    let send = |q: [f64; 16]| -> anyhow::Result<()> {
        seq.set(seq.get() + 1);
        let stamp = latest(&states).map_or(0.0, |s| s.stamp_s);
        publisher
            .put(codec::encode(&JointCommand::new(stamp, seq.get(), q)))
            .wait()
            .map_err(catchds::net::zenoh_error)?;
        Ok(())
    };
    let limits = arm.board_limits();
    let home: [f64; 16] = std::array::from_fn(|i| 0.5 * (limits[i].min_rad + limits[i].max_rad));

    // 1. State rate and latency, 10 s at rest.
    eprintln!("bench yarp: state stream, 10 s");
    std::thread::sleep(Duration::from_secs(1));
    let n0 = states.lock().unwrap_or_else(|e| e.into_inner()).len();
    std::thread::sleep(Duration::from_secs(10));
    let window: Vec<(f64, JointState)> = states.lock().unwrap_or_else(|e| e.into_inner())[n0..].to_vec();
    let state_rate_hz = window.len() as f64 / 10.0;
    let state_latency = Millis::of(&window.iter().map(|(at, s)| at - s.stamp_s).collect::<Vec<_>>());
    let state_gap = Millis::of(
        &window
            .windows(2)
            .map(|w| w[1].1.stamp_s - w[0].1.stamp_s)
            .collect::<Vec<_>>(),
    );

    // Take the arm home at the adapter's speed limit.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        send(home)?;
        std::thread::sleep(Duration::from_millis(20));
        if latest(&states).is_some_and(|s| s.q.iter().zip(&home).all(|(a, b)| (a - b).abs() < 1e-6)) {
            break;
        }
        if Instant::now() > deadline {
            bail!("the arm never reached its start posture");
        }
    }

    // 2. Command to encoders: read by rpc, and as state on Zenoh.
    eprintln!("bench yarp: {} command probes", a.probes);
    let mut board = Board::connect(&robot.name_server(), "/icub/right_arm", "/catchds/bench")?;
    let (mut to_enc, mut to_state) = (Vec::new(), Vec::new());
    for k in 0..a.probes {
        let mut q = home;
        q[0] += if k % 2 == 0 { 1f64 } else { -1f64 }.to_radians();
        let want = q[0].to_degrees();
        let t0 = Instant::now();
        let u0 = unix_now_s();
        send(q)?;
        let mut enc_at = None;
        while t0.elapsed() < Duration::from_secs(1) {
            if enc_at.is_none() && board.encoders()?.first().is_some_and(|e| (e - want).abs() < 1e-6) {
                enc_at = Some(t0.elapsed().as_secs_f64());
            }
            let st = states
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .iter()
                .rev()
                .take_while(|(at, _)| *at >= u0)
                .filter(|(_, s)| (s.q[0].to_degrees() - want).abs() < 1e-6)
                .map(|(at, _)| *at)
                .fold(f64::NAN, |m: f64, x| if m.is_nan() { x } else { m.min(x) });
            if enc_at.is_some() && st.is_finite() {
                to_state.push(st - u0);
                break;
            }
        }
        to_enc.extend(enc_at);
        // Probes fall on every phase of the board's 10 ms update thread.
        std::thread::sleep(Duration::from_micros(30_000 + (k as u64 * 3_700) % 10_000));
    }
    drop(board);

    // 3. Sustained 50 Hz.
    eprintln!("bench yarp: 50 Hz for {} s", a.duration);
    let started = Instant::now();
    let mut rss = vec![adapter.rss_kib()];
    let published_before = seq.get();
    let mut next = Instant::now();
    let mut k = 0u64;
    while started.elapsed().as_secs_f64() < a.duration {
        let mut q = home;
        q[2] += (0.1 * (k as f64 * 0.02 * std::f64::consts::TAU * 0.5).sin()).to_radians();
        send(q)?;
        k += 1;
        if k.is_multiple_of(500) {
            rss.push(adapter.rss_kib());
        }
        next += Duration::from_millis(20);
        if let Some(w) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
    }
    rss.push(adapter.rss_kib());
    let sustained_published = seq.get() - published_before;

    // 4. Watchdog: commands stop, the hold is logged.
    eprintln!("bench yarp: {} watchdog trials", a.watchdog_trials);
    let mut holds = Vec::new();
    for _ in 0..a.watchdog_trials {
        for _ in 0..10 {
            send(home)?;
            std::thread::sleep(Duration::from_millis(20));
        }
        let before = adapter.line_count();
        send(home)?;
        let last = Instant::now();
        let (_, at) = adapter.wait_line("watchdog:", before, Duration::from_secs(2))?;
        holds.push(at.duration_since(last).as_secs_f64());
    }

    // 5. yarpdev restarts.
    eprintln!("bench yarp: {} yarpdev restarts", a.restarts);
    let (mut back, mut from_spawn) = (Vec::new(), Vec::new());
    for _ in 0..a.restarts {
        robot.kill(Part::RightArm);
        std::thread::sleep(Duration::from_millis(500));
        let spawned = unix_now_s();
        robot.start_part(Part::RightArm)?;
        let registered = unix_now_s();
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let first = states
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .iter()
                .rev()
                .take_while(|(at, _)| *at >= registered)
                .last()
                .map(|(at, _)| *at);
            if let Some(at) = first {
                back.push(at - registered);
                from_spawn.push(at - spawned);
                break;
            }
            if Instant::now() > deadline {
                bail!("no state within 10 s of yarpdev starting again");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    let (sent, adapter_summary) = adapter.stop()?;
    let report = Report {
        state_rate_hz,
        state_latency,
        state_gap,
        command_to_encoders: Millis::of(&to_enc),
        command_to_state: Millis::of(&to_state),
        sustained_s: a.duration,
        sustained_published,
        published_total: seq.get(),
        sent_to_board_total: sent,
        adapter_rss_kib: rss,
        watchdog_hold_after_last_command: Millis::of(&holds),
        state_after_yarpdev_restart: Millis::of(&back),
        state_after_yarpdev_spawn: Millis::of(&from_spawn),
        adapter_summary,
    };
    println!("catchds yarp against yarpserver + yarpdev fakeMotionControl (YARP 3.5, loopback):");
    println!(
        "  state: {:.1} Hz; adapter stamp to Zenoh {}; gaps {}",
        report.state_rate_hz, report.state_latency, report.state_gap
    );
    println!(
        "  command to the board's encoders (rpc reads) {}",
        report.command_to_encoders
    );
    println!(
        "  command to right_arm/state on Zenoh {}",
        report.command_to_state
    );
    println!(
        "  50 Hz for {:.0} s: {} commands; over the whole run {} published, {} sent to the board; adapter RSS {:?} KiB (first, every 10 s, last)",
        report.sustained_s,
        report.sustained_published,
        report.published_total,
        report.sent_to_board_total,
        report.adapter_rss_kib
    );
    println!(
        "  watchdog hold after the last command {}",
        report.watchdog_hold_after_last_command
    );
    println!(
        "  first state after yarpdev registers again {}",
        report.state_after_yarpdev_restart
    );
    println!(
        "  first state after yarpdev is started again (its own start-up included) {}",
        report.state_after_yarpdev_spawn
    );
    println!("  the adapter's own count: {}", report.adapter_summary);
    if let Some(out) = &a.out {
        std::fs::write(out, serde_json::to_string_pretty(&report)?)?;
    }
    drop(session);
    drop(robot);
    let _ = std::fs::remove_dir_all(&work);
    Ok(())
}
