//! Helpers shared by the tests that drive the `catchds` binary or open Zenoh sessions. Each
//! test binary uses some of them.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::Duration;

/// The `catchds` binary, run from the workspace root with warnings-only logging.
pub fn catchds() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_catchds"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c.env("RUST_LOG", "warn");
    c
}

/// A fresh, empty scratch directory under the system temp dir, unique to this process.
///
/// It is removed when the value is dropped, unless the test is failing: then it stays for a
/// look, and its path is on stderr.
pub fn scratch(name: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("catchds-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    Scratch(dir)
}

/// A test's scratch directory (see [`scratch`]); it derefs to its path.
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for Scratch {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for a look: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A TCP port of 127.0.0.1 that is free right now.
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind a loopback port");
    l.local_addr().expect("its address").port()
}

/// A two-thread tokio runtime for a test's Zenoh sessions.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("a tokio runtime")
}

/// A child process, killed and reaped when dropped.
pub struct Killed(pub Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Whether a put of `payload` on `key` by `from` reaches a subscriber on `to` (given
/// 300 ms for the subscription to reach the router, and 1.5 s for the sample).
pub async fn delivered(from: &zenoh::Session, to: &zenoh::Session, key: &str, payload: &[u8]) -> bool {
    let sub = to.declare_subscriber(key).await.expect("a subscriber");
    tokio::time::sleep(Duration::from_millis(300)).await;
    from.put(key, payload.to_vec()).await.expect("a put");
    let deadline = tokio::time::Instant::now() + Duration::from_millis(1500);
    while let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, sub.recv_async()).await {
        if sample.payload().to_bytes().as_ref() == payload {
            return true;
        }
    }
    false
}

/// A Zenoh peer on loopback with scouting off, listening on `listen` and connecting to
/// `connect` (ports of 127.0.0.1).
pub fn peer_config(listen: Option<u16>, connect: Option<u16>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, key: &str, value: &str| {
        c.insert_json5(key, value)
            .unwrap_or_else(|e| panic!("{key} = {value}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"");
    set(&mut c, "scouting/multicast/enabled", "false");
    set(&mut c, "scouting/gossip/enabled", "false");
    let listen = listen.map_or_else(|| "[]".to_string(), |p| format!("[\"tcp/127.0.0.1:{p}\"]"));
    set(&mut c, "listen/endpoints", &listen);
    if let Some(p) = connect {
        set(&mut c, "connect/endpoints", &format!("[\"tcp/127.0.0.1:{p}\"]"));
    }
    c
}

/// Opens a session, failing the test after 10 s.
pub async fn open(c: zenoh::Config) -> zenoh::Session {
    tokio::time::timeout(Duration::from_secs(10), zenoh::open(c))
        .await
        .expect("a Zenoh session within 10 s")
        .expect("a Zenoh session")
}

/// Sends a query and returns the first reply: Ok(its message) or Err(its ServiceError).
pub async fn ask<M: catchds_schemas::codec::Message>(
    session: &zenoh::Session,
    key: &str,
    payload: Vec<u8>,
) -> Result<M, catchds_schemas::messages::ServiceError> {
    use catchds_schemas::codec;
    let replies = session
        .get(key)
        .payload(payload)
        .timeout(Duration::from_secs(10))
        .await
        .expect("a query");
    let reply = tokio::time::timeout(Duration::from_secs(10), replies.recv_async())
        .await
        .expect("a reply within 10 s")
        .expect("no reply");
    match reply.result() {
        Ok(sample) => Ok(codec::decode(&sample.payload().to_bytes()).expect("a reply of the asked type")),
        Err(err) => Err(codec::decode(&err.payload().to_bytes()).expect("a ServiceError")),
    }
}

/// Waits until the liveliness token `key` is visible (up to about 40 s), else fails.
pub async fn wait_token(session: &zenoh::Session, key: &str) {
    for _ in 0..200 {
        let replies = session
            .liveliness()
            .get(key)
            .timeout(Duration::from_millis(200))
            .await
            .expect("a liveliness query");
        if replies.recv_async().await.is_ok() {
            return;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("no one declared {key}");
}
