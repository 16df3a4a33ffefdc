//! The keys one keys env works on: the robot's (state, ball, events in; commands out) and
//! its own gym keys.

use super::*;

pub(super) type Inbox = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;
pub(super) type Queries = zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<Query>>;

/// The robot's keys the env listens to (`right_arm/state`, `ball/observation`,
/// `sim/events`).
pub(super) struct Inputs {
    pub(super) states: Inbox,
    pub(super) balls: Inbox,
    pub(super) events: Inbox,
}

/// Where the env's commands go: `right_arm/command`.
pub(super) struct Commands {
    pub(super) publisher: zenoh::pubsub::Publisher<'static>,
    pub(super) buf: Vec<u8>,
}

impl Commands {
    pub(super) async fn send(&mut self, stamp_s: f64, seq: u64, q: [f64; BOARD_DOF]) {
        codec::encode_into(&JointCommand::new(stamp_s, seq, q), &mut self.buf);
        if let Err(e) = self.publisher.put(self.buf.as_slice()).await {
            tracing::warn!("publishing a command: {e}");
        }
    }
}

/// The gym keys of env 0 and its liveliness token.
pub(super) struct GymKeys {
    pub(super) resets: Queries,
    pub(super) steps: Queries,
    pub(super) specs: Queries,
    pub(super) batches: Queries,
    pub(super) _token: zenoh::liveliness::LivelinessToken,
}

pub(super) async fn declare_robot_keys(
    session: &Session,
    robot: &RobotName,
) -> Result<(Inputs, Commands), StartError> {
    let inputs = Inputs {
        states: session
            .declare_subscriber(keys::joint_state(robot))
            .await
            .map_err(zerr("subscriber right_arm/state"))?,
        balls: session
            .declare_subscriber(keys::ball_observation(robot))
            .await
            .map_err(zerr("subscriber ball/observation"))?,
        events: session
            .declare_subscriber(keys::sim_events(robot))
            .await
            .map_err(zerr("subscriber sim/events"))?,
    };
    let publisher = session
        .declare_publisher(keys::joint_command(robot))
        .encoding(ENCODING)
        .await
        .map_err(zerr("publisher right_arm/command"))?;
    Ok((
        inputs,
        Commands {
            publisher,
            buf: Vec::with_capacity(256),
        },
    ))
}

pub(super) async fn declare_gym_keys(session: &Session, robot: &RobotName) -> Result<GymKeys, StartError> {
    let id = EnvId::index(0);
    let queryable = |key: String, what: &'static str| async move {
        session.declare_queryable(key).await.map_err(zerr(what))
    };
    let name = ServiceName::new("gym-0").map_err(|e| StartError::Config(e.to_string()))?;
    Ok(GymKeys {
        resets: queryable(keys::gym_reset(&id), "queryable gym reset").await?,
        steps: queryable(keys::gym_step(&id), "queryable gym step").await?,
        specs: queryable(keys::gym_spec(&id), "queryable gym spec").await?,
        batches: queryable(keys::gym_batch_step(), "queryable gym batch").await?,
        _token: session
            .liveliness()
            .declare_token(keys::alive(robot, &name))
            .await
            .map_err(zerr("liveliness token"))?,
    })
}

/// The robot's first joint state, or `None` if `shutdown` comes first.
pub(super) async fn first_state(
    states: &Inbox,
    shutdown: &mut (impl Future<Output = ()> + Unpin),
) -> Option<JointState> {
    loop {
        tokio::select! {
            () = &mut *shutdown => return None,
            s = states.recv_async() => {
                let s = s.ok()?;
                if let Ok(js) = codec::decode::<JointState>(&s.payload().to_bytes()) {
                    return Some(js);
                }
            }
        }
    }
}
