//! Live telemetry: the recorder's messages, while a run is watched, also go
//! to a [`LiveSink`] besides the MCAP file — the same
//! topics (`/state`, `/sensor/<channel>`, `/command/<actuator>`, `/tf`,
//! `/scene/…`), the same JSON messages and JSON Schemas, at the same
//! (simulated) log times.
//!
//! [`FoxgloveServer`](foxglove::FoxgloveServer) is the sink
//! `eima serve` uses: a WebSocket server speaking the Foxglove WebSocket
//! protocol (`foxglove.websocket.v1`), so the Foxglove app or Lichtblick
//! shows the run as it happens. `zenoh` (cargo feature `zenoh`) serves
//! the control protocol, the events and the telemetry over Zenoh.

pub mod foxglove;
#[cfg(feature = "zenoh")]
pub mod zenoh;

/// Where the recorder's messages also go while a run is watched live. Called from the recorder's thread, never from the control tick: an implementation must never block for long (a slow client's messages are dropped and counted, not waited for).
pub trait LiveSink: Send + Sync {
    /// Declares a topic (idempotent: the same topic again gives the same id). `schema` is a JSON Schema (text); messages are JSON.
    fn advertise(&self, topic: &str, schema_name: &str, schema: &str) -> u32;
    /// One message of topic `channel` at `log_time_ns` (simulated time, ns).
    fn publish(&self, channel: u32, log_time_ns: u64, payload: &[u8]);
}
