//! The env server: `catchds gym`'s envs ([`crate::host::EnvHost`]) behind Zenoh queryables.
//!
//! | key | role |
//! |---|---|
//! | `catchds/gym/{env}/reset` | [`GymReset`] → [`Transition`] (or [`Released`] with `release`) |
//! | `catchds/gym/{env}/step` | [`GymStep`] → [`Transition`] |
//! | `catchds/gym/{env}/spec` | any payload → [`GymSpec`] (spaces, reward, limits, the env's status) |
//! | `catchds/gym/batch/step` | [`BatchStep`] → [`BatchReply`]: many envs in one query |
//! | `catchds/@alive/{robot}/gym-{env}` | liveliness token per env |
//!
//! Errors are answered with `reply_err` carrying a [`ServiceError`]: `bad_request` (the
//! payload does not decode, an action of the wrong shape or with NaN/∞, a seed that is not
//! an unsigned 64-bit integer, an env id the server does not have in a batch),
//! `unknown_scenario`, `wrong_mode` (a step before a reset, after the episode ended, or on
//! an env the client has not reset; `expert`/`residual` on a server without models),
//! `unavailable` (the env is held by another client), `fault` (the physics failed; reset).
//! A refused request changes nothing and the server keeps serving. Claims, the idle
//! reclaim, batches and faults are [`crate::host`]'s.
//!
//! # Threads
//! Each env's requests are answered in Zenoh's callback, on the thread that received them;
//! requests on different envs run in parallel on the runtime's worker threads (two by
//! default).
//!
//! [`GymReset`]: catchds_schemas::gym::GymReset
//! [`GymStep`]: catchds_schemas::gym::GymStep
//! [`Transition`]: catchds_schemas::gym::Transition
//! [`Released`]: catchds_schemas::gym::Released
//! [`GymSpec`]: catchds_schemas::gym::GymSpec
//! [`BatchStep`]: catchds_schemas::gym::BatchStep
//! [`BatchReply`]: catchds_schemas::gym::BatchReply

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use catchds_schemas::codec::{self, ENCODING};
use catchds_schemas::keys::{self, ServiceName};
use catchds_schemas::messages::ServiceError;
use zenoh::Session;
use zenoh::query::Query;

use crate::env::EnvContext;
pub use crate::host::{
    EnvHost, MAX_ENVS, MAX_IDLE_TIMEOUT_S, ServerConfig, ServerStats, StartError, check_envs,
    check_idle_timeout,
};

fn zerr(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> StartError {
    let what = what.into();
    move |e| StartError::Zenoh {
        what,
        reason: e.to_string(),
    }
}

pub(crate) fn payload(query: &Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default()
}

/// Declares a queryable on `key` whose queries `answer` replies to in the callback.
async fn answering(
    session: &Session,
    key: String,
    what: &'static str,
    answer: impl Fn(&Query) + Send + Sync + 'static,
) -> Result<zenoh::query::Queryable<()>, StartError> {
    session
        .declare_queryable(key)
        .callback(move |q| answer(&q))
        .await
        .map_err(zerr(what))
}

fn answer_now(query: &Query, result: Result<Vec<u8>, ServiceError>) {
    use zenoh::Wait as _;
    let sent = match result {
        Ok(bytes) => query
            .reply(query.key_expr().clone(), bytes)
            .encoding(ENCODING)
            .wait(),
        Err(err) => query.reply_err(codec::encode(&err)).encoding(ENCODING).wait(),
    };
    if let Err(e) = sent {
        tracing::warn!("replying on {}: {e}", query.key_expr());
    }
}

/// Serves one env's three queryables. The requests are answered in Zenoh's callback, on
/// the thread that received them: no hop to another thread on the way, which is most of a
/// loopback round trip. Requests from one session arrive on one link and are answered in
/// order; different client sessions are served on different threads.
async fn serve_env(
    shared: Arc<EnvHost>,
    i: usize,
    session: Session,
    ready: tokio::sync::mpsc::Sender<Result<(), StartError>>,
) -> Result<(), StartError> {
    let id = keys::EnvId::index(i);
    let s = shared.clone();
    let _resets = answering(&session, keys::gym_reset(&id), "queryable gym reset", move |q| {
        let started = Instant::now();
        answer_now(q, s.reset(i, &payload(q), started));
    })
    .await?;
    let s = shared.clone();
    let _steps = answering(&session, keys::gym_step(&id), "queryable gym step", move |q| {
        let started = Instant::now();
        answer_now(q, s.step(i, &payload(q), started));
    })
    .await?;
    let s = shared.clone();
    let _specs = answering(&session, keys::gym_spec(&id), "queryable gym spec", move |q| {
        answer_now(q, Ok(s.spec(i)));
    })
    .await?;
    let name = ServiceName::new(&format!("gym-{id}")).map_err(|e| StartError::Config(e.to_string()))?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(&shared.config().robot, &name))
        .await
        .map_err(zerr("liveliness token"))?;
    let _ = ready.send(Ok(())).await;
    std::future::pending::<()>().await;
    Ok(())
}

async fn serve_batch(
    shared: Arc<EnvHost>,
    session: Session,
    ready: tokio::sync::mpsc::Sender<Result<(), StartError>>,
) -> Result<(), StartError> {
    // Answered in the callback like the per-env queries; the batch itself spreads over
    // scoped threads, so the receiving thread is one of its workers.
    let _batches = session
        .declare_queryable(keys::gym_batch_step())
        .callback(move |q| {
            let started = Instant::now();
            let r = shared.batch(&payload(&q), started);
            answer_now(&q, r);
        })
        .await
        .map_err(zerr("queryable gym/batch/step"))?;
    let _ = ready.send(Ok(())).await;
    std::future::pending::<()>().await;
    Ok(())
}

/// Runs the env server on `session` until `shutdown` completes; returns its counters.
///
/// Declares every env's queryables, then its liveliness token (a client that sees an env's
/// token can query it), logs "gym server up" once all are declared, then serves.
pub async fn run(
    session: &Session,
    ctx: EnvContext,
    cfg: ServerConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<ServerStats, StartError> {
    check_envs(cfg.envs)?;
    check_idle_timeout(cfg.idle_timeout_s)?;
    let shared = Arc::new(EnvHost::new(Arc::new(ctx), cfg));
    let mut tasks = tokio::task::JoinSet::new();
    // Every declaring task reports Ok once its queryables (and token) are declared, or its
    // error; the server is up when all have.
    let (ready_tx, mut ready_rx) = tokio::sync::mpsc::channel::<Result<(), StartError>>(8);
    for i in 0..shared.env_ids().len() {
        let (s, z) = (shared.clone(), session.clone());
        let tx = ready_tx.clone();
        tasks.spawn(async move {
            if let Err(e) = serve_env(s, i, z, tx.clone()).await {
                let _ = tx.send(Err(e)).await;
            }
        });
    }
    {
        let (s, z) = (shared.clone(), session.clone());
        let tx = ready_tx.clone();
        tasks.spawn(async move {
            if let Err(e) = serve_batch(s, z, tx.clone()).await {
                let _ = tx.send(Err(e)).await;
            }
        });
    }
    drop(ready_tx);
    for _ in 0..=shared.env_ids().len() {
        match ready_rx.recv().await {
            Some(Ok(())) => {}
            Some(Err(e)) => {
                tasks.abort_all();
                return Err(e);
            }
            None => break,
        }
    }
    {
        let s = shared.clone();
        let every = Duration::from_secs_f64((s.config().idle_timeout_s / 4.0).clamp(0.05, 1.0));
        tasks.spawn(async move {
            let mut tick = tokio::time::interval(every);
            loop {
                tick.tick().await;
                s.sweep();
            }
        });
    }
    tracing::info!(
        envs = shared.env_ids().len(),
        robot = shared.config().robot.as_str(),
        scenario = shared.context().default_scenario.as_str(),
        expert = shared.context().expert_available(),
        idle_timeout_s = shared.config().idle_timeout_s,
        "gym server up (embedded backend)"
    );
    tokio::pin!(shutdown);
    let result = tokio::select! {
        () = &mut shutdown => Ok(()),
        Some(Err(e)) = ready_rx.recv() => Err(e),
    };

    tasks.abort_all();
    while tasks.join_next().await.is_some() {}
    let stats = shared.stats();
    tracing::info!(?stats, "gym server stopped");
    result.map(|()| stats)
}
