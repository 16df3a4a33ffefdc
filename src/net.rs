//! Zenoh helpers every service and command shares: errors as a user reads them, the tokio
//! runtime, and the signal that stops a service.

/// A zenoh error as a user should read it: its message without the ` at …/file.rs:N.`
/// with which zenoh ends it (the source line of the crate that raised it).
pub fn zenoh_error<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{}", without_source_location(&e.to_string()))
}

fn without_source_location(text: &str) -> &str {
    let Some(at) = text.rfind(" at ") else {
        return text;
    };
    let tail = text[at + 4..].trim_end_matches('.');
    let is_location = tail.rsplit_once(':').is_some_and(|(file, line)| {
        file.ends_with(".rs") && !line.is_empty() && line.bytes().all(|b| b.is_ascii_digit())
    });
    if is_location {
        text[..at].trim_end_matches('.')
    } else {
        text
    }
}

/// The tokio runtime of every subcommand that opens a Zenoh session: two worker threads
/// (this project's machines have two cores; Zenoh runs its own threads beside them).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// Completes on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("cannot listen for SIGTERM ({e}); only Ctrl-C stops the service");
                let _ = ctrl_c.await;
                return;
            }
        };
        tokio::select! {
            _ = ctrl_c => {},
            _ = term.recv() => {},
        }
    }
    #[cfg(not(unix))]
    {
        let _ = ctrl_c.await;
    }
    // Every service waits here: the line names the binary, not this module.
    tracing::info!(target: "catchds", "shutting down");
}

#[cfg(test)]
mod tests {
    use super::without_source_location;

    #[test]
    fn zenoh_s_source_location_is_cut_and_nothing_else() {
        let cases = [
            (
                "No such file (os error 2) at /root/.cargo/registry/src/x/zenoh-config/src/lib.rs:1507.",
                "No such file (os error 2)",
            ),
            ("bad endpoint at src/api/config.rs:86", "bad endpoint"),
            ("meet at noon", "meet at noon"),
            ("listen at tcp/127.0.0.1:7447", "listen at tcp/127.0.0.1:7447"),
            ("odd at lib.rs:", "odd at lib.rs:"),
            ("", ""),
        ];
        for (text, want) in cases {
            assert_eq!(without_source_location(text), want, "{text:?}");
        }
    }
}
