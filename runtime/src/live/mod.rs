//! The live side of `eima serve`: the long-lived runtime's transports.
//!
//! [`zenoh`] (cargo feature `zenoh`) serves the control protocol, the events
//! and the telemetry over Zenoh.

#[cfg(feature = "zenoh")]
pub mod zenoh;
