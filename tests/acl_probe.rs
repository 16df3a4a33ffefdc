//! The secured router's access control against wildcard and overlapping key expressions:
//! `catchds router` runs the shipped deploy/secured/router.json5 on loopback, and every role
//! tries every verb on ~400 generated key expressions (`*`, `**`, chunks with `$*`, keys
//! just inside and just outside each rule). What gets through must be exactly what the
//! README's "Access control" table allows: an expression gets through where one of the
//! role's keys for that verb includes it, and nowhere else.
//!
//! A witness login, added to a copy of the configuration with every right, sees what gets
//! through: it subscribes to everything for puts and deletes, serves every key for queries,
//! publishes, asks and declares tokens on a concrete key inside each expression for the
//! subscriptions, queryables and liveliness subscriptions. The router's log must name the
//! user and the key of the denials.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use zenoh::Session;
use zenoh::key_expr::OwnedKeyExpr;

const ROLES: [&str; 8] = [
    "router",
    "physics",
    "controller",
    "gym",
    "agent",
    "yarp",
    "runner",
    "observer",
];
const WITNESS: &str = "acl-witness";
/// What the witness covers: `**` matches no verbatim chunk such as `@alive`.
const WITNESS_KEYS: [&str; 2] = ["**", "**/@alive/**"];
/// How long a probe waits for what it sent to arrive.
const SETTLE: Duration = Duration::from_millis(2000);

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Verb {
    Put,
    Delete,
    Subscribe,
    Query,
    Queryable,
    Token,
    LivelinessSubscribe,
    LivelinessGet,
}

const VERBS: [Verb; 8] = [
    Verb::Put,
    Verb::Delete,
    Verb::Subscribe,
    Verb::Query,
    Verb::Queryable,
    Verb::Token,
    Verb::LivelinessSubscribe,
    Verb::LivelinessGet,
];

/// role → verb → the key expressions the README's table allows.
type Table = BTreeMap<String, BTreeMap<Verb, Vec<OwnedKeyExpr>>>;

/// Reads the table that follows `<!-- acl-table -->` in the README.
fn readme_table() -> Table {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let start = readme
        .find("<!-- acl-table -->")
        .expect("the README has an access-control table");
    let rows: Vec<Vec<String>> = readme[start..]
        .lines()
        .skip(1)
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            l.trim()
                .trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect();
    let header = &rows[0];
    let verbs: Vec<Vec<Verb>> = header
        .iter()
        .skip(1)
        .map(|h| match h.as_str() {
            "put" => vec![Verb::Put],
            "delete" => vec![Verb::Delete],
            "subscribe" => vec![Verb::Subscribe],
            "query" => vec![Verb::Query],
            "queryable (and reply)" => vec![Verb::Queryable],
            "liveliness token" => vec![Verb::Token],
            "liveliness subscribe, get" => vec![Verb::LivelinessSubscribe, Verb::LivelinessGet],
            other => panic!("unknown column {other:?} in the README's access-control table"),
        })
        .collect();
    let mut table = Table::new();
    for row in &rows[2..] {
        let role = row[0].trim_matches('`').to_string();
        let entry = table.entry(role).or_default();
        for (cell, vs) in row.iter().skip(1).zip(&verbs) {
            let keys: Vec<OwnedKeyExpr> = cell
                .split('`')
                .skip(1)
                .step_by(2)
                .map(|k| {
                    OwnedKeyExpr::try_from(k.to_string()).unwrap_or_else(|e| panic!("README key {k:?}: {e}"))
                })
                .collect();
            for v in vs {
                entry.entry(*v).or_default().extend(keys.iter().cloned());
            }
        }
    }
    assert_eq!(
        table.keys().cloned().collect::<BTreeSet<_>>(),
        ROLES.iter().map(|r| r.to_string()).collect::<BTreeSet<_>>(),
        "the README's table lists other roles than the probe tries"
    );
    table
}

/// The concrete keys of a deployment with both robots.
fn system_keys() -> Vec<String> {
    let mut keys = Vec::new();
    for robot in ["icub", "icubSim"] {
        for k in [
            "right_arm/state",
            "right_arm/command",
            "ball/observation",
            "catch/plan",
            "catch/prediction",
            "sim/reset",
            "sim/step",
            "sim/events",
        ] {
            keys.push(format!("catchds/{robot}/{k}"));
        }
        for service in ["physics", "controller", "gym-0", "yarp", "status"] {
            keys.push(format!("catchds/@alive/{robot}/{service}"));
        }
    }
    for k in [
        "gym/0/reset",
        "gym/0/step",
        "gym/0/spec",
        "gym/7/step",
        "gym/batch/step",
    ] {
        keys.push(format!("catchds/{k}"));
    }
    keys
}

/// Wildcard and near-miss variants of the system's keys, canonical and distinct.
fn probe_exprs() -> Vec<OwnedKeyExpr> {
    let mut out = BTreeSet::new();
    let mut add = |s: String| {
        if let Ok(k) = OwnedKeyExpr::autocanonize(s) {
            out.insert(k.to_string());
        }
    };
    for g in [
        "*",
        "**",
        "$*",
        "*/**",
        "**/*",
        "catchds",
        "catchds/*",
        "catchds/**",
        "catchds/*/*",
        "catchds/*/*/*",
        "catchds/*/**",
        "catchds/**/command",
        "catchds/$*",
        "catchds$*",
        "$*ds/**",
        "catchds/@alive/**",
        "catchds/@alive/*",
        "catchds/@alive/*/*",
        "catchds/@alive/*/**",
        "other/**",
        "x",
    ] {
        add(g.to_string());
    }
    for key in system_keys() {
        let chunks: Vec<&str> = key.split('/').collect();
        let n = chunks.len();
        let join = |c: &[String]| c.join("/");
        let owned: Vec<String> = chunks.iter().map(|c| c.to_string()).collect();
        add(key.clone());
        add(format!("{key}/**"));
        add(format!("{key}/x"));
        add(format!("{key}x"));
        add(format!("**/{}", chunks[n - 1]));
        add(format!("**/{}/{}", chunks[n - 2], chunks[n - 1]));
        add(format!("x{key}"));
        for i in 1..n {
            add(format!("{}/**", chunks[..i].join("/")));
        }
        for i in 0..n {
            if chunks[i].starts_with('@') {
                continue;
            }
            let mut c = owned.clone();
            c[i] = "*".into();
            add(join(&c));
            if chunks[i].len() >= 2 {
                let (head, tail) = chunks[i].split_at(2);
                c[i] = format!("{head}$*");
                add(join(&c));
                c[i] = format!("$*{tail}");
                add(join(&c));
            }
        }
    }
    out.into_iter()
        .map(|k| OwnedKeyExpr::try_from(k).unwrap())
        .collect()
}

/// A key inside `k` that is `i`'s own: each `*` (and each `$*` inside a chunk) becomes the
/// chunk `p{i}`, each `**` two of them, so that it falls outside single-chunk wildcards and
/// no other expression's key equals it.
fn concrete(k: &str, i: usize) -> String {
    let own = format!("p{i}");
    k.split('/')
        .map(|c| match c {
            "*" => own.clone(),
            "**" => format!("{own}/{own}"),
            c => c.replace("$*", &own),
        })
        .collect::<Vec<_>>()
        .join("/")
}

struct Router(Child);

impl Drop for Router {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

async fn login(port: u16, user: &str) -> Session {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/secured/client.json5");
    let mut config = zenoh::Config::from_file(&file).unwrap();
    config
        .insert_json5("transport/auth/usrpwd/user", &format!("{user:?}"))
        .unwrap();
    config
        .insert_json5("transport/auth/usrpwd/password", &format!("\"{user}-secret\""))
        .unwrap();
    config
        .insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    for _ in 0..50 {
        if let Ok(Ok(s)) = tokio::time::timeout(Duration::from_secs(10), zenoh::open(config.clone())).await {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    panic!("{user} gets no session");
}

/// What one probe found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Seen {
    Through,
    Stopped,
    /// The session itself refused the key expression for this verb (zenoh's API rule, not
    /// the router's).
    Refused,
}

type Results = BTreeMap<(String, Verb, usize), Seen>;

/// Each probe's verdict from whether its declaration or query was accepted by the session
/// (`.1`) and whether what it was waiting for arrived (`.0`).
fn judged(flags: &[(Arc<AtomicBool>, bool)]) -> Vec<Seen> {
    flags
        .iter()
        .map(|(f, ok)| match (ok, f.load(Ordering::Relaxed)) {
            (false, _) => Seen::Refused,
            (true, true) => Seen::Through,
            (true, false) => Seen::Stopped,
        })
        .collect()
}

fn tag(role: &str, i: usize) -> String {
    format!("{role}|{i}")
}

fn tags_of(seen: &std::sync::Mutex<BTreeSet<String>>, role: &str, exprs: &[OwnedKeyExpr]) -> Vec<Seen> {
    let seen = seen.lock().unwrap();
    (0..exprs.len())
        .map(|i| {
            if seen.contains(&tag(role, i)) {
                Seen::Through
            } else {
                Seen::Stopped
            }
        })
        .collect()
}

/// Runs `f` for every role at once and collects its per-expression results under `verb`.
async fn all_roles<F, Fut>(sessions: &[(String, Session)], verb: Verb, results: &mut Results, f: F)
where
    F: Fn(String, Session) -> Fut,
    Fut: std::future::Future<Output = Vec<Seen>> + Send + 'static,
{
    let tasks: Vec<_> = sessions
        .iter()
        .map(|(role, s)| (role.clone(), tokio::spawn(f(role.clone(), s.clone()))))
        .collect();
    for (role, t) in tasks {
        for (i, seen) in t.await.unwrap().into_iter().enumerate() {
            results.insert((role.clone(), verb, i), seen);
        }
    }
}

#[test]
fn every_role_gets_exactly_its_keys_whatever_the_wildcards() {
    let table = readme_table();
    let exprs = Arc::new(probe_exprs());
    assert!(exprs.len() >= 300, "only {} probe expressions", exprs.len());

    let work = common::scratch("acl-probe");
    std::fs::create_dir_all(work.join("deploy/secured")).unwrap();
    let mut creds: String = ROLES.iter().map(|r| format!("{r}:{r}-secret\n")).collect();
    creds.push_str(&format!("{WITNESS}:{WITNESS}-secret\n"));
    std::fs::write(work.join("deploy/secured/credentials.txt"), creds).unwrap();
    // The shipped configuration, with the witness added.
    let shipped =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/secured/router.json5"))
            .unwrap();
    let mut config = shipped;
    for (anchor, addition) in [
        (
            "    rules: [\n",
            "      { id: \"witness-all\", permission: \"allow\", flows: [\"ingress\", \"egress\"], messages: [\"put\", \"delete\", \"declare_subscriber\", \"query\", \"declare_queryable\", \"reply\", \"liveliness_token\", \"declare_liveliness_subscriber\", \"liveliness_query\"], key_exprs: [\"**\", \"**/@alive/**\"] },\n",
        ),
        (
            "    subjects: [\n",
            "      { id: \"witness\", usernames: [\"acl-witness\"] },\n",
        ),
        (
            "    policies: [\n",
            "      { rules: [\"witness-all\"], subjects: [\"witness\"] },\n",
        ),
    ] {
        assert_eq!(
            config.matches(anchor).count(),
            1,
            "router.json5 no longer has one {anchor:?}"
        );
        config = config.replace(anchor, &format!("{anchor}{addition}"));
    }
    let config_path = work.join("router.json5");
    std::fs::write(&config_path, config).unwrap();
    let port = common::free_port();
    let log_path = work.join("router.log");
    let _router = Router(
        common::catchds()
            .current_dir(&work)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .args(["router", "--zenoh-config"])
            .arg(&config_path)
            .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log_path).unwrap())
            .spawn()
            .unwrap(),
    );

    let results = common::runtime().block_on(async {
        let witness = login(port, WITNESS).await;
        let mut sessions = Vec::new();
        for role in ROLES {
            sessions.push((role.to_string(), login(port, role).await));
        }
        let mut results = Results::new();

        eprintln!("ACL probe: Puts and deletes");
        // Puts and deletes: the witness subscribes to everything.
        let arrived = Arc::new(std::sync::Mutex::new(BTreeSet::<String>::new()));
        let mut witness_subs = Vec::new();
        for k in WITNESS_KEYS {
            let arrived = arrived.clone();
            witness_subs.push(
                witness
                    .declare_subscriber(k)
                    .callback(move |s| {
                        let bytes = match s.kind() {
                            zenoh::sample::SampleKind::Put => s.payload().to_bytes().to_vec(),
                            zenoh::sample::SampleKind::Delete => {
                                s.attachment().map(|a| a.to_bytes().to_vec()).unwrap_or_default()
                            }
                        };
                        arrived
                            .lock()
                            .unwrap()
                            .insert(String::from_utf8_lossy(&bytes).into_owned());
                    })
                    .await
                    .unwrap(),
            );
        }
        tokio::time::sleep(Duration::from_millis(800)).await;
        for verb in [Verb::Put, Verb::Delete] {
            arrived.lock().unwrap().clear();
            let sent: Vec<(String, Vec<Seen>)> = {
                let mut v = Vec::new();
                for (role, s) in &sessions {
                    let mut local = Vec::new();
                    for (i, k) in exprs.iter().enumerate() {
                        let r = match verb {
                            Verb::Put => s.put(k.clone(), tag(role, i)).await,
                            _ => s.delete(k.clone()).attachment(tag(role, i)).await,
                        };
                        local.push(if r.is_ok() { Seen::Stopped } else { Seen::Refused });
                    }
                    v.push((role.clone(), local));
                }
                v
            };
            tokio::time::sleep(SETTLE).await;
            for (role, local) in sent {
                let through = tags_of(&arrived, &role, &exprs);
                for (i, (l, t)) in local.into_iter().zip(through).enumerate() {
                    results.insert((role.clone(), verb, i), if l == Seen::Refused { l } else { t });
                }
            }
        }
        drop(witness_subs);

        eprintln!("ACL probe: Queries");
        // Queries: the witness serves every key.
        {
            let asked = Arc::new(std::sync::Mutex::new(BTreeSet::<String>::new()));
            let mut qs = Vec::new();
            for k in WITNESS_KEYS {
                let asked = asked.clone();
                qs.push(
                    witness
                        .declare_queryable(k)
                        .callback(move |q| {
                            let a = q.attachment().map(|a| a.to_bytes().to_vec()).unwrap_or_default();
                            asked
                                .lock()
                                .unwrap()
                                .insert(String::from_utf8_lossy(&a).into_owned());
                        })
                        .await
                        .unwrap(),
                );
            }
            tokio::time::sleep(Duration::from_millis(800)).await;
            let exprs2 = exprs.clone();
            let asked2 = asked.clone();
            all_roles(&sessions, Verb::Query, &mut results, move |role, s| {
                let exprs = exprs2.clone();
                let asked = asked2.clone();
                async move {
                    let mut local = Vec::new();
                    for (i, k) in exprs.iter().enumerate() {
                        let r = s.get(k.clone()).attachment(tag(&role, i)).timeout(SETTLE).await;
                        local.push(r.is_ok());
                    }
                    tokio::time::sleep(SETTLE).await;
                    let through = tags_of(&asked, &role, &exprs);
                    local
                        .into_iter()
                        .zip(through)
                        .map(|(ok, t)| if ok { t } else { Seen::Refused })
                        .collect()
                }
            })
            .await;
            drop(qs);
        }

        eprintln!("ACL probe: Subscriptions, queryables and tokens");
        // Subscriptions and queryables: the witness publishes and asks on every expression's
        // own key, and each subscriber or queryable is judged by that key alone (a session
        // hands what it receives to all of its matching subscribers and queryables).
        for verb in [Verb::Subscribe, Verb::Queryable] {
            let w = witness.clone();
            let own_keys: Vec<String> = exprs
                .iter()
                .enumerate()
                .map(|(i, k)| concrete(k.as_str(), i))
                .collect();
            let act = async move {
                tokio::time::sleep(Duration::from_millis(800)).await;
                for k in &own_keys {
                    if verb == Verb::Subscribe {
                        w.put(k.as_str(), "x").await.unwrap();
                    } else {
                        w.get(k.as_str())
                            .target(zenoh::query::QueryTarget::All)
                            .callback(|_| ())
                            .timeout(SETTLE)
                            .await
                            .unwrap();
                    }
                }
            };
            let exprs2 = exprs.clone();
            let probe = all_roles(&sessions, verb, &mut results, move |_, s| {
                let exprs = exprs2.clone();
                async move {
                    let mut held_subs = Vec::new();
                    let mut held_queryables = Vec::new();
                    let mut flags = Vec::new();
                    for (i, k) in exprs.iter().enumerate() {
                        let flag = Arc::new(AtomicBool::new(false));
                        let f = flag.clone();
                        let own = concrete(k.as_str(), i);
                        let ok = if verb == Verb::Subscribe {
                            let sub = s
                                .declare_subscriber(k.clone())
                                .callback(move |sample| {
                                    if sample.key_expr().as_str() == own {
                                        f.store(true, Ordering::Relaxed);
                                    }
                                })
                                .await;
                            let ok = sub.is_ok();
                            held_subs.push(sub);
                            ok
                        } else {
                            let q = s
                                .declare_queryable(k.clone())
                                .callback(move |query| {
                                    if query.key_expr().as_str() == own {
                                        f.store(true, Ordering::Relaxed);
                                    }
                                })
                                .await;
                            let ok = q.is_ok();
                            held_queryables.push(q);
                            ok
                        };
                        flags.push((flag, ok));
                    }
                    tokio::time::sleep(Duration::from_millis(800) + SETTLE + Duration::from_millis(800))
                        .await;
                    judged(&flags)
                }
            });
            let (_, ()) = tokio::join!(probe, act);
        }

        // Tokens, one role at a time (a token says its key, not who holds it).
        {
            let alive = Arc::new(std::sync::Mutex::new(BTreeSet::<String>::new()));
            let mut subs = Vec::new();
            for k in WITNESS_KEYS {
                let alive = alive.clone();
                subs.push(
                    witness
                        .liveliness()
                        .declare_subscriber(k)
                        .callback(move |s| {
                            if s.kind() == zenoh::sample::SampleKind::Put {
                                alive.lock().unwrap().insert(s.key_expr().to_string());
                            }
                        })
                        .await
                        .unwrap(),
                );
            }
            tokio::time::sleep(Duration::from_millis(800)).await;
            for (role, s) in &sessions {
                alive.lock().unwrap().clear();
                let mut tokens = Vec::new();
                for k in exprs.iter() {
                    tokens.push(s.liveliness().declare_token(k.clone()).await);
                }
                tokio::time::sleep(SETTLE).await;
                let seen = alive.lock().unwrap().clone();
                for (i, (k, t)) in exprs.iter().zip(&tokens).enumerate() {
                    let r = match t {
                        Err(_) => Seen::Refused,
                        Ok(_) if seen.contains(k.as_str()) => Seen::Through,
                        Ok(_) => Seen::Stopped,
                    };
                    results.insert((role.clone(), Verb::Token, i), r);
                }
                drop(tokens);
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
            drop(subs);
        }

        // Liveliness subscriptions, then liveliness queries: the witness holds a token on a
        // key inside every expression, and each expression is judged by its own key (a
        // session hands what it receives to all of its matching subscribers).
        {
            let mut tokens = Vec::new();
            for (i, k) in exprs.iter().enumerate() {
                tokens.push((i, concrete(k.as_str(), i)));
            }
            let w = witness.clone();
            let tokens2 = tokens.clone();
            let declare = async move {
                tokio::time::sleep(Duration::from_millis(800)).await;
                let mut held = Vec::new();
                for (_, t) in &tokens2 {
                    held.push(w.liveliness().declare_token(t.as_str()).await.unwrap());
                }
                held
            };
            let exprs2 = exprs.clone();
            let probe = all_roles(&sessions, Verb::LivelinessSubscribe, &mut results, move |_, s| {
                let exprs = exprs2.clone();
                async move {
                    let mut subs = Vec::new();
                    let mut flags = Vec::new();
                    for (i, k) in exprs.iter().enumerate() {
                        let flag = Arc::new(AtomicBool::new(false));
                        let f = flag.clone();
                        let own = concrete(k.as_str(), i);
                        let sub = s
                            .liveliness()
                            .declare_subscriber(k.clone())
                            .callback(move |sample| {
                                if sample.key_expr().as_str() == own {
                                    f.store(true, Ordering::Relaxed);
                                }
                            })
                            .await;
                        flags.push((flag, sub.is_ok()));
                        subs.push(sub);
                    }
                    tokio::time::sleep(Duration::from_millis(800) + SETTLE + Duration::from_millis(800))
                        .await;
                    drop(subs);
                    judged(&flags)
                }
            });
            let (_, held) = tokio::join!(probe, declare);
            eprintln!("ACL probe: liveliness queries");
            let exprs2 = exprs.clone();
            all_roles(&sessions, Verb::LivelinessGet, &mut results, move |_, s| {
                let exprs = exprs2.clone();
                async move {
                    // Replies go to a callback: a channel left full while more queries are
                    // sent would stall the session. Under this load a reply is now and then
                    // lost, so an unanswered query is asked once more, alone: a denied one is
                    // never answered, however often it is asked.
                    let ask = |i: usize, k: &OwnedKeyExpr, flag: &Arc<AtomicBool>| {
                        let f = flag.clone();
                        let own = concrete(k.as_str(), i);
                        s.liveliness()
                            .get(k.clone())
                            .callback(move |r| {
                                if r.result().is_ok_and(|s| s.key_expr().as_str() == own) {
                                    f.store(true, Ordering::Relaxed);
                                }
                            })
                            .timeout(3 * SETTLE)
                    };
                    let mut flags = Vec::new();
                    for (i, k) in exprs.iter().enumerate() {
                        let flag = Arc::new(AtomicBool::new(false));
                        let sent = ask(i, k, &flag).await;
                        flags.push((flag, sent.is_ok()));
                    }
                    // Thousands of queries at once, many answered with hundreds of tokens.
                    tokio::time::sleep(3 * SETTLE + SETTLE / 2).await;
                    for (i, k) in exprs.iter().enumerate() {
                        let (flag, sent) = &flags[i];
                        if *sent && !flag.load(Ordering::Relaxed) {
                            let _ = ask(i, k, flag).await;
                            tokio::time::sleep(Duration::from_millis(20)).await;
                        }
                    }
                    tokio::time::sleep(3 * SETTLE + SETTLE / 2).await;
                    judged(&flags)
                }
            })
            .await;
            eprintln!("ACL probe: liveliness queries done");
            drop(held);
        }
        eprintln!("ACL probe: closing");
        for (_, s) in sessions {
            let _ = tokio::time::timeout(Duration::from_secs(5), s.close()).await;
        }
        let _ = tokio::time::timeout(Duration::from_secs(5), witness.close()).await;
        results
    });

    // A key expression the client library itself refuses for a verb is refused to every
    // role alike: that is zenoh's rule, not the router's, and is left out of the count.
    let mut refused_by_client = BTreeSet::new();
    for ((role, verb, i), seen) in &results {
        if *seen == Seen::Refused {
            let all = ROLES
                .iter()
                .all(|r| results[&(r.to_string(), *verb, *i)] == Seen::Refused);
            assert!(
                all,
                "{role}'s session refused {verb:?} on {} but another role's did not",
                exprs[*i]
            );
            refused_by_client.insert((*verb, *i));
        }
    }
    let mut wrong = Vec::new();
    let mut through = BTreeMap::<String, usize>::new();
    let mut tried = 0;
    for ((role, verb, i), seen) in &results {
        if refused_by_client.contains(&(*verb, *i)) {
            continue;
        }
        tried += 1;
        let allowed = table[role]
            .get(verb)
            .is_some_and(|keys| keys.iter().any(|a| a.includes(&exprs[*i])));
        if *seen == Seen::Through {
            *through.entry(role.clone()).or_default() += 1;
        }
        if allowed != (*seen == Seen::Through) {
            wrong.push(format!(
                "{role} {verb:?} {}: {} but the README's table says {}",
                exprs[*i],
                if *seen == Seen::Through {
                    "got through"
                } else {
                    "was stopped"
                },
                if allowed { "allowed" } else { "denied" }
            ));
        }
    }
    eprintln!(
        "ACL probe: {} expressions × {} verbs × {} roles = {tried} tried ({} left to the client library's rules); through per role: {through:?}",
        exprs.len(),
        VERBS.len(),
        ROLES.len(),
        refused_by_client.len() * ROLES.len()
    );
    let log = std::fs::read_to_string(&log_path).unwrap();
    if !wrong.is_empty() {
        let _ = std::fs::write(
            std::env::temp_dir().join("catchds-acl-probe-wrong.txt"),
            wrong.join("\n"),
        );
    }
    assert!(
        wrong.is_empty(),
        "{} of {tried} probes disagree with the README's table:\n{}\nrouter log tail:\n{}",
        wrong.len(),
        wrong.iter().take(40).cloned().collect::<Vec<_>>().join("\n"),
        &log[log.len().saturating_sub(3000)..]
    );
    assert!(
        tried >= 300 * VERBS.len() * ROLES.len() / 2,
        "only {tried} probes were tried"
    );
    // Denials are logged, with the user and the key.
    let denial = log.lines().find(|l| {
        l.contains("WARN")
            && l.contains("access denied")
            && l.contains("user=observer")
            && l.contains("key=**")
    });
    assert!(
        denial.is_some(),
        "no warn line for the observer's put on `**`:\n{}",
        &log[log.len().saturating_sub(3000)..]
    );
    assert!(
        !log.lines()
            .any(|l| l.contains("access denied") && l.contains(WITNESS)),
        "the witness, allowed everything, was denied something"
    );
}
