//! Live telemetry (placeholder for the merge of the Foxglove server).

/// Where the recorder's messages also go while a run is watched live.
pub trait LiveSink: Send + Sync {
    /// Declares a topic (idempotent).
    fn advertise(&self, topic: &str, schema_name: &str, schema: &str) -> u32;
    /// One message of topic `channel` at `log_time_ns`.
    fn publish(&self, channel: u32, log_time_ns: u64, payload: &[u8]);
}
