//! Finding and loading bundles, version and layout checks, and the contained
//! component handles the runtime calls.
//!
//! Loading a bundle (see [`load_bundle`]) checks, in order: the file exists
//! and is not empty; its sha256 matches the manifest's pin (before the file is
//! opened); it is a shared library of this platform; it exports the
//! `eima_bundle_info` symbol and was built against this runtime's plugin-api
//! release line; abi_stable accepts its root module's version and layout.
//! Each failure is a [`LoadError`] naming the file and what to do.

mod error;
mod load;
mod registry;
mod search;

pub use error::{ApiMismatch, BuildError, ComponentFault, LoadError, LoadErrors};
pub use load::{LoadedBundle, load_bundle, sha256_file};
pub use registry::{Condition, Controller, Driver, Registry};
pub use search::{BundleRequest, BundleSource, FoundIn, SearchPath, absolute};

use eima_plugin_api::channels::{ARM_LINK_POSES, SIM_OBJECT_POSES};

/// The well-known display-only channels: what a simulation driver publishes
/// for recordings and live views (the arm's link frames, the simulated
/// objects' true poses) and no real device has; a driver marks its own with
/// `ChannelSpec::display_only`. A bundle whose controller or condition reads
/// one is refused at load ([`LoadError::ReadsDisplayChannel`]): a condition
/// that feels the simulator's truth works only in simulation.
pub const DISPLAY_ONLY_CHANNELS: [&str; 2] = [ARM_LINK_POSES.name, SIM_OBJECT_POSES.name];
