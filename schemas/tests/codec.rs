#![allow(clippy::unwrap_used)]
//! The wire codec: golden byte vectors pin every message (changing one is a protocol
//! change), property-based round trips, and every kind of bad payload refused with an
//! error that names the field.

use catchds_schemas::codec::{self, CodecError, Message};
use catchds_schemas::*;
use proptest::prelude::*;

mod common;
use common::samples::*;

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
#[ignore = "prints the current encodings, for writing golden vectors after a protocol change"]
fn print_golden() {
    println!(
        "ball_observation {}",
        hex(&codec::encode(&BallObservation::new(1.25, [-1.0, 0.5, 0.25])))
    );
    println!(
        "reset_request {}",
        hex(&codec::encode(&ResetRequest::new("throw", 42)))
    );
    println!("joint_state {}", hex(&codec::encode(&joint_state())));
    println!("joint_command {}", hex(&codec::encode(&joint_command())));
    println!("catch_plan {}", hex(&codec::encode(&catch_plan())));
    println!("reset_reply {}", hex(&codec::encode(&reset_reply())));
    println!("episode_event {}", hex(&codec::encode(&episode_event())));
    println!("step_request {}", hex(&codec::encode(&step_request())));
    println!("step_reply {}", hex(&codec::encode(&step_reply())));
    println!("service_error {}", hex(&codec::encode(&service_error())));
}
/// A golden vector: the message's bytes as of PROTOCOL_VERSION 1.
fn golden<M: Message + PartialEq + std::fmt::Debug>(m: &M, expected_hex: &str) {
    let bytes = codec::encode(m);
    assert_eq!(
        hex(&bytes),
        expected_hex,
        "{} changed on the wire: bump PROTOCOL_VERSION",
        M::NAME
    );
    let back: M = codec::decode(&bytes).unwrap();
    assert_eq!(&back, m);
}

#[test]
fn golden_ball_observation() {
    // 0x83: a map of 3; a7 "version" 01; a7 "stamp_s" cb <f64 1.25>; aa "position_m" 93 [f64 ×3].
    golden(
        &BallObservation::new(1.25, [-1.0, 0.5, 0.25]),
        "83a776657273696f6e01a77374616d705f73cb3ff4000000000000aa706f736974696f6e5f6d93cbbff0000000000000cb3fe0000000000000cb3fd0000000000000",
    );
}

#[test]
fn golden_reset_request() {
    golden(
        &ResetRequest::new("throw", 42),
        "83a776657273696f6e01a87363656e6172696fa57468726f77a4736565642a",
    );
}

#[test]
fn golden_joint_state() {
    golden(
        &joint_state(),
        "84a776657273696f6e01a77374616d705f73cb3ff8000000000000a171dc0010cb0000000000000000cb3fc0000000000000cb3fd0000000000000cb3fd8000000000000cb3fe0000000000000cb3fe4000000000000cb3fe8000000000000cb3fec000000000000cb3ff0000000000000cb3ff2000000000000cb3ff4000000000000cb3ff6000000000000cb3ff8000000000000cb3ffa000000000000cb3ffc000000000000cb3ffe000000000000a471646f74dc0010cb8000000000000000cbbfe0000000000000cbbff0000000000000cbbff8000000000000cbc000000000000000cbc004000000000000cbc008000000000000cbc00c000000000000cbc010000000000000cbc012000000000000cbc014000000000000cbc016000000000000cbc018000000000000cbc01a000000000000cbc01c000000000000cbc01e000000000000",
    );
}

#[test]
fn golden_joint_command() {
    golden(
        &joint_command(),
        "84a776657273696f6e01a77374616d705f73cb4000000000000000a373657107a171dc0010cb0000000000000000cb0000000000000000cb0000000000000000cb3fe8000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000cb0000000000000000",
    );
}

#[test]
fn golden_catch_plan() {
    golden(
        &catch_plan(),
        "88a776657273696f6e01a77374616d705f73cb3fe0000000000000a9636174636861626c65c3a674617267657497cbbfd0000000000000cb3fc0000000000000cb0000000000000000cb3ff0000000000000cb0000000000000000cb0000000000000000cb0000000000000000aa6475726174696f6e5f73cb3fe8000000000000ab7072656469637465645f73cb3fea000000000000a66c616d626461cb3ff4000000000000a57068617365a57265616368",
    );
}

#[test]
fn golden_reset_reply() {
    golden(
        &reset_reply(),
        "85a776657273696f6e01a7657069736f646503a87363656e6172696fa57468726f77a4736565642aa77374616d705f73cb0000000000000000",
    );
}

#[test]
fn golden_episode_event() {
    golden(
        &episode_event(),
        "88a776657273696f6e01a7657069736f646503a77374616d705f73cb4004000000000000a76f7574636f6d65a6636175676874ae636f6e746163745f74696d655f73cb3ff4000000000000b063617463685f706f736974696f6e5f6d93cbbfd0000000000000cb3fc0000000000000cb0000000000000000b962616c6c5f73706565645f61745f636f6e746163745f6d7073cb4012000000000000a6726561736f6eaf62616c6c2068656c6420302e352073",
    );
}

#[test]
fn golden_step_request() {
    // 0x83: version 01; a7 "periods" 05; b5 "after_command_stamp_s" cb <f64 0.25>.
    golden(
        &step_request(),
        "83a776657273696f6e01a7706572696f647305b561667465725f636f6d6d616e645f7374616d705f73cb3fd0000000000000",
    );
}

#[test]
fn golden_step_reply() {
    // 0x86: ...; a7 "outcome" c0 (nil); b0 "commands_refused" 02; ac "command_late" c2 (false).
    golden(
        &step_reply(),
        "86a776657273696f6e01a7657069736f646503a77374616d705f73cb3fe0000000000000a76f7574636f6d65c0b0636f6d6d616e64735f7265667573656402ac636f6d6d616e645f6c617465c2",
    );
}

#[test]
fn golden_service_error() {
    // 0x83: version 01; a4 "kind" b0 "unknown_scenario"; a7 "message" a2 "no".
    golden(
        &service_error(),
        "83a776657273696f6e01a46b696e64b0756e6b6e6f776e5f7363656e6172696fa76d657373616765a26e6f",
    );
}

#[test]
fn step_requests_out_of_range_are_refused() {
    for periods in [0u32, MAX_STEP_PERIODS + 1] {
        let bytes = codec::encode(&StepRequest::new(periods));
        match codec::decode::<StepRequest>(&bytes) {
            Err(CodecError::Invalid { field, .. }) => assert_eq!(field, "periods"),
            other => panic!("periods {periods}: expected Invalid, got {other:?}"),
        }
    }
    let nan = StepRequest::new(1).after_command(f64::NAN);
    assert!(codec::decode::<StepRequest>(&codec::encode(&nan)).is_err());
    let ok: StepRequest = codec::decode(&codec::encode(&StepRequest::new(MAX_STEP_PERIODS))).unwrap();
    assert_eq!(ok.periods, MAX_STEP_PERIODS);
}

fn malformed_field<M: Message + std::fmt::Debug>(bytes: &[u8]) -> String {
    match codec::decode::<M>(bytes) {
        Err(CodecError::Malformed { field, .. }) => field,
        other => panic!("expected Malformed, got {other:?}"),
    }
}

/// Re-encodes a message after editing it as a generic MessagePack value.
fn edited<M: Message>(m: &M, f: impl FnOnce(&mut Vec<(rmpv::Value, rmpv::Value)>)) -> Vec<u8> {
    let bytes = codec::encode(m);
    let mut v = rmpv::decode::read_value(&mut &bytes[..]).unwrap();
    let rmpv::Value::Map(entries) = &mut v else {
        panic!("not a map")
    };
    f(entries);
    let mut out = Vec::new();
    rmpv::encode::write_value(&mut out, &v).unwrap();
    out
}

fn set(entries: &mut Vec<(rmpv::Value, rmpv::Value)>, key: &str, value: rmpv::Value) {
    for (k, v) in entries.iter_mut() {
        if k.as_str() == Some(key) {
            *v = value;
            return;
        }
    }
    entries.push((key.into(), value));
}

/// Decodes `bytes` as a `JointCommand`, expecting the refusal of protocol version `got`.
fn refused_as_version(bytes: &[u8], got: u16) -> CodecError {
    let err = codec::decode::<JointCommand>(bytes).unwrap_err();
    let want = CodecError::Version {
        message: "JointCommand",
        expected: 1,
        got,
    };
    assert_eq!(err, want);
    err
}

#[test]
fn wrong_version_is_refused_with_both_versions() {
    let bytes = edited(&joint_command(), |e| set(e, "version", 9.into()));
    let err = refused_as_version(&bytes, 9);
    assert!(err.to_string().contains("same catchds release"), "{err}");
}

#[test]
fn another_version_with_other_fields_is_refused_as_another_version() {
    // A later protocol that added a field (and dropped one): not "malformed", but the
    // version it is.
    let bytes = edited(&joint_command(), |e| {
        set(e, "version", 2.into());
        set(e, "stiffness", rmpv::Value::Array(vec![1.0.into(); 16]));
        e.retain(|(k, _)| k.as_str() != Some("seq"));
    });
    refused_as_version(&bytes, 2);
    // This version with the same unknown field is still malformed, and says which field.
    let bytes = edited(&joint_command(), |e| {
        set(e, "stiffness", rmpv::Value::Array(vec![1.0.into(); 16]))
    });
    match codec::decode::<JointCommand>(&bytes) {
        Err(CodecError::Malformed { field, reason, .. }) => {
            assert!(
                reason.contains("stiffness") || field.contains("stiffness"),
                "{field}: {reason}"
            )
        }
        other => panic!("expected Malformed, got {other:?}"),
    }
}

#[test]
fn wrong_length_names_the_field() {
    let short = edited(&joint_command(), |e| {
        set(e, "q", rmpv::Value::Array(vec![0.0.into(); 15]))
    });
    match codec::decode::<JointCommand>(&short) {
        Err(CodecError::Length {
            field: "q",
            expected: 16,
            got: 15,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    let long = edited(&joint_state(), |e| {
        set(e, "qdot", rmpv::Value::Array(vec![0.0.into(); 17]))
    });
    assert!(matches!(
        codec::decode::<JointState>(&long),
        Err(CodecError::Length {
            field: "qdot",
            got: 17,
            ..
        })
    ));
    let pos = edited(&BallObservation::new(0.0, [0.0; 3]), |e| {
        set(e, "position_m", rmpv::Value::Array(vec![1.0.into(); 2]))
    });
    assert_eq!(malformed_field::<BallObservation>(&pos), "position_m");
}

#[test]
fn non_finite_values_are_refused_with_their_index() {
    let mut c = joint_command();
    c.q[5] = f64::NAN;
    let err = codec::decode::<JointCommand>(&codec::encode(&c)).unwrap_err();
    assert!(
        matches!(&err, CodecError::NonFinite { field, .. } if field == "q[5]"),
        "{err:?}"
    );
    let b = BallObservation::new(f64::INFINITY, [0.0; 3]);
    assert!(matches!(
        codec::decode::<BallObservation>(&codec::encode(&b)),
        Err(CodecError::NonFinite { .. })
    ));
    let mut p = catch_plan();
    p.lambda = f64::NEG_INFINITY;
    assert!(codec::decode::<CatchPlan>(&codec::encode(&p)).is_err());
    let mut e = episode_event();
    e.catch_position_m = Some([0.0, f64::NAN, 0.0]);
    let err = codec::decode::<EpisodeEvent>(&codec::encode(&e)).unwrap_err();
    assert!(err.to_string().contains("catch_position_m[1]"), "{err}");
}

#[test]
fn a_prediction_with_a_bad_step_too_many_points_or_a_non_finite_point_is_refused() {
    let mut p = BallPrediction::new(0.5, 0.05);
    p.positions_m.extend([[-1.0, 0.2, 0.3], [-0.9, 0.2, 0.28]]);
    assert_eq!(codec::decode::<BallPrediction>(&codec::encode(&p)).unwrap(), p);
    let mut nan = p.clone();
    nan.positions_m[1][2] = f64::NAN;
    let err = codec::decode::<BallPrediction>(&codec::encode(&nan)).unwrap_err();
    assert!(
        matches!(&err, CodecError::NonFinite { field, .. } if field == "positions_m[1][2]"),
        "{err:?}"
    );
    for dt in [0.0, -0.01, f64::NAN] {
        let mut bad = p.clone();
        bad.dt_s = dt;
        let err = codec::decode::<BallPrediction>(&codec::encode(&bad)).unwrap_err();
        assert!(err.to_string().contains("dt_s"), "{err}");
    }
    let mut long = p.clone();
    long.positions_m = vec![[0.0; 3]; MAX_PREDICTION_POINTS + 1];
    let err = codec::decode::<BallPrediction>(&codec::encode(&long)).unwrap_err();
    assert!(err.to_string().contains("at most 64"), "{err}");
    long.positions_m.pop();
    assert!(codec::decode::<BallPrediction>(&codec::encode(&long)).is_ok());
}

#[test]
fn trailing_bytes_missing_and_unknown_fields_are_refused() {
    let mut bytes = codec::encode(&reset_reply());
    bytes.push(0xc0);
    assert_eq!(
        codec::decode::<ResetReply>(&bytes),
        Err(CodecError::TrailingBytes {
            message: "ResetReply",
            extra: 1
        })
    );
    let extra = edited(&reset_reply(), |e| set(e, "surprise", 1.into()));
    let err = codec::decode::<ResetReply>(&extra).unwrap_err().to_string();
    assert!(err.contains("surprise"), "{err}");
    let missing = edited(&reset_reply(), |e| e.retain(|(k, _)| k.as_str() != Some("seed")));
    let err = codec::decode::<ResetReply>(&missing).unwrap_err().to_string();
    assert!(err.contains("seed"), "{err}");
    let wrong_type = edited(&catch_plan(), |e| set(e, "catchable", "yes".into()));
    assert_eq!(malformed_field::<CatchPlan>(&wrong_type), "catchable");
    let bad_phase = edited(&catch_plan(), |e| set(e, "phase", "dance".into()));
    assert_eq!(malformed_field::<CatchPlan>(&bad_phase), "phase");
    for garbage in [&b""[..], &b"\xff\xff"[..], &b"hello"[..], &[0x93, 0x01][..]] {
        assert!(codec::decode::<JointState>(garbage).is_err());
    }
    // A message of another type is not this one.
    assert!(codec::decode::<JointState>(&codec::encode(&joint_command())).is_err());
}

#[test]
fn bad_scenario_names_are_refused() {
    for bad in ["", "../etc", "a b", &"x".repeat(200)] {
        let bytes = codec::encode(&ResetRequest::new(bad, 1));
        assert!(
            matches!(
                codec::decode::<ResetRequest>(&bytes),
                Err(CodecError::Invalid {
                    field: "scenario",
                    ..
                })
            ),
            "{bad:?}"
        );
    }
}

fn finite() -> impl Strategy<Value = f64> {
    -1e6f64..1e6
}

proptest! {
    #[test]
    fn joint_state_round_trips(stamp in finite(), q in prop::array::uniform16(finite()), qd in prop::array::uniform16(finite())) {
        let m = JointState::new(stamp, q, qd);
        prop_assert_eq!(codec::decode::<JointState>(&codec::encode(&m)).unwrap(), m);
    }

    #[test]
    fn joint_command_round_trips(stamp in finite(), seq in any::<u64>(), q in prop::array::uniform16(finite())) {
        let m = JointCommand::new(stamp, seq, q);
        prop_assert_eq!(codec::decode::<JointCommand>(&codec::encode(&m)).unwrap(), m);
    }

    #[test]
    fn ball_observation_round_trips(stamp in finite(), p in prop::array::uniform3(finite())) {
        let m = BallObservation::new(stamp, p);
        prop_assert_eq!(codec::decode::<BallObservation>(&codec::encode(&m)).unwrap(), m);
    }

    #[test]
    fn catch_plan_round_trips(stamp in finite(), c in any::<bool>(), t in prop::array::uniform7(finite()),
                              d in finite(), p in finite(), l in finite(), ph in 0usize..6) {
        let phase = [Phase::Wait, Phase::Track, Phase::Reach, Phase::Close, Phase::Hold, Phase::Return][ph];
        let m = CatchPlan { version: PROTOCOL_VERSION, stamp_s: stamp, catchable: c, target: t,
                            duration_s: d, predicted_s: p, lambda: l, phase };
        prop_assert_eq!(codec::decode::<CatchPlan>(&codec::encode(&m)).unwrap(), m);
    }

    #[test]
    fn ball_prediction_round_trips(stamp in finite(), dt in 1e-3f64..1.0,
                                   pts in prop::collection::vec(prop::array::uniform3(finite()), 0..=64)) {
        let mut m = BallPrediction::new(stamp, dt);
        m.positions_m = pts;
        prop_assert_eq!(codec::decode::<BallPrediction>(&codec::encode(&m)).unwrap(), m);
    }

    #[test]
    fn reset_round_trips(name in "[A-Za-z0-9_-]{1,40}", seed in any::<u64>(), ep in any::<u64>(), stamp in finite()) {
        let r = ResetRequest::new(name.clone(), seed);
        prop_assert_eq!(codec::decode::<ResetRequest>(&codec::encode(&r)).unwrap(), r);
        let rep = ResetReply { version: PROTOCOL_VERSION, episode: ep, scenario: name, seed, stamp_s: stamp };
        prop_assert_eq!(codec::decode::<ResetReply>(&codec::encode(&rep)).unwrap(), rep);
    }

    #[test]
    fn episode_event_round_trips(ep in any::<u64>(), stamp in finite(), o in 0usize..3,
                                 t in prop::option::of(finite()), p in prop::option::of(prop::array::uniform3(finite())),
                                 v in prop::option::of(finite()), reason in ".{0,60}") {
        let outcome = [Outcome::Caught, Outcome::Missed, Outcome::Rejected][o];
        let m = EpisodeEvent { version: PROTOCOL_VERSION, episode: ep, stamp_s: stamp, outcome,
                               contact_time_s: t, catch_position_m: p, ball_speed_at_contact_mps: v, reason };
        prop_assert_eq!(codec::decode::<EpisodeEvent>(&codec::encode(&m)).unwrap(), m);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = codec::decode::<JointState>(&bytes);
        let _ = codec::decode::<EpisodeEvent>(&bytes);
        let _ = codec::decode::<CatchPlan>(&bytes);
        let _ = codec::decode::<BallPrediction>(&bytes);
    }
}

/// Regression: rmp-serde reads a struct from an array of its fields in order, so
/// `[1, 0.0, 1, [0.0; 16]]` decoded as a `JointCommand` although the wire has named fields
/// only. Every message refuses anything but a map, whatever its contents.
#[test]
fn array_form_and_bare_values_are_refused_for_every_message() {
    let mut buf = Vec::new();
    let array = rmpv::Value::Array(vec![
        1.into(),
        0.0.into(),
        1.into(),
        rmpv::Value::Array(vec![0.0.into(); 16]),
    ]);
    rmpv::encode::write_value(&mut buf, &array).unwrap();
    let err = codec::decode::<JointCommand>(&buf).unwrap_err().to_string();
    assert!(
        err.contains("not a MessagePack map of named fields (first byte 0x94)"),
        "{err}"
    );
    // The same command as a map decodes, so the refusal is about the form alone.
    assert!(codec::decode::<JointCommand>(&codec::encode(&joint_command())).is_ok());
    for bytes in [&buf[..], &[0xc0][..], &[][..], &[0x01][..]] {
        assert!(codec::decode::<JointState>(bytes).is_err());
        assert!(codec::decode::<BallObservation>(bytes).is_err());
        assert!(codec::decode::<ResetRequest>(bytes).is_err());
        assert!(codec::decode::<StepRequest>(bytes).is_err());
    }
}
