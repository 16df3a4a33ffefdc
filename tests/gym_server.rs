//! The env server on real Zenoh sessions (two peers on loopback, scouting off): reset and
//! step answer transitions that match an in-process env bit for bit, a batch equals the
//! same single steps, bad requests get typed errors while the server keeps serving, a
//! second client cannot take a held env, and an idle client's env is reclaimed.

// Test helpers outside `#[test]` functions: a panic is how they report a failure.
#![allow(clippy::unwrap_used)]

mod common;

use common::peer_config as config;
use common::{ask, free_port, open, wait_token};
use std::sync::Arc;
use std::time::Duration;

use catchds_bridge::env::{CatchEnv, EnvContext};
use catchds_bridge::server::{self, ServerConfig};
use catchds_physics::scenario::Scenario;
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::codec;
use catchds_schemas::gym::*;
use catchds_schemas::keys::{self, EnvId, RobotName, ServiceName};
use catchds_schemas::messages::ErrorKind;
use zenoh::Session;

async fn wait_alive(session: &Session, env: usize) {
    let name = ServiceName::new(&format!("gym-{env}")).unwrap();
    wait_token(session, &keys::alive(&RobotName::sim(), &name)).await;
}

fn ctx() -> EnvContext {
    EnvContext::new(
        &catchds_robot::Robot::default(),
        Scenario::builtin("throw").unwrap(),
        vec![],
        None,
        0,
    )
    .unwrap()
}

fn reset(client: u64, seed: u64) -> Vec<u8> {
    codec::encode(&GymReset::new(
        client,
        ResetParams {
            seed: Some(seed),
            ..ResetParams::default()
        },
    ))
}

fn action(k: usize) -> Vec<f64> {
    (0..16).map(|i| ((i * 7 + k) as f64 * 0.13).sin()).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_server_steps_like_an_in_process_env_and_refuses_bad_requests() {
    let port = free_port();
    let server_session = open(config(Some(port), None)).await;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let cfg = ServerConfig {
        envs: 3,
        idle_timeout_s: 1.0,
        ..ServerConfig::default()
    };
    let s = server_session.clone();
    let task = tokio::spawn(async move {
        server::run(&s, ctx(), cfg, async move {
            let _ = stop_rx.await;
        })
        .await
    });
    let client = open(config(None, Some(port))).await;
    wait_alive(&client, 2).await;
    let e0 = EnvId::index(0);
    let e1 = EnvId::index(1);

    // Reset and steps match an in-process env.
    let mut local = CatchEnv::new(Arc::new(ctx()), 0);
    let want = local
        .reset(&ResetParams {
            seed: Some(4),
            ..ResetParams::default()
        })
        .unwrap();
    let got: Transition = ask(&client, &keys::gym_reset(&e0), reset(1, 4)).await.unwrap();
    assert_eq!(got.obs, want.obs);
    for k in 0..30 {
        let w = local.step(&action(k)).unwrap();
        let g: Transition = ask(
            &client,
            &keys::gym_step(&e0),
            codec::encode(&GymStep::new(1, action(k))),
        )
        .await
        .unwrap();
        assert_eq!((g.obs, g.reward, g.info), (w.obs, w.reward, w.info), "step {k}");
        assert!(g.timing.physics_us > 0.0 && g.timing.server_us >= g.timing.env_us);
    }

    // Typed errors, and the env goes on.
    let e = ask::<Transition>(
        &client,
        &keys::gym_step(&e0),
        codec::encode(&GymStep::new(1, vec![0.0; 7])),
    )
    .await
    .unwrap_err();
    assert_eq!(e.kind, ErrorKind::BadRequest);
    assert!(e.message.contains("16 entries, got 7"), "{}", e.message);
    let e = ask::<Transition>(&client, &keys::gym_step(&e0), b"\x93garbage".to_vec())
        .await
        .unwrap_err();
    assert_eq!(e.kind, ErrorKind::BadRequest);
    let e = ask::<Transition>(
        &client,
        &keys::gym_step(&e0),
        codec::encode(&GymStep::new(2, action(0))),
    )
    .await
    .unwrap_err();
    assert_eq!(e.kind, ErrorKind::Unavailable, "{}", e.message);
    let e = ask::<Transition>(
        &client,
        &keys::gym_step(&e1),
        codec::encode(&GymStep::new(1, action(0))),
    )
    .await
    .unwrap_err();
    assert_eq!(e.kind, ErrorKind::WrongMode, "{}", e.message);
    let w = local.step(&action(30)).unwrap();
    let g: Transition = ask(
        &client,
        &keys::gym_step(&e0),
        codec::encode(&GymStep::new(1, action(30))),
    )
    .await
    .unwrap();
    assert_eq!(g.obs, w.obs);

    // A batch equals the same single steps.
    let _: Transition = ask(&client, &keys::gym_reset(&e1), reset(1, 9)).await.unwrap();
    let mut local1 = CatchEnv::new(Arc::new(ctx()), 1);
    local1
        .reset(&ResetParams {
            seed: Some(9),
            ..ResetParams::default()
        })
        .unwrap();
    let batch = BatchStep {
        version: PROTOCOL_VERSION,
        client: 1,
        items: vec![
            BatchItem {
                env: "1".into(),
                action: Some(action(3)),
                reset: None,
            },
            BatchItem {
                env: "0".into(),
                action: Some(action(31)),
                reset: None,
            },
        ],
    };
    let reply: BatchReply = ask(&client, &keys::gym_batch_step(), codec::encode(&batch))
        .await
        .unwrap();
    assert_eq!(reply.len(), 2);
    assert_eq!(reply.env, vec!["1", "0"]);
    let f32s = |t: Transition| t.obs.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let (t1, t0) = (local1.step(&action(3)).unwrap(), local.step(&action(31)).unwrap());
    assert_eq!(reply.transition(0).info, t1.info);
    assert_eq!((reply.reward[1], reply.terminated[1]), (t0.reward, t0.terminated));
    assert_eq!(reply.obs_row(0), f32s(t1).as_slice());
    assert_eq!(reply.obs_row(1), f32s(t0).as_slice());

    // The spec documents the spaces and the env's status.
    let spec: GymSpec = ask(&client, &keys::gym_spec(&e0), Vec::new()).await.unwrap();
    assert_eq!(spec.observation.names.len(), catchds_bridge::spec::OBS_DIM);
    assert!(spec.status.claimed);
    assert!(spec.status.refused >= 3);
    assert_eq!(spec.envs, vec!["0", "1", "2"]);

    // An idle client's env is reclaimed; another client may then take it.
    let mut reclaimed = false;
    for _ in 0..100 {
        tokio::time::sleep(Duration::from_millis(50)).await;
        let spec: GymSpec = ask(&client, &keys::gym_spec(&e0), Vec::new()).await.unwrap();
        if !spec.status.claimed {
            assert_eq!(spec.status.reclaimed, 1);
            reclaimed = true;
            break;
        }
    }
    assert!(reclaimed, "env 0 was never reclaimed");
    let _: Transition = ask(&client, &keys::gym_reset(&e0), reset(2, 1)).await.unwrap();
    let released: Released = ask(
        &client,
        &keys::gym_reset(&e0),
        codec::encode(&GymReset {
            release: true,
            ..GymReset::new(2, ResetParams::default())
        }),
    )
    .await
    .unwrap();
    assert_eq!(released.episodes, 2);

    let _ = stop_tx.send(());
    let stats = tokio::time::timeout(Duration::from_secs(10), task)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert!(
        stats.steps >= 33 && stats.refused >= 4 && stats.reclaimed >= 1,
        "{stats:?}"
    );
}
