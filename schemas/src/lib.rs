//! catchds-schemas: what crosses a process boundary in catchds.
//!
//! - [`messages`]: the payloads of the keys in DESIGN.md's table ([`JointState`],
//!   [`JointCommand`], [`BallObservation`], [`CatchPlan`], [`BallPrediction`],
//!   [`ResetRequest`]/[`ResetReply`], [`EpisodeEvent`]).
//! - [`codec`]: the only way to turn them into bytes and back (MessagePack with named
//!   fields, strict typed decoding, [`PROTOCOL_VERSION`]).
//! - [`keys`]: every Zenoh key expression, built from a validated [`keys::RobotName`].
//! - [`gym`]: the gym bridge's requests and replies (`catchds/gym/...`), under the same
//!   codec and golden vectors.
//!
//! ```
//! use catchds_schemas::{codec, BallObservation};
//! let obs = BallObservation::new(1.25, [-1.0, 0.2, 0.3]);
//! let bytes = codec::encode(&obs);
//! let back: BallObservation = codec::decode(&bytes).unwrap();
//! assert_eq!(back, obs);
//! ```
#![warn(missing_docs)]

pub mod codec;
pub mod gym;
pub mod keys;
pub mod messages;
pub mod throttle;

pub use codec::{CodecError, PROTOCOL_VERSION};
pub use messages::*;
