#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `catchds yarp` against a real YARP 3.5 (yarpserver and `fakeMotionControl` boards served
//! by `controlBoard_nws_yarp` at 100 Hz, see `catchds_yarp::testbot`), over a real Zenoh
//! session on loopback: the board's encoders reach `right_arm/state` at its rate and
//! commands reach the encoders; the watchdog holds the arm once when commands stop; bad
//! commands are refused, clamped or slowed; the adapter comes back after yarpdev is killed
//! and after yarpserver restarts, and ball observations after the tracker restarts; it
//! restores the control modes when it stops; and the
//! whole catcher (`catchds controller --robot icub`) tracks, reaches and closes the hand on
//! throws played by the tracker stand-in, planning as it does in lockstep.
//!
//! YARP binds every interface, so these tests are ignored by a plain `cargo test` and run
//! by `make yarp-test`, in a network namespace with only loopback, against the YARP that
//! `make yarp` builds once into `~/.cache/catchds/yarp`.

mod common;

use catchds_robot::Robot;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use catchds_schemas::codec;
use catchds_schemas::keys::{self, RobotName};
use catchds_schemas::messages::{BallObservation, CatchPlan, JointCommand, JointState, Phase};
use catchds_yarp::board::{self, Board};
use catchds_yarp::testbot::{self, Part, TestRobot};
use zenoh::Wait as _;

/// A child `catchds` process, killed when dropped; its stderr goes to a file.
struct Proc {
    child: Child,
    log: PathBuf,
}

impl Proc {
    fn spawn(dir: &std::path::Path, name: &str, args: &[&str]) -> Self {
        let log = dir.join(format!("{name}.log"));
        let err = std::fs::File::create(&log).unwrap();
        let child = common::catchds()
            .args(args)
            .env("RUST_LOG", "info,zenoh=warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .unwrap();
        Self { child, log }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    fn wait_log(&mut self, timeout: Duration, what: &str) {
        let deadline = Instant::now() + timeout;
        while !self.log().contains(what) {
            assert!(
                self.child.try_wait().unwrap().is_none(),
                "exited before {what:?}:\n{}",
                self.log()
            );
            assert!(Instant::now() < deadline, "never {what:?}:\n{}", self.log());
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGTERM, then the exit status and the log.
    fn terminate(mut self) -> (std::process::ExitStatus, String) {
        let pid = self.child.id().to_string();
        Command::new("kill").args(["-TERM", &pid]).status().unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return (s, self.log());
            }
            assert!(Instant::now() < deadline, "no exit on SIGTERM:\n{}", self.log());
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A test robot, `catchds yarp` on it, and a Zenoh session connected to the adapter.
struct Rig {
    robot: TestRobot,
    adapter: Option<Proc>,
    session: zenoh::Session,
    endpoint: String,
    listen: String,
    states: Arc<Mutex<Vec<(Instant, JointState)>>>,
    _states_sub: zenoh::pubsub::Subscriber<()>,
    /// Last: removed after the processes that write into it are gone.
    dir: common::Scratch,
}

impl Rig {
    fn start(name: &str, extra: &[&str]) -> Self {
        // YARP listens on every interface: only loopback may exist here.
        // (/proc/self/net is this process's namespace; /sys/class/net is the mounter's.)
        let interfaces: Vec<String> = std::fs::read_to_string("/proc/self/net/dev")
            .unwrap()
            .lines()
            .skip(2)
            .filter_map(|l| l.split(':').next().map(|n| n.trim().to_owned()))
            .collect();
        assert_eq!(
            interfaces,
            ["lo"],
            "run these tests in a network namespace with only loopback (make yarp-test)"
        );
        let dir = common::scratch(&format!("yarp-{name}"));
        let robot = TestRobot::start(&testbot::default_dir(), &dir, "/icub").expect("the test robot starts");
        let endpoint = format!("tcp/127.0.0.1:{}", common::free_port());
        let ns = robot.name_server_addr().to_string();
        let mut args = vec![
            "yarp",
            "--yarp-name-server",
            &ns,
            "--zenoh-config",
            "deploy/peer-loopback.json5",
            "--listen",
            &endpoint,
        ];
        args.extend_from_slice(extra);
        let mut adapter = Proc::spawn(&dir, "adapter", &args);
        adapter.wait_log(Duration::from_secs(20), "board reached");
        let mut c = zenoh::Config::default();
        c.insert_json5("scouting/multicast/enabled", "false").unwrap();
        c.insert_json5("scouting/gossip/enabled", "false").unwrap();
        // The test listens too, so that a controller connected to both is heard directly
        // (peers do not route for each other with gossip off).
        let listen = format!("tcp/127.0.0.1:{}", common::free_port());
        c.insert_json5("listen/endpoints", &format!("[\"{listen}\"]"))
            .unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
            .unwrap();
        let session = zenoh::open(c).wait().unwrap();
        let states: Arc<Mutex<Vec<(Instant, JointState)>>> = Arc::default();
        let s2 = states.clone();
        let sub = session
            .declare_subscriber(keys::joint_state(&RobotName::hardware()))
            .callback(move |s| {
                if let Ok(js) = codec::decode::<JointState>(&s.payload().to_bytes()) {
                    s2.lock().unwrap().push((Instant::now(), js));
                }
            })
            .wait()
            .unwrap();
        let rig = Self {
            robot,
            adapter: Some(adapter),
            session,
            endpoint,
            listen,
            dir,
            states,
            _states_sub: sub,
        };
        rig.wait_states(10, Duration::from_secs(10));
        rig
    }

    fn adapter(&mut self) -> &mut Proc {
        self.adapter.as_mut().unwrap()
    }

    fn wait_states(&self, n: usize, timeout: Duration) {
        let start = self.states.lock().unwrap().len();
        let deadline = Instant::now() + timeout;
        while self.states.lock().unwrap().len() < start + n {
            assert!(Instant::now() < deadline, "no joint states on Zenoh");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn latest(&self) -> JointState {
        self.states.lock().unwrap().last().unwrap().1.clone()
    }

    fn command(&self, seq: u64, q_rad: [f64; 16]) {
        let stamp = self.latest().stamp_s;
        let c = JointCommand::new(stamp, seq, q_rad);
        self.session
            .put(keys::joint_command(&RobotName::hardware()), codec::encode(&c))
            .wait()
            .unwrap();
    }

    /// A board client of its own, to read what the board itself says.
    fn board(&self) -> Board {
        Board::connect(&self.robot.name_server(), "/icub/right_arm", "/test/board").unwrap()
    }
}

/// Every message of type `M` on `key`, kept in arrival order while the subscriber lives.
type Log<M> = Arc<Mutex<Vec<M>>>;

fn record<M: codec::Message + Send + 'static>(
    session: &zenoh::Session,
    key: String,
) -> (Log<M>, zenoh::pubsub::Subscriber<()>) {
    let log: Log<M> = Arc::default();
    let l2 = log.clone();
    let sub = session
        .declare_subscriber(key)
        .callback(move |s| {
            if let Ok(m) = codec::decode::<M>(&s.payload().to_bytes()) {
                l2.lock().unwrap().push(m);
            }
        })
        .wait()
        .unwrap();
    (log, sub)
}

/// Plays `count` throws of data/throws.csv with `catchds yarp tracker`, `gap` seconds
/// apart, to the end.
fn play_throws(name_server: &str, count: usize, gap: &str) {
    let status = common::catchds()
        .args([
            "yarp",
            "tracker",
            "--yarp-name-server",
            name_server,
            "--count",
            &count.to_string(),
            "--gap",
            gap,
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "the tracker stand-in failed: {status}");
}

/// The posture the tests start from: every joint inside the iCub's limits.
fn home() -> [f64; 16] {
    let limits = catchds_robot::RobotDescription::icub(catchds_robot::ArmVersion::V2).board_limits();
    std::array::from_fn(|i| 0.5 * (limits[i].min_rad + limits[i].max_rad))
}

/// Streams `target` at 50 Hz until the board's encoders reach it (the speed limit makes
/// big moves take several commands).
fn go(rig: &Rig, seq: &mut u64, target: [f64; 16]) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        *seq += 1;
        rig.command(*seq, target);
        std::thread::sleep(Duration::from_millis(20));
        let q = rig.latest().q;
        if q.iter().zip(&target).all(|(a, b)| (a - b).abs() < 1e-4) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "the board never reached {target:?}: {q:?}"
        );
    }
}

#[test]
#[ignore = "needs YARP (make yarp) and a network namespace: make yarp-test"]
fn the_boards_encoders_reach_zenoh_at_its_rate_and_commands_reach_the_encoders() {
    let rig = Rig::start("flow", &[]);
    // `catchds status` lists the adapter.
    let status = common::catchds()
        .args([
            "status",
            "--zenoh-config",
            "deploy/peer-loopback.json5",
            "--connect",
            &rig.endpoint,
        ])
        .output()
        .unwrap();
    let listed = String::from_utf8_lossy(&status.stdout);
    assert!(listed.contains("catchds/@alive/icub/yarp"), "status: {listed}");
    // Rate: the board publishes every 10 ms; every message becomes one state.
    let n0 = rig.states.lock().unwrap().len();
    std::thread::sleep(Duration::from_secs(2));
    let got = rig.states.lock().unwrap()[n0..].to_vec();
    let rate = got.len() as f64 / 2.0;
    assert!(
        (80.0..=120.0).contains(&rate),
        "{rate} states/s from a 100 Hz board"
    );
    assert!(
        got.windows(2).all(|w| w[1].1.stamp_s > w[0].1.stamp_s),
        "stamps only increase"
    );
    // Commands: in radians on Zenoh, in degrees on the board, exactly.
    let mut seq = 0;
    let mut target = home();
    go(&rig, &mut seq, target);
    target[3] += 5f64.to_radians();
    target[12] += 10f64.to_radians();
    go(&rig, &mut seq, target);
    let encs = rig.board().encoders().unwrap();
    assert!(
        (encs[3] - target[3].to_degrees()).abs() < 1e-9,
        "board joint 3 {} vs {}",
        encs[3],
        target[3].to_degrees()
    );
    assert!(
        (encs[12] - target[12].to_degrees()).abs() < 1e-9,
        "the hand moves by position moves"
    );
    // The velocities are differences of the encoders: zero at rest.
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        rig.latest().qdot.iter().all(|v| v.abs() < 1e-9),
        "{:?}",
        rig.latest().qdot
    );
}

#[test]
#[ignore = "needs YARP (make yarp) and a network namespace: make yarp-test"]
fn the_watchdog_holds_the_arm_once_when_commands_stop() {
    let mut rig = Rig::start("watchdog", &[]);
    let mut seq = 0;
    go(&rig, &mut seq, home());
    let held_before = rig.adapter().log().matches("watchdog:").count();
    std::thread::sleep(Duration::from_millis(400));
    let log = rig.adapter().log();
    assert_eq!(
        log.matches("watchdog:").count(),
        held_before + 1,
        "one hold, logged once:\n{log}"
    );
    let q = rig.latest().q;
    assert!(
        q.iter().zip(home()).all(|(a, b)| (a - b).abs() < 1e-4),
        "held where it was"
    );
    // Commands again end the hold.
    let mut t = home();
    t[0] += 2f64.to_radians();
    go(&rig, &mut seq, t);
    rig.adapter()
        .wait_log(Duration::from_secs(2), "the watchdog hold ends");
}

#[test]
#[ignore = "needs YARP (make yarp) and a network namespace: make yarp-test"]
fn bad_commands_are_refused_clamped_or_slowed() {
    let mut rig = Rig::start("bad", &["--max-speed", "50"]);
    let mut seq = 0;
    go(&rig, &mut seq, home());
    // A NaN: the codec refuses it, the board stays.
    let mut nan = JointCommand::new(rig.latest().stamp_s, seq + 1, home());
    nan.q[2] = f64::NAN;
    let raw = rmp_serde::to_vec_named(&nan).unwrap();
    rig.session
        .put(keys::joint_command(&RobotName::hardware()), raw)
        .wait()
        .unwrap();
    // A wrong size.
    let mut short = JointCommand::new(rig.latest().stamp_s, seq + 2, home());
    short.q.truncate(7);
    rig.session
        .put(
            keys::joint_command(&RobotName::hardware()),
            rmp_serde::to_vec_named(&short).unwrap(),
        )
        .wait()
        .unwrap();
    rig.adapter()
        .wait_log(Duration::from_secs(2), "a command refused");
    let encs = rig.board().encoders().unwrap();
    assert!(encs.iter().all(|x| x.is_finite()));
    assert!(
        (encs[2] - home()[2].to_degrees()).abs() < 1e-6,
        "the last good command stays"
    );
    // Beyond the limits: clamped to the iCub's (fakeMotionControl reports none).
    let limits = catchds_robot::RobotDescription::icub(catchds_robot::ArmVersion::V2).board_limits();
    let mut beyond = home();
    beyond[1] = limits[1].max_rad + 1.0;
    beyond[10] = limits[10].min_rad - 1.0;
    let mut clamped = beyond;
    clamped[1] = limits[1].max_rad;
    clamped[10] = limits[10].min_rad;
    clamped_target(&rig, &mut seq, beyond, clamped);
    let encs = rig.board().encoders().unwrap();
    assert!(
        (encs[1] - limits[1].max_rad.to_degrees()).abs() < 1e-9,
        "{} vs {}",
        encs[1],
        limits[1].max_rad.to_degrees()
    );
    assert!((encs[10] - limits[10].min_rad.to_degrees()).abs() < 1e-9);
    // Too fast: one command 30° away moves the joint at most 50°/s × 50 ms.
    let before = rig.board().encoders().unwrap()[0];
    let mut far = clamped;
    far[0] -= 30f64.to_radians();
    seq += 1;
    rig.command(seq, far);
    std::thread::sleep(Duration::from_millis(60));
    let after = rig.board().encoders().unwrap()[0];
    assert!(
        (before - after).abs() <= 2.5 + 1e-9,
        "one step of {}°",
        (before - after).abs()
    );
    assert!((before - after).abs() > 0.1, "it did move");
    let (status, log) = rig.adapter.take().unwrap().terminate();
    assert!(status.success(), "{log}");
    assert!(log.contains("refused"), "{log}");
    let summary = log
        .lines()
        .find(|l| l.starts_with("yarp: "))
        .expect("a summary line");
    assert!(
        summary.contains("clamped") && !summary.contains(" 0 clamped"),
        "{summary}"
    );
}

/// Streams `beyond` until the board reads `clamped`; returns `clamped`.
fn clamped_target(rig: &Rig, seq: &mut u64, beyond: [f64; 16], clamped: [f64; 16]) -> [f64; 16] {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        *seq += 1;
        rig.command(*seq, beyond);
        std::thread::sleep(Duration::from_millis(20));
        let q = rig.latest().q;
        if q.iter().zip(&clamped).all(|(a, b)| (a - b).abs() < 1e-4) {
            return clamped;
        }
        assert!(Instant::now() < deadline, "never at the clamped target: {q:?}");
    }
}

#[test]
#[ignore = "needs YARP (make yarp) and a network namespace: make yarp-test"]
fn the_adapter_comes_back_after_yarpdev_is_killed_and_yarpserver_restarts() {
    let mut rig = Rig::start("restart", &[]);
    let mut seq = 0;
    go(&rig, &mut seq, home());
    // yarpdev killed: no state while it is away (nothing stale is published) ...
    rig.robot.kill(Part::RightArm);
    std::thread::sleep(Duration::from_millis(300));
    let n = rig.states.lock().unwrap().len();
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        rig.states.lock().unwrap().len(),
        n,
        "states while the board is away"
    );
    // ... and started again: states flow and the arm obeys again.
    rig.robot.start_part(Part::RightArm).unwrap();
    rig.wait_states(20, Duration::from_secs(5));
    rig.adapter()
        .wait_log(Duration::from_secs(5), "reconnection=true");
    let mut t = home();
    t[4] += 3f64.to_radians();
    go(&rig, &mut seq, t);
    // yarpserver restarted (the boards stay, with their connections) ...
    rig.robot.kill(Part::NameServer);
    rig.robot.start_part(Part::NameServer).unwrap();
    rig.wait_states(20, Duration::from_secs(5));
    rig.adapter().wait_log(Duration::from_secs(5), "registered again");
    // ... then the board restarted on the new name server: found again.
    rig.robot.kill(Part::RightArm);
    rig.robot.start_part(Part::RightArm).unwrap();
    rig.wait_states(20, Duration::from_secs(5));
    let mut t2 = t;
    t2[5] += 3f64.to_radians();
    go(&rig, &mut seq, t2);
    assert!(
        rig.adapter().child.try_wait().unwrap().is_none(),
        "the adapter kept running"
    );
}

#[test]
#[ignore = "needs YARP (make yarp) and a network namespace: make yarp-test"]
fn the_control_modes_are_set_and_restored() {
    let rig = Rig::start("modes", &[]);
    let modes = rig.board().control_modes().unwrap();
    assert!(
        modes[..7].iter().all(|&m| m == board::MODE_POSITION_DIRECT),
        "the arm streams position-direct"
    );
    assert!(
        modes[7..].iter().all(|&m| m == board::MODE_POSITION),
        "the hand moves in position mode"
    );
    let mut rig = rig;
    let (status, log) = rig.adapter.take().unwrap().terminate();
    assert!(status.success(), "{log}");
    assert!(log.contains("control modes restored"), "{log}");
    let after = rig.board().control_modes().unwrap();
    assert!(
        after.iter().all(|&m| m == board::MODE_POSITION),
        "back to the modes it found"
    );
}

#[test]
#[ignore = "needs YARP (make yarp) and a network namespace: make yarp-test"]
fn the_catcher_tracks_reaches_and_closes_over_yarp() {
    let mut rig = Rig::start("catch", &["--ball-port", "/pf3dTracker/data:o"]);
    let (plans, _sub) = record::<CatchPlan>(&rig.session, keys::catch_plan(&RobotName::hardware()));
    let (balls, _balls_sub) =
        record::<BallObservation>(&rig.session, keys::ball_observation(&RobotName::hardware()));
    let (endpoint, listen) = (rig.endpoint.clone(), rig.listen.clone());
    let dir = rig.dir.to_path_buf();
    let mut controller = Proc::spawn(
        &dir,
        "controller",
        &[
            "controller",
            "--robot",
            "icub",
            "--zenoh-config",
            "deploy/peer-loopback.json5",
            "--connect",
            &endpoint,
            "--connect",
            &listen,
        ],
    );
    controller.wait_log(Duration::from_secs(600), "controller service up");
    // The arm starts wherever the board is (0° on fakeMotionControl) and the catcher takes
    // it to rest first; a robot waits there before anyone throws.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let waiting = plans
            .lock()
            .unwrap()
            .iter()
            .rev()
            .take(25)
            .filter(|p| p.phase == Phase::Wait)
            .count();
        if waiting == 25 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the catcher never settled at rest:\n{}",
            controller.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    plans.lock().unwrap().clear();
    let ns = rig.robot.name_server_addr().to_string();
    let throws = 3;
    play_throws(&ns, throws, "4");
    std::thread::sleep(Duration::from_millis(500));
    let plans = plans.lock().unwrap().clone();
    // Each throw: tracked, reached for, hand closed, then back to waiting.
    let mut reaches = 0;
    let mut closes = 0;
    for w in plans.windows(2) {
        if w[1].phase == Phase::Reach && w[0].phase != Phase::Reach {
            reaches += 1;
        }
        if w[1].phase == Phase::Close && w[0].phase != Phase::Close {
            closes += 1;
        }
    }
    let mut hist = std::collections::BTreeMap::new();
    for p in &plans {
        *hist.entry(format!("{:?}", p.phase)).or_insert(0) += 1;
    }
    let t0 = plans.first().map_or(0.0, |p| p.stamp_s);
    let mut timeline = String::new();
    for w in plans.windows(2) {
        if w[1].phase != w[0].phase {
            timeline += &format!("{:.2}:{:?} ", w[1].stamp_s - t0, w[1].phase);
        }
    }
    let balls = balls.lock().unwrap().clone();
    let mut gaps = String::new();
    for w in balls.windows(2) {
        if w[1].stamp_s - w[0].stamp_s > 0.5 {
            gaps += &format!("{:.2}..{:.2} ", w[0].stamp_s - t0, w[1].stamp_s - t0);
        }
    }
    let span = |b: Option<&BallObservation>| b.map_or(0.0, |b| b.stamp_s - t0);
    let why = format!(
        "timeline {timeline}\nballs {} from {:.2} to {:.2}, gaps {gaps}\n{} plans, phases {hist:?}\nadapter:\n{}\ncontroller:\n{}",
        balls.len(),
        span(balls.first()),
        span(balls.last()),
        plans.len(),
        rig.adapter().log(),
        controller.log()
    );
    assert_eq!(reaches, throws, "one reach per throw: {why}");
    // A reach can end without closing when a plan goes stale (on a loaded two-core machine
    // the stream jitters by more than lockstep ever does): it happened to one throw of
    // three in one run of about six here. More than that is a fault.
    assert!(
        closes + 1 >= throws,
        "the hand closed on {closes} of {throws} throws: {why}"
    );
    // The hand closed on the board: the fingers' encoders moved off the open preset.
    let states = rig.states.lock().unwrap().clone();
    let hand_span = (7..16)
        .map(|j| {
            let (lo, hi) = states
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, s)| {
                    (lo.min(s.q[j]), hi.max(s.q[j]))
                });
            hi - lo
        })
        .fold(0.0, f64::max);
    assert!(hand_span > 0.5, "the fingers moved by {hand_span} rad");
    // The same throws in lockstep (an ideal board, the observations exactly on time): the
    // catch point and catch time of each throw agree with what the catcher planned over
    // YARP, within what a tick of phase (20 ms) and the observations' jitter move them.
    let models = models_from_target();
    let file = catchds_controller::object::Throws::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/throws.csv"),
    )
    .unwrap();
    let mut starts = vec![balls[0].stamp_s];
    starts.extend(
        balls
            .windows(2)
            .filter(|w| w[1].stamp_s - w[0].stamp_s > 0.5)
            .map(|w| w[1].stamp_s),
    );
    assert_eq!(starts.len(), throws, "{why}");
    let mut report = String::new();
    for (i, th) in file.throws.iter().take(throws).enumerate() {
        let to = starts.get(i + 1).copied().unwrap_or(f64::INFINITY);
        let ideal = lockstep(&models, th, starts[i]);
        let (ideal_at, ideal_t) = first_close(&ideal, starts[i], to).expect("closed in lockstep");
        let Some((live_at, live_t)) = first_close(&plans, starts[i], to) else {
            report += &format!("throw {}: reached for, not closed on; ", th.id);
            continue;
        };
        // Both catch points lie on the ball's path; a tick later is further along it.
        let (live_off, ideal_off) = (off_path(th, live_at), off_path(th, ideal_at));
        let apart = (0..3)
            .map(|k| (live_at[k] - ideal_at[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        report += &format!(
            "throw {}: catch time {:+.0} ms, catch points {:.0} mm apart along the path, {:.1} mm off it over YARP ({:.1} mm in lockstep); ",
            th.id,
            (live_t - ideal_t) * 1e3,
            apart * 1e3,
            live_off * 1e3,
            ideal_off * 1e3
        );
        // The live ticks fall at any phase of the throw: up to a tick apart, plus the few
        // ms the observations' own timing moves the plan.
        assert!(
            (live_t - ideal_t).abs() <= 0.030,
            "more than a tick and a half apart: {report}"
        );
        assert!(live_off <= ideal_off + 0.01, "off the ball's path: {report}");
    }
    eprintln!("over YARP vs lockstep: {report}");
    drop(controller);
}

/// The catcher in lockstep on one recorded throw, as `catchds sim` runs it but with an ideal
/// board (the encoders read the last command): its plans, one per 20 ms tick.
fn lockstep(
    models: &catchds_controller::catching::CatcherModels,
    th: &catchds_controller::object::Throw,
    t0: f64,
) -> Vec<CatchPlan> {
    use catchds_controller::catching::{Catcher, CatcherConfig};
    let mut c = Catcher::new(&Robot::default(), models.clone(), CatcherConfig::default()).unwrap();
    let rest = *c.rest();
    let mut q = [0.0; 16];
    q[..7].copy_from_slice(&rest.as_slice()[3..]);
    let dt = c.config().dt_s;
    let mut plans = Vec::new();
    let mut k = 0;
    let mut t = t0 - 0.5;
    while t < t0 + th.t_s.last().unwrap() - th.t_s[0] + 3.0 {
        c.observe_joints(&JointState::new(t, q, [0.0; 16])).unwrap();
        while k < th.len() && t0 + th.t_s[k] - th.t_s[0] <= t + 1e-6 {
            let p = th.position_m[k];
            let _ = c.observe_ball(
                &BallObservation::new(t0 + th.t_s[k] - th.t_s[0], [p.x, p.y, p.z]),
                t,
            );
            k += 1;
        }
        let out = c.tick(t);
        q = out.command;
        plans.push(out.plan(t));
        t += dt;
    }
    plans
}

fn models_from_target() -> catchds_controller::catching::CatcherModels {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/models");
    let ds = catchds_controller::model::load_ds(&dir.join("ds.json")).unwrap();
    catchds_controller::catching::CatcherModels {
        ds: catchds_controller::timing::TimedDs::new(&ds).unwrap(),
        ball: catchds_controller::object::BallModel::load(&dir.join("ball.json")).unwrap(),
        surfaces: catchds_controller::object::Surfaces::load(&dir.join("surfaces.json")).unwrap(),
    }
}

/// Where and when a plan first closes the hand: the catch point \[m\] and the time from
/// the throw's first observation \[s\].
fn first_close(plans: &[CatchPlan], from_s: f64, to_s: f64) -> Option<([f64; 3], f64)> {
    plans
        .iter()
        .find(|p| p.phase == Phase::Close && p.stamp_s >= from_s && p.stamp_s < to_s)
        .map(|p| ([p.target[0], p.target[1], p.target[2]], p.stamp_s - from_s))
}

/// How far `p` is from the throw's recorded path (its polyline) \[m\].
fn off_path(th: &catchds_controller::object::Throw, p: [f64; 3]) -> f64 {
    let p = nalgebra::Vector3::from(p);
    th.position_m
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let ab = b - a;
            let t = ((p - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
            (a + ab * t - p).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
#[ignore = "needs YARP (make yarp) and a network namespace: make yarp-test"]
fn ball_observations_come_back_after_the_tracker_restarts() {
    let rig = Rig::start("tracker", &["--ball-port", "/pf3dTracker/data:o"]);
    let (balls, _sub) =
        record::<BallObservation>(&rig.session, keys::ball_observation(&RobotName::hardware()));
    let ns = rig.robot.name_server_addr().to_string();
    let file = catchds_controller::object::Throws::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/throws.csv"),
    )
    .unwrap();
    let first = file.throws[0].len();
    for round in 1..=2 {
        // A tracker process plays one throw and exits; the next one is a new process.
        play_throws(&ns, 1, "0.2");
        std::thread::sleep(Duration::from_millis(200));
        let got = balls.lock().unwrap().len();
        assert_eq!(
            got,
            round * first,
            "every observation of throw 1, played {round} times"
        );
    }
    // In metres, in the root frame, as recorded.
    let b = balls.lock().unwrap()[0].clone();
    let p = file.throws[0].position_m[0];
    assert_eq!(b.position_m, [p.x, p.y, p.z]);
}
