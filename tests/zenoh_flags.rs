//! The shared Zenoh flags on a real session: `catchds status` opens a peer from a config
//! file (scouting off, loopback), connects to a second peer given by `--connect`, sees the
//! liveliness token that peer declares, and refuses a missing config file clearly.

mod common;

use std::process::Command;
use std::time::Duration;

fn catchds() -> Command {
    let mut c = common::catchds();
    c.env_remove("ZENOH_CONFIG");
    c
}

#[test]
fn status_finds_a_token_over_an_explicit_loopback_endpoint() {
    common::runtime().block_on(async {
        // A peer that listens on a fixed loopback port and holds a catchds liveliness token.
        let port = common::free_port();
        let mut config = zenoh::Config::default();
        config.insert_json5("mode", "\"peer\"").unwrap();
        config
            .insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
            .unwrap();
        config
            .insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        let session = tokio::time::timeout(Duration::from_secs(10), zenoh::open(config))
            .await
            .unwrap()
            .unwrap();
        let robot = catchds_schemas::keys::RobotName::sim();
        let service = catchds_schemas::keys::ServiceName::new("testsvc").unwrap();
        let key = catchds_schemas::keys::alive(&robot, &service);
        let _token = session.liveliness().declare_token(&key).await.unwrap();

        let out = catchds()
            .args([
                "status",
                "--zenoh-config",
                "deploy/peer-loopback.json5",
                "--timeout",
                "2",
                "--json",
            ])
            .args(["--connect", &format!("tcp/127.0.0.1:{port}")])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let alive: Vec<&str> = v["alive"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|a| a.as_str())
            .collect();
        assert_eq!(alive, vec!["catchds/@alive/icubSim/testsvc"]);
        session.close().await.unwrap();
    });
}

#[test]
fn a_missing_config_file_is_a_clear_error() {
    let out = catchds()
        .args(["status", "--zenoh-config", "/nonexistent/z.json5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/z.json5"), "{err}");
}
