//! catchds-yarp: YARP 3 spoken natively, with no C++ at build time, for the real iCub and
//! its YARP simulators.
//!
//! - [`bottle`]: Bottles, YARP's binary lists (`doc/data_rep.dox`).
//! - [`wire`]: the `tcp` carrier, messages, port commands and envelopes
//!   (`doc/yarp_protocol.dox`).
//! - [`name`]: the name server (`NAME_SERVER query/register`).
//! - [`port`]: input and output ports.
//! - [`board`]: a control board served by `controlBoard_nws_yarp`.
//! - [`testbot`]: a test robot of real YARP processes.
//! - [`adapter`]: `catchds yarp`, the robot's YARP network behind the Zenoh keys.
//!
//! The facts come from YARP 3.5.0's own documents and sources (the `yarp-middleware`
//! 3.5.0 source distribution on PyPI), cited in each module; `yarp/golden/` holds bytes
//! captured from that YARP, which the tests hold this code to. YARP 4 changed Bottle tags
//! and the control board's rpc and is not wire-compatible.
#![warn(missing_docs)]

pub mod adapter;
pub mod board;
pub mod bottle;
pub mod name;
pub mod port;
pub mod testbot;
pub mod wire;
