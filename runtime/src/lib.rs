//! # eima-runtime
//!
//! The runtime of eima (Embodiment-Independent Manipulation Architecture,
//! after Laaksonen, Felip, Morales and Kyrki, "Embodiment Independent
//! Manipulation Through Action Abstraction"): it reads a platform manifest,
//! loads the platform's bundles (dlopen'ed `cdylib`s speaking
//! [`eima_plugin_api`]) and builds their primitive controllers, transition
//! conditions and hardware drivers, each call contained so that a faulty
//! plugin ends in a safe stop rather than a crashed process.
//!
//! The `eima` command is its front end; this library is what it is made of.
//!
//! ```no_run
//! use eima_runtime::{Manifest, Registry, SearchPath};
//! use eima_plugin_api::{AttributeSet, AttrValue, ChannelSlot};
//!
//! let manifest = Manifest::from_path("manifests/melfa_rv3sb_pg70.toml".as_ref())?;
//! let registry = Registry::load(&manifest.bundles, &SearchPath::new(&manifest.dir))?;
//! for bundle in registry.bundles() {
//!     println!("{} from {}", bundle.name, bundle.path.display());
//! }
//! let timeout = registry.build_condition(
//!     "common.timeout",
//!     &AttributeSet::new().with("seconds", AttrValue::Number(5.0)),
//!     &[],
//! )?;
//! # let _ = timeout;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Modules: [`plugin`] finds and loads bundles; [`manifest`] reads platform
//! manifests; [`scenario`] reads scenarios, the true world of a simulated
//! run; [`sweep`] runs an action over a grid of the world's factors;
//! [`diagnostic`] renders what is wrong with any of them; [`exit`] holds the
//! command's exit codes.

pub mod action;
pub mod diagnostic;
pub mod exec;
pub mod exit;
pub mod live;
pub mod manifest;
pub mod plugin;
pub mod record;
pub mod scenario;
mod suggest;
pub mod sweep;
pub mod translate;

pub use diagnostic::Issue;
pub use manifest::{MANIFEST_VERSION, Manifest, ManifestError};
pub use plugin::{
    BuildError, BundleRequest, BundleSource, ComponentFault, Condition, Controller, Driver, FoundIn, LoadError,
    LoadErrors, LoadedBundle, Registry, SearchPath,
};
pub use suggest::closest as suggest_closest;
