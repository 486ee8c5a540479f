//! The error value every plugin entry point returns instead of unwinding.

use std::fmt;

use abi_stable::{StableAbi, std_types::RString};

/// What went wrong inside a plugin call.
#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The component reported an error itself (bad attribute, device fault, …).
    Failed,
    /// The component panicked; the panic was caught inside the bundle.
    Panicked,
    /// The component was called again after it had panicked; it refuses to run
    /// on state a panic may have left half-updated.
    Poisoned,
    /// The runtime asked for something the bundle does not provide.
    Unknown,
}

/// An error crossing the plugin boundary: a kind and a human-readable message.
///
/// Building one allocates, which is fine: an error ends the tick in a safe stop.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Eq)]
pub struct PluginError {
    /// What kind of failure this is.
    pub kind: ErrorKind,
    /// A sentence saying what went wrong.
    pub message: RString,
}

impl PluginError {
    /// A failure the component reports itself.
    pub fn new(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Failed, message: RString::from(message.into()) }
    }

    /// A failure of the given kind.
    pub fn with_kind(kind: ErrorKind, message: impl Into<String>) -> Self {
        Self { kind, message: RString::from(message.into()) }
    }
}

impl fmt::Display for PluginError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            ErrorKind::Panicked => write!(f, "panicked: {}", self.message),
            ErrorKind::Poisoned => write!(f, "refused after an earlier panic: {}", self.message),
            ErrorKind::Failed | ErrorKind::Unknown => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for PluginError {}

impl From<String> for PluginError {
    fn from(message: String) -> Self {
        Self::new(message)
    }
}

impl From<&str> for PluginError {
    fn from(message: &str) -> Self {
        Self::new(message)
    }
}
