use super::*;
use catchds_physics::scenario::Scenario;
use catchds_schemas::gym::{BatchItem, GymStep, ResetParams};

fn shared(envs: usize) -> EnvHost {
    shared_idle(envs, ServerConfig::default().idle_timeout_s)
}

/// `envs` envs on the throw scene, an idle client's reclaimed after `idle_timeout_s`.
fn shared_idle(envs: usize, idle_timeout_s: f64) -> EnvHost {
    let ctx = EnvContext::new(
        &catchds_robot::Robot::default(),
        Scenario::builtin("throw").unwrap(),
        vec![],
        None,
        7,
    )
    .unwrap();
    let cfg = ServerConfig {
        envs,
        idle_timeout_s,
        ..ServerConfig::default()
    };
    EnvHost::new(Arc::new(ctx), cfg)
}

fn batch(s: &EnvHost, items: Vec<BatchItem>) -> Result<BatchReply, ServiceError> {
    let req = BatchStep {
        version: PROTOCOL_VERSION,
        client: 1,
        items,
    };
    s.batch(&codec::encode(&req), Instant::now())
        .map(|bytes| codec::decode::<BatchReply>(&bytes).unwrap())
}

fn resets(n: usize) -> Vec<BatchItem> {
    (0..n)
        .map(|i| BatchItem {
            env: i.to_string(),
            action: None,
            reset: Some(ResetParams {
                seed: Some(40 + i as u64),
                ..ResetParams::default()
            }),
        })
        .collect()
}

fn steps(n: usize) -> Vec<BatchItem> {
    (0..n)
        .map(|i| BatchItem {
            env: i.to_string(),
            action: Some(vec![0.1; 16]),
            reset: None,
        })
        .collect()
}

#[test]
fn a_panicking_step_ends_its_episode_with_a_fault_and_the_server_serves_on() {
    let s = shared(2);
    batch(&s, resets(2)).unwrap();
    s.slots[0].lock().env.inject_panic();
    let step = GymStep {
        version: PROTOCOL_VERSION,
        client: 1,
        action: vec![0.1; 16],
    };
    let e = s.step(0, &codec::encode(&step), Instant::now()).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Fault, "{}", e.message);
    assert!(
        e.message
            .contains("internal error while stepping: injected by a test"),
        "{}",
        e.message
    );
    let e = s.step(0, &codec::encode(&step), Instant::now()).unwrap_err();
    assert_eq!(e.kind, ErrorKind::WrongMode, "{}", e.message);
    // In a batch the panicking item is truncated and the other stepped.
    batch(&s, resets(2)).unwrap();
    s.slots[1].lock().env.inject_panic();
    let r = batch(&s, steps(2)).unwrap();
    let t = r.transition(1);
    assert!(t.truncated, "the panicking item");
    let reason = t.info.reason.unwrap_or_default();
    assert!(
        reason.starts_with("internal error: injected by a test"),
        "{reason}"
    );
    assert_eq!(r.transition(0).info.steps, 1);
    assert!(!r.transition(0).truncated);
}

#[test]
fn a_refused_request_reclaims_no_idle_clients_env_and_an_accepted_one_does() {
    let s = shared_idle(2, 0.05);
    batch(&s, resets(2)).unwrap();
    std::thread::sleep(Duration::from_millis(120));
    // Client 2 resets env 0 and steps env 1, both held by the idle client 1: env 1 has
    // no episode of client 2's, so the batch is refused.
    let mut items = resets(2);
    items[1] = steps(2).remove(1);
    let req = |items: Vec<BatchItem>| {
        codec::encode(&BatchStep {
            version: PROTOCOL_VERSION,
            client: 2,
            items,
        })
    };
    let e = s.batch(&req(items), Instant::now()).unwrap_err();
    assert_eq!(e.kind, ErrorKind::WrongMode, "{}", e.message);
    assert_eq!(s.slots[0].lock().claim, Some(1), "the refused batch took env 0");
    assert!(s.slots[0].lock().env.has_episode());
    // So does a single reset that names a scenario the server does not know.
    let unknown = GymReset::new(
        2,
        ResetParams {
            scenario: Some("trampoline".into()),
            ..ResetParams::default()
        },
    );
    let e = s.reset(0, &codec::encode(&unknown), Instant::now()).unwrap_err();
    assert_eq!(e.kind, ErrorKind::UnknownScenario, "{}", e.message);
    assert_eq!(s.slots[0].lock().claim, Some(1), "the refused reset took env 0");
    assert_eq!(s.stats().reclaimed, 0);
    // Resetting both is accepted: both are reclaimed and now client 2's.
    s.batch(&req(resets(2)), Instant::now()).unwrap();
    assert_eq!(s.stats().reclaimed, 2);
    assert!(s.slots.iter().all(|sl| sl.lock().claim == Some(2)));
}

#[test]
fn a_physics_fault_in_one_batch_item_truncates_that_env_and_keeps_the_others_results() {
    let s = shared(3);
    batch(&s, resets(3)).unwrap();
    batch(&s, steps(3)).unwrap();
    s.slots[1].lock().env.inject_fault();
    let r = batch(&s, steps(3)).unwrap();
    assert_eq!(r.len(), 3);
    for k in [0, 2] {
        let t = r.transition(k);
        assert!(!t.truncated && !t.terminated, "item {k}");
        assert_eq!(t.info.steps, 2, "item {k} stepped");
        assert_eq!(t.info.reason, None);
    }
    let t = r.transition(1);
    assert!(t.truncated && !t.terminated);
    assert_eq!(t.reward, 0.0);
    let reason = t.info.reason.unwrap_or_default();
    assert!(reason.starts_with(crate::env::FAULT_PREFIX), "{reason}");
    assert!(reason.contains("injected by a test"), "{reason}");
    assert!(t.obs.iter().all(|v| v.is_finite()));
    assert_eq!(s.stats().faults, 1);
    // The faulted env's episode is over; a reset rebuilds its world and it steps again.
    let e = batch(&s, steps(3)).unwrap_err();
    assert_eq!(e.kind, ErrorKind::WrongMode, "{}", e.message);
    assert!(e.message.contains("env 1"), "{}", e.message);
    let mut items = steps(3);
    items[1] = resets(3).remove(1);
    batch(&s, items).unwrap();
    let r = batch(&s, steps(3)).unwrap();
    assert_eq!(r.transition(1).info.steps, 1);
    assert_eq!(r.transition(0).info.steps, 4);
}
