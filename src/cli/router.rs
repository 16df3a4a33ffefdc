//! `catchds router`: a Zenoh router from a configuration (deploy/router.json5), for
//! deployments across machines. It routes; it runs no catchds service.
//!
//! With access control on (deploy/secured/router.json5) it logs every message the rules
//! deny at warn level, with the login and the key expression. Zenoh reports its decisions
//! only as trace events of its access-control interceptor; [`DenialLog`] picks the denials
//! out of them and a thread of their own writes them, so the router's routing threads never
//! wait on the log. A denial repeated on the same key is written once, then counted: one line
//! every [`REPEAT_WINDOW`] says how many more there were.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use tracing::field::{Field, Visit};
use tracing_subscriber::layer::Context;

use super::ZenohArgs;

/// `catchds router`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("mode", |a| a.hide(true)))]
pub struct RouterArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Runs the router until SIGINT/SIGTERM.
pub fn router(mut args: RouterArgs) -> anyhow::Result<()> {
    if args.zenoh.mode.is_none() {
        args.zenoh.mode = Some(crate::cli::zenoh_flags::Mode::Router);
    }
    if args.zenoh.mode != Some(crate::cli::zenoh_flags::Mode::Router) {
        anyhow::bail!("catchds router runs a zenoh router: leave --mode out or give --mode router");
    }
    let config = args.zenoh.config()?;
    let acl_on = config
        .get_json("access_control/enabled")
        .is_ok_and(|v| v.trim() == "true");
    if acl_on {
        start_denial_writer(usernames(&config));
    }
    let rt = catchds::net::runtime()?;
    rt.block_on(async move {
        let session = zenoh::open(config)
            .await
            .map_err(catchds::net::zenoh_error)
            .map_err(|e| e.context("opening the zenoh router (check --listen and --zenoh-config)"))?;
        tracing::info!(zid = %session.zid(), access_control = acl_on, "zenoh router up; Ctrl-C or SIGTERM stops it");
        catchds::net::shutdown_signal().await;
        session.close().await.map_err(catchds::net::zenoh_error)?;
        Ok(())
    })
}

/// Every user name the access-control subjects list.
fn usernames(config: &zenoh::Config) -> Vec<String> {
    #[derive(serde::Deserialize)]
    struct Subject {
        #[serde(default)]
        usernames: Option<Vec<String>>,
    }
    config
        .get_json("access_control/subjects")
        .ok()
        .and_then(|json| serde_json::from_str::<Vec<Subject>>(&json).ok())
        .unwrap_or_default()
        .into_iter()
        .flat_map(|s| s.usernames.unwrap_or_default())
        .collect()
}

/// The module whose trace events carry zenoh's access-control decisions.
pub const ACL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";

/// How long repeats of one denial are counted before their count is written.
pub const REPEAT_WINDOW: Duration = Duration::from_secs(10);

/// Distinct denials counted at once; past this, further new ones are only summed.
const MAX_TRACKED: usize = 4096;

/// A denial as zenoh reported it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Denial {
    /// The session's zenoh id.
    pub zid: String,
    /// The ACL subject's description (`Interface(lo)+Username(observer)+Transport(Tcp)+ZID`), when
    /// zenoh gave it (it does not on cached decisions).
    pub subject: Option<String>,
    /// The message, e.g. `Put (ingress)`.
    pub verb: String,
    /// The key expression.
    pub key: String,
}

/// What one of zenoh's access-control events says.
#[derive(Debug, PartialEq, Eq)]
enum AclEvent {
    /// The interceptor is about to decide every verb for a key expression in advance (zenoh's
    /// per-resource cache): the decisions that follow are not messages anybody sent.
    Caching { key: String },
    /// A decision, `cached` when it reuses one made in advance.
    Decision {
        denial: Denial,
        denied: bool,
        cached: bool,
    },
    /// A session whose login is in no subject: everything it sends is denied.
    NoSubject { zid: String },
}

/// Parses the text of one of zenoh 1.10's access-control trace events
/// (`zenoh/src/net/routing/interceptor/access_control.rs`).
fn parse(message: &str) -> Option<AclEvent> {
    if let Some(rest) = message
        .strip_prefix("ACL (ingress): caching permissions for `")
        .or_else(|| message.strip_prefix("ACL (egress): caching permissions for `"))
    {
        let key = rest.split('`').next()?.to_string();
        return Some(AclEvent::Caching { key });
    }
    if let Some(zid) = message
        .split_once(" did not match any configured ACL subject")
        .map(|(z, _)| z)
    {
        return Some(AclEvent::NoSubject { zid: zid.to_string() });
    }
    let (cached, body) = match message.strip_prefix("Using cached result: ") {
        Some(b) => (true, b),
        None => (false, message),
    };
    let (who, rest, denied) = if let Some((w, r)) = body.split_once(" is unauthorized to ") {
        (w, r, true)
    } else if let Some((w, r)) = body.split_once(" is authorized to ") {
        (w, r, false)
    } else {
        return None;
    };
    let (verb, key) = rest.split_once(" on ")?;
    let (zid, subject) = match who.split_once(" on ") {
        Some((z, s)) => (z, Some(s.to_string())),
        None => (who, None),
    };
    Some(AclEvent::Decision {
        denial: Denial {
            zid: zid.to_string(),
            subject,
            verb: verb.to_string(),
            key: key.trim_matches('"').to_string(),
        },
        denied,
        cached,
    })
}

/// The verbs, in order, of a decision made in advance for a key expression.
fn cache_order(verb: &str) -> usize {
    const ORDER: [&str; 9] = [
        "Query",
        "Reply",
        "Put",
        "Delete",
        "Declare/Undeclare Subscriber",
        "Declare/Undeclare Queryable",
        "Declare/Undeclare Liveliness Token",
        "Liveliness Query",
        "Declare Liveliness Subscriber",
    ];
    let name = verb.rsplit_once(" (").map_or(verb, |(n, _)| n);
    ORDER.iter().position(|v| *v == name).unwrap_or(usize::MAX)
}

/// What [`DenialLog`] passes to the writer.
enum Report {
    /// A denied message.
    Denied(Denial),
    /// A session's ACL subject, seen on a decision that denied nothing (its login names
    /// the session in later denials that zenoh reports by zid only).
    Login { zid: String, subject: String },
}

/// Where the denials found by [`DenialLog`] go.
struct Sink {
    tx: SyncSender<Report>,
    /// Denials dropped because the writer was behind (written as a count).
    dropped: Arc<AtomicU64>,
}

static SINK: OnceLock<Sink> = OnceLock::new();

/// A `tracing` layer over zenoh's access-control events that passes each denial to the
/// writer thread started by [`start_denial_writer`] (and does nothing before it starts).
pub struct DenialLog;

thread_local! {
    /// The key whose decisions this thread is making in advance, and the last verb's place
    /// in [`cache_order`].
    static CACHING: std::cell::RefCell<Option<(String, usize)>> = const { std::cell::RefCell::new(None) };
}

struct MessageText(String);

impl Visit for MessageText {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        }
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0.push_str(value);
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for DenialLog {
    fn on_event(&self, event: &tracing::Event<'_>, _ctx: Context<'_, S>) {
        let Some(sink) = SINK.get() else { return };
        if !event.metadata().target().starts_with(ACL_TARGET) {
            return;
        }
        let mut text = MessageText(String::new());
        event.record(&mut text);
        let Some(parsed) = parse(&text.0) else { return };
        let denial = match parsed {
            AclEvent::Caching { key } => {
                CACHING.with(|c| *c.borrow_mut() = Some((key, 0)));
                return;
            }
            AclEvent::NoSubject { zid } => Denial {
                zid,
                subject: None,
                verb: "everything (the login is in no subject of the access control)".into(),
                key: "**".into(),
            },
            AclEvent::Decision {
                denial,
                denied,
                cached,
            } => {
                let in_advance = !cached
                    && CACHING.with(|c| {
                        let mut c = c.borrow_mut();
                        match c.as_mut() {
                            Some((key, last))
                                if *key == denial.key
                                    && cache_order(&denial.verb) != usize::MAX
                                    && cache_order(&denial.verb) >= *last =>
                            {
                                *last = cache_order(&denial.verb);
                                true
                            }
                            _ => {
                                *c = None;
                                false
                            }
                        }
                    });
                if cached {
                    CACHING.with(|c| *c.borrow_mut() = None);
                }
                if in_advance || !denied {
                    if let Some(subject) = &denial.subject
                        && first_sight(&denial.zid)
                    {
                        let _ = sink.tx.try_send(Report::Login {
                            zid: denial.zid.clone(),
                            subject: subject.clone(),
                        });
                    }
                    return;
                }
                denial
            }
        };
        match sink.tx.try_send(Report::Denied(denial)) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                sink.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Whether `zid` is new to [`DenialLog`] (it reports each session's login once).
fn first_sight(zid: &str) -> bool {
    static SEEN: OnceLock<std::sync::Mutex<std::collections::HashSet<String>>> = OnceLock::new();
    let mut seen = SEEN
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    if seen.len() >= MAX_TRACKED {
        seen.clear();
    }
    seen.insert(zid.to_string())
}

/// Starts the thread that writes denials, `users` being the logins the configuration knows
/// (to pick the user name out of zenoh's subject description).
fn start_denial_writer(users: Vec<String>) {
    let (tx, rx) = mpsc::sync_channel(1024);
    let dropped = Arc::new(AtomicU64::new(0));
    if SINK
        .set(Sink {
            tx,
            dropped: dropped.clone(),
        })
        .is_err()
    {
        return;
    }
    let spawned = std::thread::Builder::new()
        .name("acl-denials".into())
        .spawn(move || write_denials(&rx, &users, &dropped));
    if let Err(e) = spawned {
        tracing::error!("cannot start the thread that logs access-control denials: {e}");
    }
}

/// The login of a denial: the user name in zenoh's subject description, else the one seen
/// earlier for the same session, else the session's zid.
fn login_of(d: &Denial, users: &[String], known: &mut HashMap<String, String>) -> String {
    // zenoh 1.10 writes the subject as `Interface(lo)+Username(observer)+Transport(Tcp)+ZID`.
    let name = |part: &str| {
        part.strip_prefix("Username(")
            .and_then(|p| p.strip_suffix(')'))
            .unwrap_or(part)
            .to_string()
    };
    if let Some(subject) = &d.subject
        && let Some(user) = subject
            .split('+')
            .map(name)
            .find(|part| users.iter().any(|u| u == part))
    {
        known.insert(d.zid.clone(), user.to_string());
        return user.to_string();
    }
    known
        .get(&d.zid)
        .cloned()
        .unwrap_or_else(|| format!("session {}", d.zid))
}

fn write_denials(rx: &Receiver<Report>, users: &[String], dropped: &AtomicU64) {
    struct Seen {
        since: Instant,
        repeats: u64,
    }
    let mut logins: HashMap<String, String> = HashMap::new();
    let mut seen: HashMap<(String, String, String), Seen> = HashMap::new();
    let mut untracked = 0u64;
    let mut last_summary = Instant::now();
    loop {
        match rx.recv_timeout(Duration::from_secs(1)) {
            Ok(Report::Login { zid, subject }) => {
                let seen = Denial {
                    zid,
                    subject: Some(subject),
                    verb: String::new(),
                    key: String::new(),
                };
                login_of(&seen, users, &mut logins);
            }
            Ok(Report::Denied(d)) => {
                let user = login_of(&d, users, &mut logins);
                let id = (user, d.verb, d.key);
                if let Some(s) = seen.get_mut(&id) {
                    s.repeats += 1;
                } else if seen.len() < MAX_TRACKED {
                    tracing::warn!(target: "catchds::router", user = %id.0, key = %id.2, "access denied: {}", id.1);
                    seen.insert(
                        id,
                        Seen {
                            since: Instant::now(),
                            repeats: 0,
                        },
                    );
                } else {
                    untracked += 1;
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        }
        let now = Instant::now();
        seen.retain(|(user, verb, key), s| {
            if now.duration_since(s.since) < REPEAT_WINDOW {
                return true;
            }
            if s.repeats > 0 {
                tracing::warn!(target: "catchds::router", user = %user, key = %key,
                    "access denied: {verb}, {} more times in {} s", s.repeats, REPEAT_WINDOW.as_secs());
            }
            false
        });
        if now.duration_since(last_summary) >= REPEAT_WINDOW {
            let lost = dropped.swap(0, Ordering::Relaxed) + std::mem::take(&mut untracked);
            if lost > 0 {
                tracing::warn!(target: "catchds::router",
                    "access denied {lost} more times in {} s, on keys not itemised (too many distinct ones at once)", REPEAT_WINDOW.as_secs());
            }
            last_summary = now;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_decisions_are_read_with_their_login_verb_and_key() {
        let AclEvent::Decision {
            denial,
            denied,
            cached,
        } = parse("a1b2 on Interface(lo)+Username(observer)+Transport(Tcp)+a1b2 is unauthorized to Put (ingress) on **").unwrap()
        else {
            panic!("not a decision")
        };
        assert!(denied && !cached);
        assert_eq!(denial.zid, "a1b2");
        assert_eq!(
            denial.subject.as_deref(),
            Some("Interface(lo)+Username(observer)+Transport(Tcp)+a1b2")
        );
        assert_eq!(denial.verb, "Put (ingress)");
        assert_eq!(denial.key, "**");
        let mut known = HashMap::new();
        let users = vec!["observer".to_string(), "gym".to_string()];
        assert_eq!(login_of(&denial, &users, &mut known), "observer");

        let Some(AclEvent::Decision {
            denial,
            denied: true,
            cached: true,
        }) = parse("Using cached result: a1b2 is unauthorized to Query (ingress) on catchds/icub/sim/reset")
        else {
            panic!("not a cached denial")
        };
        assert_eq!(denial.subject, None);
        assert_eq!(
            login_of(&denial, &users, &mut known),
            "observer",
            "the zid's login is remembered"
        );
        assert!(matches!(
            parse("ff on gym+ff is authorized to Reply (ingress) on catchds/gym/0/step"),
            Some(AclEvent::Decision { denied: false, .. })
        ));
        assert_eq!(
            parse("ACL (ingress): caching permissions for `catchds/a` ..."),
            Some(AclEvent::Caching {
                key: "catchds/a".into()
            })
        );
        assert_eq!(parse("Access control is enabled"), None);
    }

    #[test]
    fn decisions_made_in_advance_follow_zenoh_s_fixed_order() {
        assert!(cache_order("Query (ingress)") < cache_order("Put (ingress)"));
        assert!(cache_order("Put (egress)") < cache_order("Declare Liveliness Subscriber (egress)"));
        assert_eq!(
            cache_order("Declare Subscriber (ingress)"),
            usize::MAX,
            "a live message, not a cached one"
        );
    }
}
