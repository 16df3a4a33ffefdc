#![allow(clippy::unwrap_used, clippy::expect_used)]
//! catchds across processes: a `catchds router`, the physics
//! service (`--clock lockstep`) and the controller service as separate processes on
//! loopback, driven by `catchds demo --attach`, catch as often as the in-process run of the
//! same seeds; the controller service outlives a crash and restart of the physics service;
//! malformed, non-finite and wrong-sized payloads on its inputs, and ball observations
//! stamped at wrong times in the middle of a run, are refused, logged and counted by the
//! controller service, which catches as before; every process a test
//! starts is killed and reaped when its guard is dropped.
//!
//! All sessions are zenoh clients of a router on a free loopback port (`deploy/client.json5`
//! plus `--connect`; the router runs `deploy/peer-loopback.json5` with `--mode router`), so
//! scouting is off everywhere and nothing here can meet another test's processes.

mod common;

use common::free_port;
use std::io::Read as _;
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use catchds_schemas::codec;
use catchds_schemas::keys::{self, RobotName};
use catchds_schemas::messages::{BallObservation, JointState, RIGHT_ARM_JOINTS};
use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_catchds");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const TMP: &str = env!("CARGO_TARGET_TMPDIR");

/// Trials of the throw scene per run (seeds `SEED..SEED + TRIALS`); about 40 are
/// catchable, so one trial is 2.5 points of success rate. A debug run takes ~7 s.
const TRIALS: usize = 60;
const SEED: u64 = 1;

/// The tolerance of the figure: rates within 5 points of the in-process run.
///
/// With the lockstep handshake as it is (each step waits for the controller's answer to
/// the last state, each trial waits for the answer to its final state before the next
/// reset; see src/demo/mod.rs), the runs are not merely close: a multi-process run gives the
/// in-process trials one for one (measured: identical per-trial CSVs over 100 seeds,
/// in-process and across processes, also under CPU load). So 5 points is the figure, not
/// a noise bound: were the runs independent draws, their success rates (p ≈ 0.4 over
/// n ≈ 38 catchable trials) would differ with σ = √(2p(1 − p)/n) ≈ 11 points.
const TOLERANCE: f64 = 0.05;

/// `catchds ARGS` from the repository root, logging at each command's own default (the
/// info lines searched below), without colour codes, and without the caller's
/// `ZENOH_CONFIG`.
fn catchds<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Command {
    let mut c = common::catchds();
    c.args(args)
        .env("NO_COLOR", "1")
        .env_remove("ZENOH_CONFIG")
        .env_remove("RUST_LOG");
    c
}

/// A child process, killed (SIGKILL) and reaped when dropped; stderr goes to a log file
/// (`target/tmp/multiprocess/`).
struct Proc {
    name: String,
    child: Child,
    log: PathBuf,
}

impl Proc {
    fn spawn(test: &str, name: &str, args: &[&str]) -> Self {
        let dir = PathBuf::from(TMP).join("multiprocess");
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join(format!("{test}-{name}-{}.log", std::process::id()));
        let err = std::fs::File::create(&log).unwrap();
        let child = catchds(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {BIN} {args:?}: {e}"));
        Self {
            name: name.to_string(),
            child,
            log,
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until `cond` holds on the log, failing after `timeout` or if the process dies.
    fn wait_log(&mut self, timeout: Duration, what: &str, cond: impl Fn(&str) -> bool) {
        let deadline = Instant::now() + timeout;
        loop {
            if cond(&self.log()) {
                return;
            }
            assert!(
                self.alive(),
                "{} exited before {what}:\n{}",
                self.name,
                self.log()
            );
            self.pause_before(deadline, &format!("never {what}"));
        }
    }

    /// Fails the test, with the log, once `deadline` has passed; else waits 20 ms.
    fn pause_before(&self, deadline: Instant, failure: &str) {
        assert!(
            Instant::now() < deadline,
            "{} {failure}:\n{}",
            self.name,
            self.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }

    /// Waits (up to `timeout`) for the process to exit by itself; returns the status and
    /// the log.
    fn wait_exit(mut self, timeout: Duration) -> (ExitStatus, String) {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return (status, self.log());
            }
            self.pause_before(deadline, "did not finish");
        }
    }

    /// SIGTERM, then waits (up to 20 s) for the exit; returns the status and the log.
    fn terminate(self) -> (ExitStatus, String) {
        let pid = self.pid().to_string();
        let sent = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
        assert!(sent.success(), "kill -TERM {pid}");
        self.wait_exit(Duration::from_secs(20))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // Logs of a passing test go; those of a failing one stay in CARGO_TARGET_TMPDIR.
        if !std::thread::panicking() {
            let _ = std::fs::remove_file(&self.log);
        }
    }
}

/// A router and the two services as separate processes, all on one loopback port.
struct Deployment {
    test: String,
    endpoint: String,
    // Fields drop in declaration order: the services first, then their router.
    physics: Option<Proc>,
    controller: Option<Proc>,
    router: Proc,
}

fn client_args(endpoint: &str) -> Vec<&str> {
    vec!["--zenoh-config", "deploy/client.json5", "--connect", endpoint]
}

/// `catchds demo --attach` of `trials` throws over the router at `endpoint`, with `extra`.
fn attached_throws(endpoint: &str, trials: &str, extra: &[&str]) -> Vec<String> {
    let head = [
        "demo",
        "--scenario",
        "throw",
        "--trials",
        trials,
        "--log",
        "warn",
        "--attach",
    ];
    head.iter()
        .chain(extra)
        .chain(&client_args(endpoint))
        .map(|s| s.to_string())
        .collect()
}

fn spawn_router(test: &str, port: u16) -> Proc {
    let listen = format!("tcp/127.0.0.1:{port}");
    let router = Proc::spawn(
        test,
        "router",
        &[
            "router",
            "--zenoh-config",
            "deploy/peer-loopback.json5",
            "--mode",
            "router",
            "--listen",
            &listen,
            "--log",
            "warn",
        ],
    );
    // A zenoh client gives up if its router is not there yet: wait for the port.
    let deadline = Instant::now() + Duration::from_secs(30);
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "the router never listened on {listen}");
        std::thread::sleep(Duration::from_millis(20));
    }
    router
}

impl Deployment {
    fn start(test: &str) -> Self {
        let port = free_port();
        let router = spawn_router(test, port);
        let mut d = Self {
            test: test.to_string(),
            endpoint: format!("tcp/127.0.0.1:{port}"),
            physics: None,
            controller: None,
            router,
        };
        let mut args = vec!["controller", "--robot", "icubSim", "--log", "info"];
        args.extend(client_args(&d.endpoint));
        d.controller = Some(Proc::spawn(test, "controller", &args));
        d.start_physics("physics");
        d
    }

    fn controller(&mut self) -> &mut Proc {
        self.controller.as_mut().unwrap()
    }

    fn start_physics(&mut self, name: &str) {
        let mut args = vec![
            "physics",
            "--robot",
            "icubSim",
            "--clock",
            "lockstep",
            "--scenario",
            "throw",
            "--log",
            "info",
        ];
        args.extend(client_args(&self.endpoint));
        self.physics = Some(Proc::spawn(&self.test, name, &args));
    }

    /// `catchds demo --attach` over the router: its JSON summary and its stderr.
    fn demo(&self) -> (Value, String, Duration) {
        let mut args = demo_args();
        args.push("--attach".into());
        args.extend(client_args(&self.endpoint).iter().map(|s| s.to_string()));
        run_demo(&args)
    }
}

fn demo_args() -> Vec<String> {
    [
        "demo",
        "--scenario",
        "throw",
        "--trials",
        &TRIALS.to_string(),
        "--seed",
        &SEED.to_string(),
        "--json",
        "--log",
        "warn",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// Runs `catchds demo ARGS` to the end (at most 5 min); returns the throw summary.
fn run_demo(args: &[String]) -> (Value, String, Duration) {
    let started = Instant::now();
    let mut child = catchds(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read both pipes on threads so neither can fill up and block the demo.
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        out.read_to_string(&mut s).map(|_| s)
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        err.read_to_string(&mut s).map(|_| s)
    });
    let deadline = started + Duration::from_secs(300);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("catchds {args:?} ran past 5 min");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let elapsed = started.elapsed();
    let out = out.join().unwrap().unwrap();
    let err = err.join().unwrap().unwrap();
    assert!(status.success(), "catchds {args:?} failed ({status}):\n{err}");
    let json: Value = serde_json::from_str(out.trim())
        .unwrap_or_else(|e| panic!("catchds {args:?} printed no JSON ({e}):\n{out}\n{err}"));
    let throw = json["scenarios"]["throw"].clone();
    assert!(throw.is_object(), "no throw summary in {json}");
    (throw, err, elapsed)
}

/// The in-process run of the same seeds (once per test binary). It runs before any
/// controller process starts, so it is the one that trains `target/models` if missing.
fn in_process() -> &'static Value {
    static RUN: OnceLock<Value> = OnceLock::new();
    RUN.get_or_init(|| {
        let (summary, _, took) = run_demo(&demo_args());
        eprintln!("in-process: {summary} ({:.1} s)", took.as_secs_f64());
        summary
    })
}

fn number(s: &Value, field: &str) -> f64 {
    s[field]
        .as_f64()
        .unwrap_or_else(|| panic!("{field} missing in {s}"))
}

/// Caught fraction (of all trials) and success rate (caught among catchable).
fn rates(s: &Value) -> (f64, f64) {
    (
        number(s, "caught") / number(s, "trials"),
        number(s, "success_rate"),
    )
}

fn assert_matches(what: &str, got: &Value, want: &Value) {
    assert_eq!(number(got, "trials"), TRIALS as f64, "{what}: {got}");
    // The ground truth is computed from the scene and the seed; equal counts show both
    // runs ran the same trials.
    assert_eq!(
        number(got, "catchable"),
        number(want, "catchable"),
        "{what}: {got} vs {want}"
    );
    let (caught, success) = rates(got);
    let (caught0, success0) = rates(want);
    eprintln!(
        "{what}: caught {:.1} % vs {:.1} % in-process, success {:.1} % vs {:.1} %",
        caught * 100.0,
        caught0 * 100.0,
        success * 100.0,
        success0 * 100.0
    );
    assert!(
        (caught - caught0).abs() <= TOLERANCE + 1e-12,
        "{what}: caught rate {caught} vs in-process {caught0}\n{got}\n{want}"
    );
    assert!(
        (success - success0).abs() <= TOLERANCE + 1e-12,
        "{what}: success rate {success} vs in-process {success0}\n{got}\n{want}"
    );
    // A run that catches nothing would match a broken in-process run that catches nothing.
    assert!(caught0 > 0.0, "the in-process run caught nothing: {want}");
}

#[test]
fn a_multi_process_run_matches_the_in_process_run() {
    let want = in_process();
    let mut d = Deployment::start("match");
    let (got, err, took) = d.demo();
    eprintln!("multi-process: {got} ({:.1} s)", took.as_secs_f64());
    assert_matches("multi-process", &got, want);
    let physics = d.physics.as_mut().unwrap();
    assert!(physics.alive(), "physics exited:\n{}", physics.log());
    let controller = d.controller();
    assert!(controller.alive(), "controller exited:\n{}", controller.log());
    assert!(d.router.alive(), "router exited:\n{}", d.router.log());
    // Both services stop cleanly on SIGTERM and account for the trials.
    let (status, log) = d.physics.take().unwrap().terminate();
    assert!(status.success(), "physics: {status}\n{log}");
    assert!(log.contains("physics: "), "no physics stats line:\n{log}");
    let (status, log) = d.controller.take().unwrap().terminate();
    assert!(status.success(), "controller: {status}\n{log}");
    assert!(log.contains("controller: "), "no controller stats line:\n{log}");
    if err.contains("not reproducible") {
        eprintln!("note: the attached demo reported steps without the controller's answer:\n{err}");
    }
}

#[test]
fn the_controller_service_survives_the_physics_service_restarting() {
    let want = in_process();
    let mut d = Deployment::start("restart");
    // A long attached run, killed (SIGKILL: a crash, no goodbye) in the middle of its
    // fourth trial or so.
    let args = attached_throws(&d.endpoint, "1000", &[]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let first = Proc::spawn("restart", "demo-1", &args);
    let physics = d.physics.as_mut().unwrap();
    physics.wait_log(Duration::from_secs(120), "ended three episodes", |log| {
        log.matches("outcome").count() >= 3
    });
    let old_pid = physics.pid();
    drop(d.physics.take());
    // The driver of the dead service goes too (it would only time out on its next step).
    drop(first);
    let controller = d.controller();
    assert!(
        controller.alive(),
        "the controller died with the physics (pid {old_pid}):\n{}",
        controller.log()
    );

    d.start_physics("physics-2");
    let (got, err, took) = d.demo();
    eprintln!("after the restart: {got} ({:.1} s)", took.as_secs_f64());
    let controller = d.controller();
    assert!(controller.alive(), "controller exited:\n{}", controller.log());
    assert_matches("after the physics restart", &got, want);
    // The controller answers the new service's first state even though it answered its
    // startup state at the same stamp (t = 0): no step waited out its command timeout.
    let log = d.physics.as_ref().unwrap().log();
    assert!(
        !log.contains("no command stamped"),
        "the new physics stepped without the controller's answer:\n{log}"
    );
    assert!(!err.contains("not reproducible"), "{err}");
    let (status, log) = d.controller.take().unwrap().terminate();
    assert!(status.success(), "controller: {status}\n{log}");
}

#[test]
fn a_demo_that_loses_the_physics_runs_the_trial_again_or_keeps_what_it_completed() {
    let _ = in_process();
    let mut d = Deployment::start("recover");
    let dir = PathBuf::from(TMP).join(format!("recover-{}", std::process::id()));
    let demo = |d: &Deployment, name: &str, trials: &str, recover: &str| {
        let out = dir.join(name);
        let out_dir = out.display().to_string();
        let args = attached_throws(&d.endpoint, trials, &["--recover-s", recover, "--out", &out_dir]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        (Proc::spawn("recover", name, &args), out)
    };
    let rows = |out: &PathBuf| -> Vec<String> {
        let csv = std::fs::read_to_string(out.join("trials.csv")).unwrap();
        csv.lines().skip(1).map(String::from).collect()
    };
    // Kills the physics (SIGKILL) once it has ended `episodes` more episodes.
    let kill_physics_after = |d: &mut Deployment, episodes: usize| {
        let physics = d.physics.as_mut().unwrap();
        let before = physics.log().matches("outcome").count();
        physics.wait_log(Duration::from_secs(120), "ended some episodes", |log| {
            log.matches("outcome").count() >= before + episodes
        });
        drop(d.physics.take());
    };

    // The physics crashes (SIGKILL) mid-run and a new one starts: the demo waits for it,
    // runs the interrupted trial again from its seed, and finishes every trial.
    let (run, out) = demo(&d, "demo-1", "40", "30");
    kill_physics_after(&mut d, 3);
    // Long enough for the trial in flight to fail (a new physics at once would simply
    // answer the next reset).
    std::thread::sleep(Duration::from_millis(1500));
    d.start_physics("physics-2");
    let (status, log) = run.wait_exit(Duration::from_secs(240));
    assert!(status.success(), "{log}");
    assert!(log.contains("running it again from its seed"), "{log}");
    let r = rows(&out);
    let seeds: Vec<u64> = r
        .iter()
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(seeds, (1..=40).collect::<Vec<u64>>(), "every trial, once");
    assert!(
        r.iter().all(|l| l.ends_with(",true") || l.ends_with(",false")),
        "a reproducible column: {r:?}"
    );

    // It crashes and nothing comes back: the demo gives up after --recover-s, keeps the
    // trials it completed (CSV, summary, table) and exits non-zero saying so.
    let (run, out) = demo(&d, "demo-2", "1000", "2");
    kill_physics_after(&mut d, 3);
    let (status, log) = run.wait_exit(Duration::from_secs(120));
    assert!(!status.success(), "{log}");
    assert!(log.contains("the demo stopped after"), "{log}");
    let r = rows(&out);
    // The physics died after ending its third episode; the demo may still have been
    // finishing that trial (its last step's reply lost with the physics), so two are sure.
    assert!(r.len() >= 2, "the completed trials are kept: {r:?}\n{log}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenarios"]["throw"]["trials"], r.len(), "{summary}");
    assert!(
        log.contains(&format!("stopped after {} completed trials", r.len())),
        "{log}"
    );
}

/// Puts `payloads` on `key` from a client session of its own, `gap` apart.
fn publish(endpoint: &str, key: &str, payloads: Vec<Vec<u8>>, gap: Duration) {
    publish_in_turn(
        endpoint,
        payloads.into_iter().map(|p| (key.to_string(), p)).collect(),
        gap,
    );
}

/// Puts each `(key, payload)` in turn from a client session of its own, `gap` apart.
fn publish_in_turn(endpoint: &str, puts: Vec<(String, Vec<u8>)>, gap: Duration) {
    common::runtime().block_on(async {
        let file = PathBuf::from(ROOT).join("deploy/client.json5");
        let mut config = zenoh::Config::from_file(&file).unwrap();
        config
            .insert_json5("connect/endpoints", &format!("[{endpoint:?}]"))
            .unwrap();
        let session = zenoh::open(config).await.unwrap();
        // Let the router tell this session about the controller's subscription.
        tokio::time::sleep(Duration::from_millis(500)).await;
        for (key, p) in puts {
            session.put(key, p).await.unwrap();
            tokio::time::sleep(gap).await;
        }
        session.close().await.unwrap();
    });
}

#[test]
fn the_first_ball_of_an_episode_read_before_its_first_state_is_kept() {
    // A realtime physics service restarts its clock on a reset 0.1 s into a run and
    // publishes the new episode's first state, then its first ball; the controller reads
    // the ball first. The ball is older than the one the catcher holds but within the
    // filter's 0.15 s age of the robot's clock, so it is neither stale nor out of order:
    // the next state says the clock went back, and the ball belongs to the new episode.
    let port = free_port();
    let router = spawn_router("episode-start", port);
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut args = vec!["controller", "--robot", "icubSim", "--log", "info"];
    args.extend(client_args(&endpoint));
    let mut controller = Proc::spawn("episode-start", "controller", &args);
    controller.wait_log(Duration::from_secs(120), "came up", |log| {
        log.contains("controller service up")
    });
    let robot = RobotName::new("icubSim").unwrap();
    let (state_key, ball_key) = (keys::joint_state(&robot), keys::ball_observation(&robot));
    let state = |t: f64| {
        let js = JointState::new(t, [0.0; RIGHT_ARM_JOINTS], [0.0; RIGHT_ARM_JOINTS]);
        (state_key.clone(), codec::encode(&js))
    };
    let ball = |t: f64| {
        let obs = BallObservation::new(t, [-1.5 + t, 0.2, 0.6]);
        (ball_key.clone(), codec::encode(&obs))
    };
    let mut puts = Vec::new();
    for k in 0..=10 {
        let t = 0.01 * f64::from(k);
        puts.extend([state(t), ball(t)]);
    }
    // The reset: the new episode's ball read before its state, then the episode goes on.
    puts.extend([ball(0.0), state(0.0), ball(0.01), state(0.01)]);
    publish_in_turn(&endpoint, puts, Duration::from_millis(20));
    // The last ball is taken when the last state comes: then stop and read the counts.
    std::thread::sleep(Duration::from_millis(500));
    let (status, log) = controller.terminate();
    drop(router);
    assert!(status.success(), "controller: {status}\n{log}");
    assert!(
        !log.contains("refused a ball observation"),
        "the new episode's first ball was refused:\n{log}"
    );
    assert!(
        log.contains("1 episodes, 0 observations and 0 states refused"),
        "the stats line does not say one new episode and nothing refused:\n{log}"
    );
}

/// Observations with wrong stamps put on the controller's input during a run.
const WRONG_TIME: usize = 20;

#[test]
fn the_controller_service_refuses_bad_payloads_and_catches_on() {
    let want = in_process();
    let mut d = Deployment::start("bad-input");
    d.controller()
        .wait_log(Duration::from_secs(120), "came up", |log| {
            log.contains("controller service up")
        });
    let robot = RobotName::new("icubSim").unwrap();
    let not_msgpack = b"{\"stamp_s\": 1.0}".to_vec();
    let nan_ball = codec::encode(&BallObservation::new(0.5, [0.1, f64::NAN, 0.2]));
    let mut short = JointState::new(0.5, [0.0; RIGHT_ARM_JOINTS], [0.0; RIGHT_ARM_JOINTS]);
    short.q.pop();
    let nan_state = JointState::new(f64::NAN, [0.0; RIGHT_ARM_JOINTS], [0.0; RIGHT_ARM_JOINTS]);
    publish(
        &d.endpoint,
        &keys::ball_observation(&robot),
        vec![not_msgpack.clone(), nan_ball.clone(), nan_ball],
        Duration::ZERO,
    );
    publish(
        &d.endpoint,
        &keys::joint_state(&robot),
        vec![not_msgpack, codec::encode(&short), codec::encode(&nan_state)],
        Duration::ZERO,
    );
    let controller = d.controller();
    controller.wait_log(Duration::from_secs(30), "refused the six payloads", |log| {
        log.matches("refused a ball observation").count() == 3
            && log.matches("refused a joint state").count() == 3
    });
    let log = controller.log();
    assert!(
        log.contains("field `position_m"),
        "the NaN position is not named:\n{log}"
    );
    assert!(
        log.contains("expected 16"),
        "the short state is not named:\n{log}"
    );
    // During the run, ball observations with wrong stamps come between the real ones, one
    // every 100 ms: stamped a second before any episode began, or far in the future. Each
    // is refused against the joint states' clock; none resets the catcher or enters the
    // ball's history.
    let wrong_time: Vec<Vec<u8>> = (0..WRONG_TIME)
        .map(|k| {
            let stamp = if k % 2 == 0 { -1.0 } else { 1e9 };
            codec::encode(&BallObservation::new(stamp, [0.1, 0.2, 0.3]))
        })
        .collect();
    let (endpoint, key) = (d.endpoint.clone(), keys::ball_observation(&robot));
    let injector =
        std::thread::spawn(move || publish(&endpoint, &key, wrong_time, Duration::from_millis(100)));
    // The bad payloads left the service as it was: the trials come out as in-process.
    let (got, _, took) = d.demo();
    injector.join().unwrap();
    eprintln!("after the bad payloads: {got} ({:.1} s)", took.as_secs_f64());
    assert_matches("after the bad payloads", &got, want);
    let (status, log) = d.controller.take().unwrap().terminate();
    assert!(status.success(), "controller: {status}\n{log}");
    let stats = format!("{} observations and 3 states refused", 3 + WRONG_TIME);
    assert!(
        log.contains(&stats),
        "the stats line does not say {stats:?}:\n{log}"
    );
    assert!(
        log.contains("is in the future"),
        "the far-future stamp is not named:\n{log}"
    );
}

#[test]
fn every_process_is_killed_and_reaped_when_its_guard_drops() {
    let router = spawn_router("drop", free_port());
    let pid = router.pid();
    let proc_dir = PathBuf::from(format!("/proc/{pid}"));
    assert!(proc_dir.exists(), "the router did not start");
    // SIGKILL: the guard must not depend on the process honouring SIGTERM.
    drop(router);
    // Killed and reaped: no process, not even a zombie, under that pid.
    assert!(!proc_dir.exists(), "pid {pid} is still there after the drop");
}
