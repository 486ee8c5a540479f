//! Why a bundle did not load.

use std::{fmt, path::PathBuf};

use eima_plugin_api::PluginError;

/// Why one bundle could not be loaded. Every variant names the file (its full
/// path) and says what to do.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// A `name = …` entry matched no file on the search path.
    #[error(
        "bundle `{name}` ({file}) was not found; searched:{}\n  help: build it (`cargo build --workspace`), add its folder to EIMA_PLUGIN_PATH, or give `path = \"…\"` in the manifest",
        list(searched)
    )]
    NotFound {
        /// The bundle name.
        name: String,
        /// The file name looked for.
        file: String,
        /// Every folder searched, in order.
        searched: Vec<PathBuf>,
    },
    /// A `path = …` entry names no file.
    #[error("{}: no such file\n  help: check the bundle's `path` in the manifest (it is relative to the manifest's folder)", path.display())]
    MissingFile {
        /// The full path.
        path: PathBuf,
    },
    /// The file exists but cannot be read.
    #[error("{}: cannot be read: {source}", path.display())]
    Unreadable {
        /// The full path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is empty.
    #[error("{}: the file is empty, not a shared library\n  help: rebuild the bundle; the file may have been truncated while copying", path.display())]
    EmptyFile {
        /// The full path.
        path: PathBuf,
    },
    /// The file is not a shared library for this platform.
    #[error("{}: not a shared library: {what}\n  help: point the manifest at the bundle's .so file (built by `cargo build`)", path.display())]
    NotSharedLibrary {
        /// The full path.
        path: PathBuf,
        /// What the file looks like instead.
        what: String,
    },
    /// The dynamic loader refused the library.
    #[error("{}: the shared library could not be opened: {reason}", path.display())]
    OpenFailed {
        /// The full path.
        path: PathBuf,
        /// The loader's own message.
        reason: String,
    },
    /// A shared library without the info symbol.
    #[error(
        "{}: not an eima bundle: it exports no `{}` symbol\n  help: a bundle registers its components with `eima_plugin_api::export_bundle!`",
        path.display(),
        eima_plugin_api::BUNDLE_INFO_SYMBOL
    )]
    NotABundle {
        /// The full path.
        path: PathBuf,
    },
    /// The info symbol exists but does not describe an eima bundle.
    #[error("{}: the `{}` symbol is not an eima bundle description: {reason}", path.display(), eima_plugin_api::BUNDLE_INFO_SYMBOL)]
    BadInfo {
        /// The full path.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// Built against another plugin-api release line.
    #[error(
        "{}: bundle `{}` {} was built against plugin-api {} ({}); this runtime speaks plugin-api {}: rebuild the bundle against plugin-api {}\n  help: docs/writing-plugins.md says what changed between release lines and how to port a bundle",
        .0.path.display(), .0.bundle, .0.bundle_version, .0.bundle_api, .0.rustc, .0.runtime_api, .0.runtime_api
    )]
    ApiMismatch(Box<ApiMismatch>),
    /// Built against a newer plugin-api of this runtime's line.
    #[error(
        "{}: bundle `{}` {} was built against plugin-api {}, newer than this runtime's plugin-api {}: a runtime cannot use what a newer plugin-api added
  help: upgrade eima to a release built with plugin-api {} or later, or rebuild the bundle against plugin-api {}",
        .0.path.display(), .0.bundle, .0.bundle_version, .0.bundle_api, .0.runtime_api, .0.bundle_api, .0.runtime_api
    )]
    BundleNewer(Box<ApiMismatch>),
    /// Built with `panic = "abort"`: its panics cannot be contained.
    #[error(
        "{}: bundle `{bundle}` was built with panic = \"abort\": a panic inside it would end the whole process, not only the run\n  help: rebuild it with panic = \"unwind\" (Cargo's default) in its [profile] sections",
        path.display()
    )]
    PanicAbort {
        /// The full path.
        path: PathBuf,
        /// The bundle's name.
        bundle: String,
    },
    /// abi_stable's version or layout check refused the root module.
    #[error(
        "{}: bundle `{bundle}` failed the stable-ABI check of its root module: {detail}\n  help: rebuild the bundle against this runtime's plugin-api ({})",
        path.display(),
        eima_plugin_api::API_VERSION
    )]
    Layout {
        /// The full path.
        path: PathBuf,
        /// The bundle's name.
        bundle: String,
        /// abi_stable's explanation.
        detail: String,
    },
    /// The file's sha256 does not match the manifest's pin.
    #[error(
        "{}: sha256 is {actual}, but the manifest pins {expected}\n  help: the file changed since it was pinned; if the new build is intended, update the `sha256` of this bundle in the manifest",
        path.display()
    )]
    PinMismatch {
        /// The full path.
        path: PathBuf,
        /// The pinned digest.
        expected: String,
        /// The file's digest.
        actual: String,
    },
    /// The bundle failed (or panicked) while listing its components.
    #[error("{}: bundle `{bundle}` failed to list its components: {error}", path.display())]
    Components {
        /// The full path.
        path: PathBuf,
        /// The bundle's name.
        bundle: String,
        /// Its error.
        error: PluginError,
    },
    /// A component descriptor is inconsistent (a bug in the bundle).
    #[error("{}: bundle `{bundle}`, component `{component}`: {problem}\n  help: this is a bug in the bundle; report it to its authors", path.display())]
    BadDescriptor {
        /// The full path.
        path: PathBuf,
        /// The bundle's name.
        bundle: String,
        /// The component id.
        component: String,
        /// What is wrong.
        problem: String,
    },
    /// Two bundles provide one component id.
    #[error(
        "component id `{id}` is provided by two bundles: {} and {}\n  help: list only one of them in the manifest",
        first.display(),
        second.display()
    )]
    DuplicateComponent {
        /// The component id.
        id: String,
        /// The bundle that provided it first.
        first: PathBuf,
        /// The bundle that provided it again.
        second: PathBuf,
    },
    /// A controller or condition reads a display-only channel: the
    /// simulation's truth, which no real device publishes.
    #[error(
        "{}: {kind} `{component}` reads `{channel}`, a display-only channel (for recordings and live views; no real device publishes it), so it could only work in simulation\n  help: read what the real device publishes instead (docs/writing-plugins.md, \"The sensor channel contract\"), and rebuild the bundle",
        path.display()
    )]
    ReadsDisplayChannel {
        /// The full path of the bundle.
        path: PathBuf,
        /// The component id.
        component: String,
        /// `controller` or `condition`.
        kind: &'static str,
        /// The channel.
        channel: String,
    },
}

/// The details of [`LoadError::ApiMismatch`].
#[derive(Debug)]
pub struct ApiMismatch {
    /// The full path.
    pub path: PathBuf,
    /// The bundle's name.
    pub bundle: String,
    /// The bundle's version.
    pub bundle_version: String,
    /// The plugin-api release line it was built against.
    pub bundle_api: String,
    /// The rustc it was built with.
    pub rustc: String,
    /// This runtime's plugin-api release line.
    pub runtime_api: String,
}

fn list(paths: &[PathBuf]) -> String {
    if paths.is_empty() {
        return " (no folder)".to_owned();
    }
    paths.iter().map(|p| format!("\n    {}", p.display())).collect()
}

/// Every bundle failure of one load, reported together.
#[derive(Debug)]
pub struct LoadErrors(pub Vec<LoadError>);

impl fmt::Display for LoadErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for LoadErrors {}

/// Why a component could not be built from a loaded bundle.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// No loaded bundle provides the id.
    #[error("no loaded bundle provides a component `{id}`{}", suggestion.as_ref().map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default())]
    UnknownComponent {
        /// The id asked for.
        id: String,
        /// The closest known id.
        suggestion: Option<String>,
    },
    /// The component is of another kind than asked for.
    #[error("component `{id}` is a {actual}, not a {expected}")]
    WrongKind {
        /// The id.
        id: String,
        /// The kind asked for.
        expected: &'static str,
        /// Its kind.
        actual: &'static str,
    },
    /// Attributes do not match the schema.
    #[error("component `{id}`: {}", problems.join("; "))]
    Attributes {
        /// The id.
        id: String,
        /// Every problem found.
        problems: Vec<String>,
    },
    /// The runtime passed the wrong number of channel slots.
    #[error("component `{id}` reads {expected} sensor channels, but {given} were bound")]
    Channels {
        /// The id.
        id: String,
        /// How many it requires.
        expected: usize,
        /// How many were given.
        given: usize,
    },
    /// The bundle's constructor failed or panicked.
    #[error("component `{id}` (bundle `{bundle}`) could not be built: {error}")]
    Plugin {
        /// The id.
        id: String,
        /// The bundle it comes from.
        bundle: String,
        /// The bundle's error.
        error: PluginError,
    },
}

/// A component failed (or panicked) during a call. The run ends in a safe stop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("component `{component}` failed in `{during}`: {error}")]
pub struct ComponentFault {
    /// The component id.
    pub component: String,
    /// The call that failed (`step`, `check`, `enter`, …).
    pub during: &'static str,
    /// The component's error.
    pub error: PluginError,
}
