//! catchds-bridge: the gymnasium-style env server over Zenoh and the hardware key adapters.
//! Not built yet: this crate holds its place in the workspace (issue 7).
