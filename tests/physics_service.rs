#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The physics service on a real Zenoh session (two peers on loopback, scouting off): the
//! lockstep step and reset queries, typed errors for bad requests while it keeps stepping,
//! bad commands refused with the last good one in force, commands stamped off the
//! episode's clock refused, a physics fault (injected) answered and recovered from by a
//! reset, the command watchdog, determinism
//! against an in-process `Sim`, and a clean exit of the `catchds physics` process on
//! SIGTERM.

mod common;

use catchds_robot::Robot;
use common::peer_config as config;
use common::{ask, free_port, open, runtime, wait_token};
use std::process::{Command, Stdio};
use std::time::Duration;

use catchds_physics::scenario::Scenario;
use catchds_physics::service::{self, Clock, ServiceConfig};
use catchds_physics::sim::Sim;
use catchds_schemas::codec;
use catchds_schemas::keys::{self, RobotName};
use catchds_schemas::messages::*;
use zenoh::Session;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;

/// Every message `sub` has received so far, decoded, oldest first.
fn drain<M: codec::Message>(sub: &Subscriber<FifoChannelHandler<Sample>>) -> Vec<M> {
    let mut out = Vec::new();
    while let Ok(Some(s)) = sub.try_recv() {
        out.push(codec::decode(&s.payload().to_bytes()).unwrap());
    }
    out
}

/// Waits until the service's liveliness token is visible.
async fn wait_alive(session: &Session, robot: &RobotName) {
    let key = keys::alive(robot, &keys::ServiceName::new("physics").unwrap());
    wait_token(session, &key).await;
}

struct Harness {
    client: Session,
    robot: RobotName,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    server: Option<tokio::task::JoinHandle<service::ServiceStats>>,
}

async fn start(scenario: &str, seed: u64) -> Harness {
    start_with(scenario, seed, |_| {}).await
}

/// [`start`] with a lockstep step waiting at most `command_wait_s` for its command.
async fn start_waiting(scenario: &str, seed: u64, command_wait_s: f64) -> Harness {
    start_with(scenario, seed, |c| c.command_wait_s = command_wait_s).await
}

/// [`start`] with `edit` applied to the service's configuration (lockstep, a step waiting
/// at most 2 s for its command).
async fn start_with(scenario: &str, seed: u64, edit: impl FnOnce(&mut ServiceConfig)) -> Harness {
    let port = free_port();
    let server_session = open(config(Some(port), None)).await;
    let client = open(config(None, Some(port))).await;
    let robot = RobotName::sim();
    let mut cfg = ServiceConfig::new(Robot::default(), Scenario::builtin(scenario).unwrap());
    cfg.clock = Clock::Lockstep;
    cfg.seed = seed;
    cfg.command_wait_s = 2.0;
    edit(&mut cfg);
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(async move {
        let stats = service::run(&server_session, cfg, async {
            let _ = rx.await;
        })
        .await
        .unwrap();
        server_session.close().await.unwrap();
        stats
    });
    wait_alive(&client, &robot).await;
    Harness {
        client,
        robot,
        stop: Some(tx),
        server: Some(server),
    }
}

impl Harness {
    async fn step(&self, request: StepRequest) -> Result<StepReply, ServiceError> {
        ask(
            &self.client,
            &keys::sim_step(&self.robot),
            codec::encode(&request),
        )
        .await
    }

    async fn reset(&self, scenario: &str, seed: u64) -> Result<ResetReply, ServiceError> {
        ask(
            &self.client,
            &keys::sim_reset(&self.robot),
            codec::encode(&ResetRequest::new(scenario, seed)),
        )
        .await
    }

    /// A publisher on the robot's `right_arm/command`.
    async fn commands(&self) -> Publisher<'static> {
        self.client
            .declare_publisher(keys::joint_command(&self.robot))
            .await
            .unwrap()
    }

    /// A subscriber on `key`.
    async fn subscribe(&self, key: String) -> Subscriber<FifoChannelHandler<Sample>> {
        self.client.declare_subscriber(key).await.unwrap()
    }

    async fn stop(mut self) -> service::ServiceStats {
        let _ = self.stop.take().unwrap().send(());
        let stats = self.server.take().unwrap().await.unwrap();
        self.client.close().await.unwrap();
        stats
    }
}

#[test]
fn bad_requests_get_typed_errors_and_the_service_keeps_stepping() {
    runtime().block_on(async {
        let h = start("throw", 1).await;
        let step_key = keys::sim_step(&h.robot);
        let reset_key = keys::sim_reset(&h.robot);

        let garbage = ask::<StepReply>(&h.client, &step_key, vec![0xc1, 0x00, 0x13]).await;
        assert_eq!(garbage.unwrap_err().kind, ErrorKind::BadRequest);
        let zero = h.step(StepRequest::new(0)).await.unwrap_err();
        assert_eq!(zero.kind, ErrorKind::BadRequest);
        assert!(zero.message.contains("periods"), "{}", zero.message);
        let unknown = h.reset("trampoline", 3).await.unwrap_err();
        assert_eq!(unknown.kind, ErrorKind::UnknownScenario);
        assert!(
            unknown.message.contains("throw"),
            "lists the known ones: {}",
            unknown.message
        );
        let bad_name = ask::<ResetReply>(&h.client, &reset_key, b"\x93\x01\x02\x03".to_vec()).await;
        assert_eq!(bad_name.unwrap_err().kind, ErrorKind::BadRequest);
        // Waiting for a command stamped after the world's clock: no command can ever answer
        // it, so it is refused at once instead of holding the next steps for the command wait.
        for _ in 0..10 {
            let ahead = h
                .step(StepRequest::new(1).after_command(1e300))
                .await
                .unwrap_err();
            assert_eq!(ahead.kind, ErrorKind::BadRequest);
            assert!(
                ahead.message.contains("ahead of the world's clock"),
                "{}",
                ahead.message
            );
        }

        // Still serving: steps advance time by 20 ms per period.
        let r = h.step(StepRequest::new(5)).await.unwrap();
        assert!((r.stamp_s - 0.1).abs() < 1e-9, "{}", r.stamp_s);
        let r = h.reset("slope", 9).await.unwrap();
        assert_eq!((r.scenario.as_str(), r.seed, r.episode), ("slope", 9, 2));
        let r = h.step(StepRequest::new(1)).await.unwrap();
        assert!((r.stamp_s - 0.02).abs() < 1e-9);
        let stats = h.stop().await;
        assert_eq!(stats.requests_refused, 14);
        assert_eq!(stats.periods, 6);
    });
}

#[test]
fn bad_commands_are_refused_counted_and_the_last_good_one_stays_in_force() {
    runtime().block_on(async {
        let h = start("throw", 2).await;
        let publisher = h.commands().await;
        let states = h.subscribe(keys::joint_state(&h.robot)).await;

        // A good command: the elbow to 60°.
        let sim = Sim::new(&Robot::default(), &Scenario::builtin("throw").unwrap(), 2).unwrap();
        let mut q = sim.hold_command();
        q[3] = 60f64.to_radians();
        publisher
            .put(codec::encode(&JointCommand::new(0.0, 1, q)))
            .await
            .unwrap();
        h.step(StepRequest::new(1).after_command(0.0)).await.unwrap();

        // Then garbage, a NaN, and a wrong length, interleaved with steps.
        publisher.put(vec![1u8, 2, 3]).await.unwrap();
        let mut nan = JointCommand::new(0.02, 2, q);
        nan.q[0] = f64::NAN;
        publisher.put(codec::encode(&nan)).await.unwrap();
        let mut short = JointCommand::new(0.02, 3, q);
        short.q.truncate(7);
        publisher.put(codec::encode(&short)).await.unwrap();
        // Keep the good command alive past the watchdog with repeats.
        let mut last = None;
        for k in 1..=25u64 {
            let stamp = k as f64 * 0.02;
            publisher
                .put(codec::encode(&JointCommand::new(stamp, 10 + k, q)))
                .await
                .unwrap();
            last = Some(h.step(StepRequest::new(1).after_command(stamp)).await.unwrap());
        }
        let last = last.unwrap();
        assert_eq!(last.commands_refused, 3);
        assert!(!last.command_late);
        // The newest published state has the elbow at 60°.
        let newest = drain::<JointState>(&states)
            .pop()
            .expect("joint states are published");
        assert!(
            (newest.q[3] - q[3]).abs() < 1f64.to_radians(),
            "elbow {}",
            newest.q[3]
        );
        assert!(newest.q.iter().all(|v| v.is_finite()));
        let stats = h.stop().await;
        assert_eq!(stats.commands_refused, 3);
        assert_eq!(stats.watchdog_trips, 0);
    });
}

#[test]
fn commands_stamped_off_the_episode_clock_move_nothing_and_release_no_step() {
    runtime().block_on(async {
        let h = start_waiting("throw", 4, 1.0).await;
        let publisher = h.commands().await;
        let states = h.subscribe(keys::joint_state(&h.robot)).await;
        let newest_elbow = || {
            drain::<JointState>(&states)
                .pop()
                .expect("joint states are published")
                .q[3]
        };
        let hold = Sim::new(&Robot::default(), &Scenario::builtin("throw").unwrap(), 5)
            .unwrap()
            .hold_command();
        let (mut near, mut far) = (hold, hold);
        near[3] = hold[3] + 10f64.to_radians();
        far[3] = 95f64.to_radians();
        // An episode of 0.2 s under good commands.
        for k in 0..10u64 {
            let stamp = k as f64 * 0.02;
            publisher
                .put(codec::encode(&JointCommand::new(stamp, k, near)))
                .await
                .unwrap();
            let r = h.step(StepRequest::new(1).after_command(stamp)).await.unwrap();
            assert!(!r.command_late, "step {k}");
        }
        h.reset("throw", 5).await.unwrap();
        // The old episode's last answer arrives after the reset, stamped on its clock.
        publisher
            .put(codec::encode(&JointCommand::new(0.2, 10, far)))
            .await
            .unwrap();
        let r = h.step(StepRequest::new(5).after_command(0.0)).await.unwrap();
        assert!(r.command_late, "the stale command released the step");
        assert_eq!(r.commands_refused, 1);
        let elbow = newest_elbow();
        assert!(
            (elbow - hold[3]).abs() < 2f64.to_radians(),
            "the elbow went to {}° (hold {}°) on a command from before the reset",
            elbow.to_degrees(),
            hold[3].to_degrees()
        );
        // This episode's commands are taken; one older than the newest is not.
        publisher
            .put(codec::encode(&JointCommand::new(0.1, 11, near)))
            .await
            .unwrap();
        publisher
            .put(codec::encode(&JointCommand::new(0.08, 12, far)))
            .await
            .unwrap();
        for k in 0..5u64 {
            let stamp = 0.1 + k as f64 * 0.02;
            if k > 0 {
                publisher
                    .put(codec::encode(&JointCommand::new(stamp, 12 + k, near)))
                    .await
                    .unwrap();
            }
            let r = h.step(StepRequest::new(1).after_command(stamp)).await.unwrap();
            assert!(!r.command_late, "step {k} after the reset");
        }
        let elbow = newest_elbow();
        assert!(
            (elbow - near[3]).abs() < 2f64.to_radians(),
            "elbow {}°, commanded {}°",
            elbow.to_degrees(),
            near[3].to_degrees()
        );
        let stats = h.stop().await;
        assert_eq!(stats.commands_refused, 2);
        assert_eq!(stats.commands_accepted, 15);
    });
}

#[test]
fn a_physics_fault_ends_the_episode_with_an_event_and_the_next_reset_rebuilds_the_world() {
    runtime().block_on(async {
        let h = start_with("throw", 6, |c| c.fault_at_s = Some(0.1)).await;
        let events = h.subscribe(keys::sim_events(&h.robot)).await;
        tokio::time::sleep(Duration::from_millis(100)).await;
        let r = h.step(StepRequest::new(5)).await.unwrap();
        assert!(r.outcome.is_none() && (r.stamp_s - 0.1).abs() < 1e-9);
        let e = h.step(StepRequest::new(1)).await.unwrap_err();
        assert_eq!(e.kind, ErrorKind::Fault);
        assert!(e.message.contains("injected by a test"), "{}", e.message);
        let e = h.step(StepRequest::new(1)).await.unwrap_err();
        assert_eq!(e.kind, ErrorKind::Fault);
        assert!(e.message.contains("send a reset"), "{}", e.message);
        let event = tokio::time::timeout(Duration::from_secs(5), events.recv_async())
            .await
            .expect("no sim/events after the fault")
            .unwrap();
        let event = codec::decode::<EpisodeEvent>(&event.payload().to_bytes()).unwrap();
        assert_eq!((event.episode, event.outcome), (1, Outcome::Missed));
        assert!(event.reason.starts_with("physics fault"), "{}", event.reason);
        // The service serves on: the next reset rebuilds the world, and it steps again.
        let r = h.reset("throw", 7).await.unwrap();
        assert_eq!(r.episode, 2);
        let r = h.step(StepRequest::new(2)).await.unwrap();
        assert!((r.stamp_s - 0.04).abs() < 1e-9, "{}", r.stamp_s);
        assert!(r.outcome.is_none());
        let stats = h.stop().await;
        assert_eq!((stats.faults, stats.requests_refused), (1, 2));
    });
}

#[test]
fn the_watchdog_holds_the_arm_when_commands_stop() {
    runtime().block_on(async {
        let h = start("throw", 3).await;
        let publisher = h.commands().await;
        let sim = Sim::new(&Robot::default(), &Scenario::builtin("throw").unwrap(), 3).unwrap();
        let start_q = sim.hold_command();
        // Command a fast elbow move once, then go silent.
        let mut q = start_q;
        q[3] = 95f64.to_radians();
        publisher
            .put(codec::encode(&JointCommand::new(0.0, 1, q)))
            .await
            .unwrap();
        h.step(StepRequest::new(1).after_command(0.0)).await.unwrap();
        let states = h.subscribe(keys::joint_state(&h.robot)).await;
        // 100 ms later the watchdog trips: the elbow stops where it is, short of 95°.
        h.step(StepRequest::new(30)).await.unwrap();
        let seen = drain::<JointState>(&states);
        let last = seen.last().expect("states");
        assert!(
            last.q[3] < 90f64.to_radians() && last.q[3] > start_q[3] + 5f64.to_radians(),
            "elbow {}° (start {}°): it should have stopped between",
            last.q[3].to_degrees(),
            start_q[3].to_degrees()
        );
        let tail: Vec<f64> = seen.iter().rev().take(20).map(|s| s.q[3]).collect();
        let spread =
            tail.iter().cloned().fold(f64::MIN, f64::max) - tail.iter().cloned().fold(f64::MAX, f64::min);
        assert!(
            spread < 0.5f64.to_radians(),
            "the held elbow drifts {}°",
            spread.to_degrees()
        );
        let stats = h.stop().await;
        assert_eq!(stats.watchdog_trips, 1);
    });
}

/// The arm follows a command for exactly `watchdog_s` (0.1 s, five periods) after it
/// arrived, and holds from the first period that would run past it: a command sent at 0 s
/// drives the periods starting at 0.00–0.08 s; the one starting at 0.10 s holds.
#[test]
fn the_watchdog_holds_from_the_first_period_past_100_ms() {
    runtime().block_on(async {
        for (periods, trips) in [(5, 0), (6, 1)] {
            let h = start("throw", 3).await;
            let publisher = h.commands().await;
            let q = Sim::new(&Robot::default(), &Scenario::builtin("throw").unwrap(), 3)
                .unwrap()
                .hold_command();
            publisher
                .put(codec::encode(&JointCommand::new(0.0, 1, q)))
                .await
                .unwrap();
            h.step(StepRequest::new(1).after_command(0.0)).await.unwrap();
            h.step(StepRequest::new(periods - 1)).await.unwrap();
            let stats = h.stop().await;
            assert_eq!(
                stats.watchdog_trips, trips,
                "after {periods} periods of one command at 0 s"
            );
        }
    });
}

/// On the realtime clock a command answering a state older than the watchdog (a
/// controller working through the states queued while it was stopped) is refused; one
/// answering the newest state is taken.
#[test]
fn a_realtime_service_refuses_a_command_answering_a_stale_state() {
    runtime().block_on(async {
        let h = start_with("throw", 3, |c| {
            c.clock = Clock::Realtime;
            c.auto_reset_s = None;
        })
        .await;
        let publisher = h.commands().await;
        let states = h.subscribe(keys::joint_state(&h.robot)).await;
        tokio::time::sleep(Duration::from_millis(400)).await;
        let newest = drain::<JointState>(&states).last().expect("states").clone();
        assert!(newest.stamp_s > 0.2, "the clock is at {} s", newest.stamp_s);
        let q: [f64; 16] = newest.q.clone().try_into().unwrap();
        for (stamp, seq) in [(0.0, 1), (newest.stamp_s, 2)] {
            publisher
                .put(codec::encode(&JointCommand::new(stamp, seq, q)))
                .await
                .unwrap();
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        let stats = h.stop().await;
        assert_eq!(
            (stats.commands_refused, stats.commands_accepted),
            (1, 1),
            "a command stamped 0 s at {} s, then one answering the newest state",
            newest.stamp_s
        );
    });
}

#[test]
fn lockstep_service_traces_match_the_in_process_sim_bit_for_bit() {
    runtime().block_on(async {
        for (scenario, seed) in [("throw", 11u64), ("wire", 12)] {
            let h = start(scenario, seed + 1000).await;
            let states = h.subscribe(keys::joint_state(&h.robot)).await;
            let balls = h.subscribe(keys::ball_observation(&h.robot)).await;
            h.reset(scenario, seed).await.unwrap();
            let publisher = h.commands().await;
            let mut sim = Sim::new(&Robot::default(), &Scenario::builtin(scenario).unwrap(), seed).unwrap();
            let base = sim.hold_command();
            let mut expect_states = Vec::new();
            let mut expect_balls = Vec::new();
            sim.drain_joint_states(&mut expect_states);
            sim.drain_ball_observations(&mut expect_balls);
            for k in 0..40u64 {
                let mut q = base;
                q[0] += 0.3 * (k as f64 * 0.1).sin();
                q[3] += 0.2 * (k as f64 * 0.07).sin();
                let stamp = k as f64 * 0.02;
                publisher
                    .put(codec::encode(&JointCommand::new(stamp, k, q)))
                    .await
                    .unwrap();
                let r = h.step(StepRequest::new(1).after_command(stamp)).await.unwrap();
                assert!(!r.command_late);
                sim.step_control(&q).unwrap();
                sim.drain_joint_states(&mut expect_states);
                sim.drain_ball_observations(&mut expect_balls);
            }
            // Zenoh on one link delivers in order; give the last samples a moment.
            tokio::time::sleep(Duration::from_millis(200)).await;
            let got_states = drain::<JointState>(&states);
            let got_balls = drain::<BallObservation>(&balls);
            // The service's first episode (another seed) may have published before we
            // subscribed; the reset's episode is the tail of what arrived.
            assert!(!expect_states.is_empty() && !expect_balls.is_empty());
            assert!(got_states.len() >= expect_states.len(), "{scenario}: states lost");
            assert!(
                got_balls.len() >= expect_balls.len(),
                "{scenario}: observations lost"
            );
            let got_states = &got_states[got_states.len() - expect_states.len()..];
            let got_balls = &got_balls[got_balls.len() - expect_balls.len()..];
            assert_eq!(got_states, &expect_states[..], "{scenario}: joint states differ");
            assert_eq!(
                got_balls,
                &expect_balls[..],
                "{scenario}: ball observations differ"
            );
            h.stop().await;
        }
    });
}

#[test]
fn the_physics_process_exits_cleanly_on_sigterm() {
    let port = free_port();
    let child = Command::new(env!("CARGO_BIN_EXE_catchds"))
        .args(["physics", "--clock", "realtime", "--scenario", "throw"])
        .args(["--zenoh-config", "deploy/peer-loopback.json5"])
        .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("RUST_LOG", "info")
        .env_remove("ZENOH_CONFIG")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for its token, then look at the realtime state stream for a moment.
    runtime().block_on(async {
        let client = open(config(None, Some(port))).await;
        wait_alive(&client, &RobotName::sim()).await;
        let states = client
            .declare_subscriber(keys::joint_state(&RobotName::sim()))
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let mut n = 0;
        while let Ok(Some(_)) = states.try_recv() {
            n += 1;
        }
        assert!(n >= 20, "only {n} joint states in 0.5 s of realtime");
        client.close().await.unwrap();
    });
    let pid = child.id().to_string();
    let killed = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}: {err}", out.status);
    assert!(err.contains("physics service stopped"), "{err}");
}
