#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `catchds record demos --from-keys` on the simulated robot: the physics service (realtime,
//! the wire scene for a minute, so no episode ends on the way) drives the arm along a
//! scripted path of two motions, each from rest to rest, with the hand closing on the way
//! out and opening on the way back; the recorder, on the same keys, splits them at rest into
//! two demonstrations whose ξ = [x; o; ρ] starts and ends where the states (through the FK
//! and Eq. 11 inverted) say the arm was; and `catchds train ds` learns a DS from the file.

mod common;

use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use catchds_controller::learning::Demos;
use catchds_robot::hand::{ClosedPreset, Hand};
use catchds_robot::kinematics::{ArmKinematics, JointVector, with_arm};
use catchds_robot::{ArmVersion, HAND_DOF};
use catchds_schemas::codec;
use catchds_schemas::keys::{self, RobotName};
use catchds_schemas::messages::{JointCommand, JointState};
use zenoh::Wait as _;

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn xi(js: &JointState) -> [f64; 7] {
    let kin = ArmKinematics::icub(ArmVersion::V2);
    let pose = kin.fk(&with_arm(&JointVector::zeros(), &js.q[..7]));
    let o = pose.palm_direction();
    let hand: [f64; HAND_DOF] = std::array::from_fn(|i| js.q[7 + i]);
    let rho = Hand::icub(ClosedPreset::Real).grasp_of(&hand).unwrap();
    [
        pose.position_m.x,
        pose.position_m.y,
        pose.position_m.z,
        o.x,
        o.y,
        o.z,
        rho,
    ]
}

fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

#[test]
fn demonstrations_recorded_from_the_keys_of_a_moving_arm_train_a_ds() {
    let dir = common::scratch("record-keys");
    let scenario = dir.join("still.toml");
    std::fs::write(
        &scenario,
        "[scene]\nkind = \"wire\"\n[episode]\nmax_duration_s = 60.0\n",
    )
    .unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", common::free_port());
    let physics = Killed(
        common::catchds()
            .args(["physics", "--robot", "icubSim", "--scenario"])
            .arg(&scenario)
            .args([
                "--zenoh-config",
                "deploy/peer-loopback.json5",
                "--listen",
                &endpoint,
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut c = zenoh::Config::default();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    c.insert_json5("scouting/gossip/enabled", "false").unwrap();
    c.insert_json5("listen/endpoints", "[]").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    let session = zenoh::open(c).wait().unwrap();
    let robot = RobotName::sim();
    let states: Arc<Mutex<Vec<JointState>>> = Arc::default();
    let s2 = states.clone();
    let _sub = session
        .declare_subscriber(keys::joint_state(&robot))
        .callback(move |s| {
            if let Ok(js) = codec::decode::<JointState>(&s.payload().to_bytes()) {
                s2.lock().unwrap().push(js);
            }
        })
        .wait()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while states.lock().unwrap().len() < 10 {
        assert!(Instant::now() < deadline, "no state from the physics service");
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = dir.join("demos.csv");
    let log = dir.join("record.log");
    let mut recorder = Killed(
        common::catchds()
            .args([
                "record",
                "demos",
                "--from-keys",
                "--robot",
                "icubSim",
                "--count",
                "2",
                "--out",
            ])
            .arg(&out)
            .args([
                "--zenoh-config",
                "deploy/peer-loopback.json5",
                "--connect",
                &endpoint,
                "--max-s",
                "40",
            ])
            .env("RUST_LOG", "info,zenoh=warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_secs(1));

    // The script: rest, out to a reach with the hand closing, rest, back, rest, twice.
    let start = states.lock().unwrap().last().unwrap().q.clone();
    let hand = Hand::icub(ClosedPreset::Real);
    let mut goal = start.clone();
    for (j, d) in [(0, -25.0f64), (1, 15.0), (3, -25.0)] {
        goal[j] += d.to_radians();
    }
    let half_closed = hand.joints(0.4).unwrap();
    goal[7..].copy_from_slice(&half_closed);
    let open = hand.joints(1.0).unwrap();
    let mut from = start.clone();
    from[7..].copy_from_slice(&open);
    let mut seq = 0u64;
    let mut marks = Vec::new();
    let publish = |q: &[f64], seq: &mut u64| {
        *seq += 1;
        let stamp = states.lock().unwrap().last().unwrap().stamp_s;
        let mut arr = [0.0; 16];
        arr.copy_from_slice(q);
        session
            .put(
                keys::joint_command(&robot),
                codec::encode(&JointCommand::new(stamp, *seq, arr)),
            )
            .wait()
            .unwrap();
    };
    let segment = |a: &[f64], b: &[f64], secs: f64, seq: &mut u64| {
        let n = (secs / 0.02) as usize;
        for k in 0..=n {
            let s = min_jerk(k as f64 / n as f64);
            let q: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + s * (y - x)).collect();
            publish(&q, seq);
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    segment(&from, &from, 1.0, &mut seq);
    for _ in 0..2 {
        marks.push(states.lock().unwrap().last().unwrap().clone());
        segment(&from, &goal, 1.0, &mut seq);
        segment(&goal, &goal, 1.0, &mut seq);
        marks.push(states.lock().unwrap().last().unwrap().clone());
        segment(&goal, &from, 1.0, &mut seq);
        segment(&from, &from, 1.0, &mut seq);
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = recorder.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the recorder did not stop:\n{}",
            std::fs::read_to_string(&log).unwrap()
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(status.success(), "{text}");
    drop(physics);

    let demos = Demos::read_csv(&out).unwrap();
    assert_eq!(demos.columns, ["x", "y", "z", "ox", "oy", "oz", "rho"]);
    assert_eq!(demos.demos.len(), 2, "{text}");
    // The first demonstration is the first motion out: from the rest before it to the
    // reach, the hand closing from open to ρ = 0.4.
    let d = &demos.demos[0];
    // The slow ends of a minimum-jerk motion are below the start and rest speeds.
    assert!(
        (0.6..=1.6).contains(&d.duration()),
        "a 1 s motion lasted {} s",
        d.duration()
    );
    let (first, last) = (d.x.row(0), d.x.row(d.len() - 1));
    let (want0, want1) = (xi(&marks[0]), xi(&marks[1]));
    let dist = |a: &[f64], b: &[f64]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    assert!(
        dist(first, &want0) < 0.01,
        "starts {:.3} m from the rest before it",
        dist(first, &want0)
    );
    assert!(
        dist(last, &want1) < 0.01,
        "ends {:.3} m from the reach",
        dist(last, &want1)
    );
    assert!(
        dist(first, last) > 0.1,
        "the palm travelled {:.3} m",
        dist(first, last)
    );
    assert!(
        (first[6] - 1.0).abs() < 0.05 && (last[6] - 0.4).abs() < 0.1,
        "ρ {} → {}",
        first[6],
        last[6]
    );
    // The second demonstration is the way back (rest to rest again), the hand opening.
    let back = &demos.demos[1];
    assert!(
        back.x.row(back.len() - 1)[6] > back.x.row(0)[6] + 0.3,
        "the hand opened on the way back"
    );

    // The file trains a DS, as the shipped demonstrations do.
    let model = dir.join("ds.json");
    let train = common::catchds()
        .args(["train", "ds", "--demos"])
        .arg(&out)
        .args(["--k", "2", "--out"])
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        train.status.success(),
        "{}",
        String::from_utf8_lossy(&train.stderr)
    );
    catchds_controller::model::load_ds(&model).unwrap();
}
