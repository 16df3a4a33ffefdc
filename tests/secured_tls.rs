//! The secured deployment over mutual TLS: `catchds router` run from the shipped
//! `deploy/secured/router.json5` on a `tls/127.0.0.1` endpoint with the certificates
//! `deploy/secured/tls/make_certs.sh` makes. A service with its certificate and its login
//! gets a session and its messages through; a client with no certificate, with one from
//! another CA, with a wrong password, or over plain TCP, gets no session. `catchds status`
//! reaches the router with the `--tls-*` flags.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use catchds_schemas::keys::{self, RobotName};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Certificates made by the shipped script into `dir`.
fn make_certs(dir: &Path) {
    let out = Command::new("sh")
        .arg(Path::new(ROOT).join("deploy/secured/tls/make_certs.sh"))
        .arg(dir)
        .output()
        .expect("running make_certs.sh (it needs the openssl CLI)");
    assert!(
        out.status.success(),
        "make_certs.sh failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// How a test client presents itself.
struct Login<'a> {
    user: &'a str,
    password: &'a str,
    /// CA, certificate and key directory and the certificate's name; `None`: no
    /// certificate (the CA of `ca_dir` is still trusted).
    cert: Option<(&'a Path, &'a str)>,
    ca_dir: &'a Path,
    endpoint: String,
}

/// A session from the shipped client configuration, with the TLS settings the `--tls-*`
/// flags write.
async fn client(login: &Login<'_>) -> zenoh::Result<zenoh::Session> {
    let mut config = zenoh::Config::from_file(Path::new(ROOT).join("deploy/secured/client.json5")).unwrap();
    let mut set = |k: &str, v: String| config.insert_json5(k, &v).unwrap();
    set("transport/auth/usrpwd/user", format!("{:?}", login.user));
    set("transport/auth/usrpwd/password", format!("{:?}", login.password));
    set("connect/endpoints", format!("[{:?}]", login.endpoint));
    let file = |dir: &Path, name: &str| format!("{:?}", dir.join(name).display().to_string());
    set(
        "transport/link/tls/root_ca_certificate",
        file(login.ca_dir, "ca.pem"),
    );
    // Without a certificate the client does not ask for mutual TLS (zenoh would refuse
    // such a configuration before it connects): the router must refuse it.
    set("transport/link/tls/enable_mtls", login.cert.is_some().to_string());
    if let Some((dir, name)) = login.cert {
        set(
            "transport/link/tls/connect_certificate",
            file(dir, &format!("{name}.pem")),
        );
        set(
            "transport/link/tls/connect_private_key",
            file(dir, &format!("{name}.key")),
        );
    }
    match tokio::time::timeout(Duration::from_secs(10), zenoh::open(config)).await {
        Ok(r) => r,
        Err(_) => Err("zenoh::open timed out".into()),
    }
}

#[test]
fn over_mutual_tls_only_a_certificate_of_the_deployment_and_its_login_get_a_session() {
    let work = common::scratch("secured-tls");
    let (good, other) = (work.join("certs"), work.join("other-ca"));
    make_certs(&good);
    make_certs(&other);
    std::fs::create_dir_all(work.join("deploy/secured")).unwrap();
    std::fs::write(
        work.join("deploy/secured/credentials.txt"),
        "physics:p-secret\ncontroller:c-secret\nobserver:o-secret\n",
    )
    .unwrap();
    let port = common::free_port();
    let tls = format!("tls/127.0.0.1:{port}");
    let log_path = work.join("router.log");
    let pem = |dir: &PathBuf, f: &str| dir.join(f).display().to_string();
    let _router = common::Killed(
        common::catchds()
            .current_dir(&work)
            .args(["router", "--zenoh-config"])
            .arg(Path::new(ROOT).join("deploy/secured/router.json5"))
            .args(["--listen", &tls])
            .args(["--tls-ca", &pem(&good, "ca.pem")])
            .args(["--tls-cert", &pem(&good, "router.pem")])
            .args(["--tls-key", &pem(&good, "router.key")])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log_path).unwrap())
            .spawn()
            .unwrap(),
    );
    let log = || std::fs::read_to_string(&log_path).unwrap_or_default();
    let as_service = |user: &'static str, password: &'static str| Login {
        user,
        password,
        cert: Some((&good, user)),
        ca_dir: &good,
        endpoint: tls.clone(),
    };
    common::runtime().block_on(async {
        // The router is up once a service with its certificate gets a session.
        let mut physics = None;
        for _ in 0..50 {
            if let Ok(s) = client(&as_service("physics", "p-secret")).await {
                physics = Some(s);
                break;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        let physics =
            physics.unwrap_or_else(|| panic!("no TLS session for a service; router log:\n{}", log()));
        let controller = client(&as_service("controller", "c-secret")).await.unwrap();
        let robot = RobotName::new("icubSim").unwrap();
        assert!(
            common::delivered(&controller, &physics, &keys::joint_command(&robot), b"over tls").await,
            "the controller's command did not reach the physics over TLS"
        );

        let refused = [
            (
                "no certificate",
                Login {
                    cert: None,
                    ..as_service("controller", "c-secret")
                },
            ),
            (
                "a certificate from another CA",
                Login {
                    cert: Some((&other, "controller")),
                    ..as_service("controller", "c-secret")
                },
            ),
            (
                "a certificate and a CA both from another deployment",
                Login {
                    cert: Some((&other, "controller")),
                    ca_dir: &other,
                    ..as_service("controller", "c-secret")
                },
            ),
            ("a wrong password", as_service("controller", "wrong")),
            (
                "plain TCP",
                Login {
                    endpoint: format!("tcp/127.0.0.1:{port}"),
                    ..as_service("controller", "c-secret")
                },
            ),
        ];
        for (what, login) in &refused {
            assert!(client(login).await.is_err(), "{what} got a session");
        }
        // The services' own session still works after the refusals.
        assert!(
            common::delivered(&controller, &physics, &keys::joint_command(&robot), b"still").await,
            "the router stopped serving after refusing"
        );
        physics.close().await.unwrap();
        controller.close().await.unwrap();
    });

    // The CLI's flags: `catchds status` over TLS as the observer.
    let config = work.join("observer.json5");
    std::fs::write(
        &config,
        r#"{ mode: "client", scouting: { multicast: { enabled: false } },
             transport: { auth: { usrpwd: { user: "observer", password: "o-secret" } } } }"#,
    )
    .unwrap();
    let status = |dir: &PathBuf| {
        common::catchds()
            .args(["status", "--json", "--zenoh-config"])
            .arg(&config)
            .args(["--connect", &tls])
            .args(["--tls-ca", &pem(&good, "ca.pem")])
            .args(["--tls-cert", &pem(dir, "observer.pem")])
            .args(["--tls-key", &pem(dir, "observer.key")])
            .output()
            .unwrap()
    };
    let out = status(&good);
    assert!(
        out.status.success() && String::from_utf8_lossy(&out.stdout).contains("\"alive\""),
        "catchds status over TLS: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let out = status(&other);
    assert!(
        !out.status.success(),
        "catchds status with another CA's certificate succeeded:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
    // A flag without its partners is refused by name.
    let out = common::catchds()
        .args(["status", "--tls-ca", &pem(&good, "ca.pem")])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--tls-cert"), "{err}");
}
