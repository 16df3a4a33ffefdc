//! The secured deployment (deploy/secured/): `catchds router` run from the shipped
//! `router.json5` on loopback, sessions from the shipped `client.json5` with user names and
//! passwords. A listed user gets in and can command the arm; a wrong password or none gets
//! no session; the `observer` user sees what is published but cannot command the arm, run
//! an episode or pose as a service.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use catchds_schemas::keys::{self, RobotName};

/// A session from the shipped client configuration, as `user` with `password` (none: the
/// configuration without its credentials).
async fn client(port: u16, login: Option<(&str, &str)>) -> zenoh::Result<zenoh::Session> {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/secured/client.json5");
    let mut config = zenoh::Config::from_file(&file).unwrap();
    match login {
        Some((user, password)) => {
            config
                .insert_json5("transport/auth/usrpwd/user", &format!("{user:?}"))
                .unwrap();
            config
                .insert_json5("transport/auth/usrpwd/password", &format!("{password:?}"))
                .unwrap();
        }
        None => {
            config.insert_json5("transport/auth/usrpwd/user", "null").unwrap();
            config
                .insert_json5("transport/auth/usrpwd/password", "null")
                .unwrap();
        }
    }
    config
        .insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    match tokio::time::timeout(Duration::from_secs(10), zenoh::open(config)).await {
        Ok(r) => r,
        Err(_) => Err("zenoh::open timed out".into()),
    }
}

#[test]
fn the_secured_router_admits_listed_users_and_keeps_observers_from_driving_the_arm() {
    let work = common::scratch("secured");
    std::fs::create_dir_all(work.join("deploy/secured")).unwrap();
    std::fs::write(
        work.join("deploy/secured/credentials.txt"),
        "physics:p-secret\ncontroller:c-secret\nrunner:r-secret\nobserver:o-secret\n",
    )
    .unwrap();
    let port = common::free_port();
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/secured/router.json5");
    let log = std::fs::File::create(work.join("router.log")).unwrap();
    let _router = common::Killed(
        common::catchds()
            .current_dir(&work)
            .args(["router", "--zenoh-config"])
            .arg(&config)
            .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );
    common::runtime().block_on(async {
        // The router is up once a listed user gets a session.
        let mut physics = None;
        for _ in 0..50 {
            if let Ok(s) = client(port, Some(("physics", "p-secret"))).await {
                physics = Some(s);
                break;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        let log = || std::fs::read_to_string(work.join("router.log")).unwrap_or_default();
        let physics =
            physics.unwrap_or_else(|| panic!("no session for a listed user; router log:\n{}", log()));
        let controller = client(port, Some(("controller", "c-secret"))).await.unwrap();
        let runner = client(port, Some(("runner", "r-secret"))).await.unwrap();
        let observer = client(port, Some(("observer", "o-secret"))).await.unwrap();

        assert!(
            client(port, Some(("controller", "wrong"))).await.is_err(),
            "a wrong password got a session"
        );
        assert!(
            client(port, Some(("intruder", "x"))).await.is_err(),
            "an unlisted user got a session"
        );
        assert!(
            client(port, None).await.is_err(),
            "a session without credentials was admitted"
        );

        let robot = RobotName::new("icub").unwrap();
        let command = keys::joint_command(&robot);
        let state = keys::joint_state(&robot);
        assert!(
            common::delivered(&controller, &physics, &command, b"from the controller").await,
            "the controller's command did not reach the physics"
        );
        assert!(
            !common::delivered(&observer, &physics, &command, b"from the observer").await,
            "the observer commanded the arm"
        );
        assert!(
            common::delivered(&physics, &observer, &state, b"joint state").await,
            "the observer cannot watch the arm's state"
        );

        // Answering and asking queries: the observer can do neither.
        let reset = keys::sim_reset(&robot);
        let queryable = physics.declare_queryable(&reset).await.unwrap();
        let answer = tokio::spawn(async move {
            while let Ok(q) = queryable.recv_async().await {
                let _ = q.reply(q.key_expr().clone(), b"reset done".to_vec()).await;
            }
        });
        tokio::time::sleep(Duration::from_millis(300)).await;
        let asked = |s: zenoh::Session| {
            let reset = reset.clone();
            async move {
                let replies = s.get(&reset).timeout(Duration::from_millis(1500)).await.unwrap();
                let mut ok = false;
                while let Ok(r) = replies.recv_async().await {
                    ok |= r.result().is_ok();
                }
                ok
            }
        };
        assert!(
            asked(runner.clone()).await,
            "the trial runner cannot reset the simulation"
        );
        assert!(
            !asked(controller.clone()).await,
            "the controller reset the simulation (only the runner and the gym may)"
        );
        assert!(
            !asked(observer.clone()).await,
            "the observer reset the simulation"
        );
        answer.abort();

        let alive = keys::alive(&robot, &catchds_schemas::keys::ServiceName::new("fake").unwrap());
        let _token = observer.liveliness().declare_token(&alive).await.unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;
        let seen = controller
            .liveliness()
            .get(keys::alive_all())
            .timeout(Duration::from_millis(1000))
            .await
            .unwrap();
        let mut names = Vec::new();
        while let Ok(r) = seen.recv_async().await {
            if let Ok(s) = r.result() {
                names.push(s.key_expr().to_string());
            }
        }
        assert!(
            !names.contains(&alive),
            "the observer posed as a service: {names:?}"
        );
    });
}
