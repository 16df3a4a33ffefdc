//! A client of one control board served by `controlBoard_nws_yarp`: `{prefix}/{part}/rpc:i`
//! for requests, `command:i` for streamed references, `state:o` for the encoders
//! (`src/devices/ControlBoardWrapper/{RPCMessagesParser,StreamingMessagesParser}.cpp` of
//! YARP 3.5; vocabs from `libYARP_dev/src/yarp/dev/*.h`).
//!
//! Requests are Bottles of vocabs, `[get] [axes]`, answered `[is] axes 16` or `[fail]`.
//! A streamed reference is a `CommandMessage`, a pair written as a two-item list (tag 256,
//! count 2) of a Bottle head, e.g. `[dpog] 7 (0 1 2 3 4 5 6)`, and a Vector body (tag
//! 256 + 10, the count, the doubles). Angles on the board are degrees.

use std::time::Duration;

use crate::bottle::{Text, Value, vocab};
use crate::name::NameServer;
use crate::port::PortError;
use crate::wire::{Command, Link, WireError};

/// `[get]`.
pub const GET: i32 = vocab("get");
/// `[set]`.
pub const SET: i32 = vocab("set");
/// `[is]`.
pub const IS: i32 = vocab("is");
/// `[fail]`.
pub const FAIL: i32 = vocab("fail");
/// `[prot]`: the protocol version, answered `[prot] major minor tweak`.
pub const PROTOCOL: i32 = vocab("prot");
/// `[axes]`.
pub const AXES: i32 = vocab("axes");
/// `[llim]`: a joint's position limits \[deg\].
pub const LIMITS: i32 = vocab("llim");
/// `[encs]`: all encoders \[deg\].
pub const ENCODERS: i32 = vocab("encs");
/// `[icmd]`: the control-mode interface.
pub const CONTROL_MODE_IFACE: i32 = vocab("icmd");
/// `[cmod]`: one joint's control mode.
pub const CONTROL_MODE: i32 = vocab("cmod");
/// `[cmds]`: every joint's control mode.
pub const CONTROL_MODES: i32 = vocab("cmds");
/// `[posg]`: a position move of a group of joints (rpc).
pub const POSITION_MOVE_GROUP: i32 = vocab("posg");
/// `[dpog]`: a position-direct reference for a group of joints (streamed).
pub const POSITION_DIRECT_GROUP: i32 = vocab("dpog");
/// `[pos]`: position control mode (a trajectory generator moves to each target).
pub const MODE_POSITION: i32 = vocab("pos");
/// `[posd]`: position-direct mode (each reference is the set point, streamed).
pub const MODE_POSITION_DIRECT: i32 = vocab("posd");
/// The `remote_controlboard` protocol this client speaks (ICUB.md: checked on connect).
pub const PROTOCOL_VERSION: (i64, i64) = (1, 9);

/// What can go wrong with a board.
#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    /// A port could not be reached.
    #[error(transparent)]
    Port(#[from] PortError),
    /// A connection failed.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The board answered `[fail]` or something unexpected.
    #[error("{port}: {request} answered {reply}")]
    Refused {
        /// The rpc port.
        port: String,
        /// The request, as text.
        request: String,
        /// The answer, as text.
        reply: String,
    },
    /// A board speaking another protocol version.
    #[error(
        "{port} speaks control-board protocol {major}.{minor}, catchds speaks 1.9 (YARP 3.x); YARP 4 is not wire-compatible"
    )]
    Version {
        /// The rpc port.
        port: String,
        /// Its major version.
        major: i64,
        /// Its minor version.
        minor: i64,
    },
}

/// One control board: its rpc link and its streaming link.
pub struct Board {
    base: String,
    rpc: Link,
    stream: Link,
    axes: usize,
    head: Vec<u8>,
    body: Vec<u8>,
}

impl Board {
    /// Connects to the board `base` (e.g. `/icub/right_arm`) as `me` (e.g.
    /// `/catchds/yarp/right_arm`), checks its protocol version and reads its axes.
    pub fn connect(ns: &NameServer, base: &str, me: &str) -> Result<Self, BoardError> {
        let find = |suffix: &str| -> Result<std::net::SocketAddr, BoardError> {
            let name = format!("{base}/{suffix}");
            Ok(ns
                .query(&name)
                .map_err(PortError::from)?
                .ok_or(PortError::NotFound(name))?
                .addr)
        };
        let timeout = Duration::from_secs(1);
        let rpc = Link::connect(find("rpc:i")?, &format!("{me}/rpc:o"), true, timeout)?;
        let stream = Link::connect(find("command:i")?, &format!("{me}/command:o"), false, timeout)?;
        let mut b = Self {
            base: base.to_owned(),
            rpc,
            stream,
            axes: 0,
            head: Vec::with_capacity(128),
            body: Vec::with_capacity(256),
        };
        let prot = b.request(&[Value::Vocab(GET), Value::Vocab(PROTOCOL)])?;
        let nums: Vec<i64> = prot.iter().filter_map(Value::as_i64).collect();
        if nums.len() < 2 || (nums[0], nums[1]) != PROTOCOL_VERSION {
            return Err(BoardError::Version {
                port: b.rpc_name(),
                major: nums.first().copied().unwrap_or(-1),
                minor: nums.get(1).copied().unwrap_or(-1),
            });
        }
        let axes = b.get_is(AXES, &[])?;
        b.axes = axes
            .first()
            .and_then(Value::as_i64)
            .and_then(|n| usize::try_from(n).ok())
            .ok_or_else(|| b.refused(&[Value::Vocab(GET), Value::Vocab(AXES)], &axes))?;
        Ok(b)
    }

    fn rpc_name(&self) -> String {
        format!("{}/rpc:i", self.base)
    }

    fn refused(&self, request: &[Value], reply: &[Value]) -> BoardError {
        BoardError::Refused {
            port: self.rpc_name(),
            request: Text(request).to_string(),
            reply: Text(reply).to_string(),
        }
    }

    /// The board's name, e.g. `/icub/right_arm`.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Its number of joints.
    pub fn axes(&self) -> usize {
        self.axes
    }

    /// Sends `request` on `rpc:i`; a `[fail]` answer is an error.
    pub fn request(&mut self, request: &[Value]) -> Result<Vec<Value>, BoardError> {
        let reply = self.rpc.call(request)?;
        if reply.first().and_then(Value::as_vocab) == Some(FAIL) || reply.is_empty() {
            return Err(self.refused(request, &reply));
        }
        Ok(reply)
    }

    /// `[get] [what] args…`, answered `[is] what … values`: returns the values.
    fn get_is(&mut self, what: i32, args: &[Value]) -> Result<Vec<Value>, BoardError> {
        let mut req = vec![Value::Vocab(GET), Value::Vocab(what)];
        req.extend_from_slice(args);
        let reply = self.request(&req)?;
        if reply.first().and_then(Value::as_vocab) != Some(IS) || reply.len() < 2 + args.len() {
            return Err(self.refused(&req, &reply));
        }
        Ok(reply[2 + args.len()..].to_vec())
    }

    /// Joint `j`'s position limits \[deg\], as the board reports them (`[get] [llim] j`).
    pub fn limits(&mut self, j: usize) -> Result<(f64, f64), BoardError> {
        let v = self.get_is(LIMITS, &[Value::Int32(j as i32)])?;
        match (
            v.first().and_then(Value::as_f64),
            v.get(1).and_then(Value::as_f64),
        ) {
            (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo <= hi => Ok((lo, hi)),
            _ => Err(self.refused(&[Value::Vocab(GET), Value::Vocab(LIMITS)], &v)),
        }
    }

    /// All encoders \[deg\] (`[get] [encs]`).
    pub fn encoders(&mut self) -> Result<Vec<f64>, BoardError> {
        let v = self.get_is(ENCODERS, &[])?;
        let list = v
            .first()
            .and_then(Value::as_list)
            .map(<[Value]>::to_vec)
            .unwrap_or(v);
        Ok(list.iter().filter_map(Value::as_f64).collect())
    }

    /// Every joint's control mode, as vocabs (`[get] [icmd] [cmds]`).
    pub fn control_modes(&mut self) -> Result<Vec<i32>, BoardError> {
        let req = [
            Value::Vocab(GET),
            Value::Vocab(CONTROL_MODE_IFACE),
            Value::Vocab(CONTROL_MODES),
        ];
        let reply = self.request(&req)?;
        let modes: Vec<i32> = reply
            .iter()
            .rev()
            .find_map(Value::as_list)
            .map(|l| l.iter().filter_map(Value::as_vocab).collect())
            .unwrap_or_default();
        if modes.len() != self.axes {
            return Err(self.refused(&req, &reply));
        }
        Ok(modes)
    }

    /// Sets joint `j`'s control mode (`[set] [icmd] [cmod] j [mode]`).
    pub fn set_control_mode(&mut self, j: usize, mode: i32) -> Result<(), BoardError> {
        self.request(&[
            Value::Vocab(SET),
            Value::Vocab(CONTROL_MODE_IFACE),
            Value::Vocab(CONTROL_MODE),
            Value::Int32(j as i32),
            Value::Vocab(mode),
        ])
        .map(drop)
    }

    /// A position move of `joints` to `targets_deg` (`[set] [posg] n (joints) (targets)`),
    /// for joints in position mode: the board's trajectory generator takes them there.
    pub fn position_move(&mut self, joints: &[usize], targets_deg: &[f64]) -> Result<(), BoardError> {
        self.request(&[
            Value::Vocab(SET),
            Value::Vocab(POSITION_MOVE_GROUP),
            Value::Int32(joints.len() as i32),
            Value::List(joints.iter().map(|&j| Value::Int32(j as i32)).collect()),
            Value::List(targets_deg.iter().map(|&x| Value::Float64(x)).collect()),
        ])
        .map(drop)
    }

    /// Streams a position-direct reference for `joints` on `command:i`, as
    /// `remote_controlboard`'s `setPositions(n, joints, refs)` does (no reply).
    pub fn stream_position_direct(&mut self, joints: &[usize], refs_deg: &[f64]) -> Result<(), BoardError> {
        self.head.clear();
        Value::encode_into(
            &[
                Value::Vocab(POSITION_DIRECT_GROUP),
                Value::Int32(joints.len() as i32),
                Value::List(joints.iter().map(|&j| Value::Int32(j as i32)).collect()),
            ],
            &mut self.head,
        );
        encode_command_message(&self.head, refs_deg, &mut self.body);
        self.stream.send(
            &Command::Data {
                reply: false,
                envelope: None,
            },
            &[&self.body],
        )?;
        Ok(())
    }
}

/// A `CommandMessage` (`PortablePair<Bottle, Vector>`): `256 2`, the head Bottle as given,
/// then the Vector `266 n` and its doubles.
pub fn encode_command_message(head: &[u8], values: &[f64], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&256i32.to_le_bytes());
    out.extend_from_slice(&2i32.to_le_bytes());
    out.extend_from_slice(head);
    encode_vector(values, out);
}

/// A `yarp::sig::Vector` of doubles, appended to `out`.
pub fn encode_vector(values: &[f64], out: &mut Vec<u8>) {
    out.extend_from_slice(&(256i32 + 10).to_le_bytes());
    out.extend_from_slice(&(values.len() as i32).to_le_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Reads a `yarp::sig::Vector` of doubles (or any flat Bottle of numbers) from `bytes`.
pub fn decode_vector(bytes: &[u8]) -> Result<Vec<f64>, crate::bottle::BottleError> {
    let items = crate::bottle::decode(bytes)?;
    items
        .iter()
        .map(|v| {
            v.as_f64().ok_or(crate::bottle::BottleError::Unsupported(
                "a non-number in a vector",
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vector_is_a_specialised_list_of_doubles() {
        let mut b = Vec::new();
        encode_vector(&[1.0, -2.5], &mut b);
        assert_eq!(&b[..8], &[10, 1, 0, 0, 2, 0, 0, 0]);
        assert_eq!(decode_vector(&b).expect("decodes"), [1.0, -2.5]);
        assert_eq!(b, Value::encode(&[Value::Float64(1.0), Value::Float64(-2.5)]));
    }

    #[test]
    fn a_command_message_is_a_pair_of_head_and_vector() {
        let head = Value::encode(&[
            Value::Vocab(POSITION_DIRECT_GROUP),
            Value::Int32(1),
            Value::List(vec![Value::Int32(3)]),
        ]);
        let mut b = Vec::new();
        encode_command_message(&head, &[30.0], &mut b);
        let items = crate::bottle::decode(&b).expect("a pair decodes as a two-item list");
        assert_eq!(items.len(), 2);
        assert_eq!(
            items[0].as_list().and_then(|h| h[0].as_vocab()),
            Some(POSITION_DIRECT_GROUP)
        );
        assert_eq!(items[1], Value::List(vec![Value::Float64(30.0)]));
    }
}
