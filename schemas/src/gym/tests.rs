use super::*;
use crate::codec;

#[test]
fn requests_round_trip() {
    let r = GymReset::new(
        7,
        ResetParams {
            seed: Some(3),
            scenario: Some("slope".into()),
            action_mode: ActionMode::Task,
            expert: true,
        },
    );
    assert_eq!(codec::decode::<GymReset>(&codec::encode(&r)).unwrap(), r);
    let s = GymStep::new(7, vec![0.5; 16]);
    assert_eq!(codec::decode::<GymStep>(&codec::encode(&s)).unwrap(), s);
}

#[test]
fn non_finite_and_oversized_actions_are_typed_errors() {
    let s = GymStep::new(1, vec![0.0, f64::NAN]);
    match codec::decode::<GymStep>(&codec::encode(&s)) {
        Err(CodecError::NonFinite { field, .. }) => assert_eq!(field, "action[1]"),
        other => panic!("{other:?}"),
    }
    let s = GymStep::new(1, vec![0.0; 17]);
    assert!(matches!(
        codec::decode::<GymStep>(&codec::encode(&s)),
        Err(CodecError::Invalid { field: "action", .. })
    ));
}

#[test]
fn batches_refuse_duplicates_and_ambiguous_items() {
    let item = |env: &str| BatchItem {
        env: env.into(),
        action: Some(vec![0.0; 16]),
        reset: None,
    };
    let mut b = BatchStep {
        version: PROTOCOL_VERSION,
        client: 1,
        items: vec![item("0"), item("1")],
    };
    assert!(codec::decode::<BatchStep>(&codec::encode(&b)).is_ok());
    b.items.push(item("0"));
    let e = codec::decode::<BatchStep>(&codec::encode(&b)).unwrap_err();
    assert!(e.to_string().contains("twice"), "{e}");
    b.items.pop();
    b.items[1].reset = Some(ResetParams::default());
    let e = codec::decode::<BatchStep>(&codec::encode(&b)).unwrap_err();
    assert!(e.to_string().contains("exactly one"), "{e}");
    b.items = vec![item("a/b")];
    assert!(codec::decode::<BatchStep>(&codec::encode(&b)).is_err());
}

#[test]
fn a_negative_seed_is_malformed() {
    // What a client sends when it puts -1 in the seed: a MessagePack negative integer.
    let mut b = Vec::new();
    map(&mut b, 4);
    text(&mut b, "version");
    b.push(PROTOCOL_VERSION as u8);
    text(&mut b, "client");
    b.push(1);
    text(&mut b, "params");
    map(&mut b, 4);
    text(&mut b, "seed");
    b.push(0xff); // negative fixint -1
    text(&mut b, "scenario");
    b.push(0xc0);
    text(&mut b, "action_mode");
    text(&mut b, "joint");
    text(&mut b, "expert");
    b.push(0xc2);
    text(&mut b, "release");
    b.push(0xc2);
    match codec::decode::<GymReset>(&b) {
        Err(CodecError::Malformed { field, .. }) => assert_eq!(field, "params.seed"),
        other => panic!("{other:?}"),
    }
}

fn transition(env: &str, x: f64) -> Transition {
    Transition {
        version: PROTOCOL_VERSION,
        env: env.into(),
        episode: 2,
        obs: vec![x, -x, 0.25],
        reward: x,
        terminated: false,
        truncated: true,
        info: GymInfo {
            seed: 9,
            scenario: "throw".into(),
            steps: 3,
            time_s: 0.06,
            outcome: None,
            reason: Some("time limit".into()),
            distance_m: 0.5,
            reward_approach: 0.1,
            reward_catch: 0.0,
            reward_effort: -0.01,
            action_clipped: false,
            expert_action: Some(vec![0.5; 16]),
            expert_command: None,
            expert_phase: None,
        },
        timing: Timing {
            physics_us: 300.0,
            env_us: 310.0,
            server_us: 700.0,
        },
    }
}

#[test]
fn batch_replies_are_columns_that_give_back_each_transition() {
    let items = vec![transition("3", 0.5), transition("1", 1.0)];
    let r = BatchReply::from_transitions(items.clone(), 3, 700.0, 2);
    let back = codec::decode::<BatchReply>(&codec::encode(&r)).unwrap();
    assert_eq!(back, r);
    assert_eq!(back.len(), 2);
    assert_eq!(back.obs_row(1), &[1.0f32, -1.0, 0.25]);
    for (k, t) in items.into_iter().enumerate() {
        assert_eq!(back.transition(k), t, "item {k}");
    }
    // The observations travel as one bin: 2 × 3 float32 = 24 bytes, plus a 2-byte header.
    let bytes = codec::encode(&r);
    let at = bytes.windows(4).position(|w| w == b"\xa3obs").unwrap();
    assert_eq!(&bytes[at + 4..at + 6], &[0xc4, 24]);
}

#[test]
fn batch_replies_with_ragged_columns_or_nan_are_refused() {
    let r = BatchReply::from_transitions(vec![transition("0", 0.5)], 3, 1.0, 1);
    let mut ragged = r.clone();
    ragged.info.steps.push(4);
    let e = codec::decode::<BatchReply>(&codec::encode(&ragged)).unwrap_err();
    assert!(
        matches!(
            e,
            CodecError::Invalid {
                field: "info.steps",
                ..
            }
        ),
        "{e}"
    );
    let mut short = r.clone();
    short.obs.0.pop();
    let e = codec::decode::<BatchReply>(&codec::encode(&short)).unwrap_err();
    assert!(matches!(e, CodecError::Invalid { field: "obs", .. }), "{e}");
    let mut nan = r;
    nan.obs.0[2] = f32::NAN;
    match codec::decode::<BatchReply>(&codec::encode(&nan)) {
        Err(CodecError::NonFinite { field, .. }) => assert_eq!(field, "obs[2]"),
        other => panic!("{other:?}"),
    }
}

fn map(out: &mut Vec<u8>, n: u8) {
    out.push(0x80 | n);
}

fn text(out: &mut Vec<u8>, s: &str) {
    out.push(0xa0 | s.len() as u8);
    out.extend_from_slice(s.as_bytes());
}
