//! Finding a bundle's file: by name on the search path, or by path relative to
//! the manifest.

use std::{
    env,
    ffi::OsString,
    fmt,
    path::{Path, PathBuf},
};

/// Where a manifest says a bundle is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BundleSource {
    /// A bundle name (`eima_common`), searched for as its library file
    /// (`libeima_common.so`) on the search path.
    Name(String),
    /// A file, relative to the manifest's folder unless absolute.
    Path(PathBuf),
}

/// One bundle a manifest asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BundleRequest {
    /// Where it is.
    pub source: BundleSource,
    /// The lower-case hex sha256 the file must have, checked before it is opened.
    pub sha256: Option<String>,
}

/// How a bundle's file was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FoundIn {
    /// A folder of `$EIMA_PLUGIN_PATH`.
    PluginPath,
    /// The manifest's folder.
    ManifestDir,
    /// The folder of the `eima` executable.
    ExeDir,
    /// The `deps/` folder beside the `eima` executable (where `cargo test`
    /// leaves bundles that are dev-dependencies).
    ExeDeps,
    /// The manifest gave its path.
    ManifestPath,
}

impl FoundIn {
    /// A short machine-readable name.
    pub fn key(self) -> &'static str {
        match self {
            FoundIn::PluginPath => "EIMA_PLUGIN_PATH",
            FoundIn::ManifestDir => "manifest folder",
            FoundIn::ExeDir => "executable folder",
            FoundIn::ExeDeps => "executable deps folder",
            FoundIn::ManifestPath => "manifest path",
        }
    }
}

impl fmt::Display for FoundIn {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// The folders a bundle name is searched in, in order.
#[derive(Debug, Clone, Default)]
pub struct SearchPath {
    /// Each folder and why it is searched.
    pub folders: Vec<(PathBuf, FoundIn)>,
    /// The folder relative `path = …` entries are resolved against.
    pub manifest_dir: PathBuf,
}

impl SearchPath {
    /// The search path of DESIGN.md: `$EIMA_PLUGIN_PATH` (colon-separated),
    /// the manifest's folder, the executable's folder and its `deps/`.
    pub fn new(manifest_dir: &Path) -> Self {
        Self::with(env::var_os("EIMA_PLUGIN_PATH"), manifest_dir, env::current_exe().ok())
    }

    /// The same, from explicit inputs (for tests and embedding).
    pub fn with(plugin_path: Option<OsString>, manifest_dir: &Path, exe: Option<PathBuf>) -> Self {
        let mut folders = Vec::new();
        if let Some(p) = plugin_path {
            folders.extend(
                env::split_paths(&p).filter(|d| !d.as_os_str().is_empty()).map(|d| (absolute(&d), FoundIn::PluginPath)),
            );
        }
        let manifest_dir = absolute(manifest_dir);
        folders.push((manifest_dir.clone(), FoundIn::ManifestDir));
        if let Some(dir) = exe.as_deref().and_then(Path::parent) {
            let dir = absolute(dir);
            folders.push((dir.join("deps"), FoundIn::ExeDeps));
            folders.insert(folders.len() - 1, (dir, FoundIn::ExeDir));
        }
        Self { folders, manifest_dir }
    }

    /// The library file name of a bundle name on this platform
    /// (`libeima_common.so`).
    pub fn file_name(name: &str) -> String {
        format!("{}{name}{}", env::consts::DLL_PREFIX, env::consts::DLL_SUFFIX)
    }

    /// Finds a bundle. `Ok` with the full path and how it was found; `Err`
    /// with the file name looked for and every folder searched.
    pub fn locate(&self, source: &BundleSource) -> Result<(PathBuf, FoundIn), (String, Vec<PathBuf>)> {
        match source {
            BundleSource::Path(p) => Ok((absolute(&self.manifest_dir.join(p)), FoundIn::ManifestPath)),
            BundleSource::Name(name) => {
                let file = Self::file_name(name);
                let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
                for (i, (dir, why)) in self.folders.iter().enumerate() {
                    let candidate = dir.join(&file);
                    if !candidate.is_file() {
                        continue;
                    }
                    // `cargo build` leaves a bundle beside the executable,
                    // `cargo test` rebuilds only the one in `deps/`: of the
                    // two, take the newer, so a stale build never shadows a
                    // fresh one.
                    if *why == FoundIn::ExeDir
                        && let Some((deps, FoundIn::ExeDeps)) = self.folders.get(i + 1)
                    {
                        let in_deps = deps.join(&file);
                        if in_deps.is_file() && modified(&in_deps) > modified(&candidate) {
                            return Ok((in_deps, FoundIn::ExeDeps));
                        }
                    }
                    return Ok((candidate, *why));
                }
                Err((file, self.folders.iter().map(|(d, _)| d.clone()).collect()))
            }
        }
    }
}

/// `p` made absolute against the current folder, without resolving links
/// (a missing file still gets its full path in messages).
pub fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn search_order_is_plugin_path_manifest_exe_deps() {
        let sp = SearchPath::with(
            Some(OsString::from("/opt/a:/opt/b")),
            Path::new("/m"),
            Some(PathBuf::from("/t/debug/eima")),
        );
        let got: Vec<_> = sp.folders.iter().map(|(p, w)| (p.to_str().unwrap(), *w)).collect();
        assert_eq!(
            got,
            vec![
                ("/opt/a", FoundIn::PluginPath),
                ("/opt/b", FoundIn::PluginPath),
                ("/m", FoundIn::ManifestDir),
                ("/t/debug", FoundIn::ExeDir),
                ("/t/debug/deps", FoundIn::ExeDeps),
            ]
        );
    }

    #[test]
    fn paths_are_relative_to_the_manifest() {
        let sp = SearchPath::with(None, Path::new("/m/manifests"), None);
        let (p, why) = sp.locate(&BundleSource::Path("../lib/x.so".into())).unwrap();
        assert_eq!(p, PathBuf::from("/m/manifests/../lib/x.so"));
        assert_eq!(why, FoundIn::ManifestPath);
    }

    /// A stale `cargo build` copy beside the executable must not shadow the
    /// fresh one `cargo test` put in `deps/`, nor the other way round.
    #[test]
    fn the_newer_of_the_executable_folder_and_deps_wins() {
        let dir = tempfile_dir();
        let exe_dir = dir.join("debug");
        let deps = exe_dir.join("deps");
        std::fs::create_dir_all(&deps).unwrap();
        let file = SearchPath::file_name("b");
        let sp = SearchPath::with(None, &dir.join("manifests"), Some(exe_dir.join("eima")));
        std::fs::write(exe_dir.join(&file), "old").unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        std::fs::write(deps.join(&file), "new").unwrap();
        assert_eq!(sp.locate(&BundleSource::Name("b".into())).unwrap(), (deps.join(&file), FoundIn::ExeDeps));
        std::thread::sleep(std::time::Duration::from_millis(20));
        std::fs::write(exe_dir.join(&file), "newest").unwrap();
        assert_eq!(sp.locate(&BundleSource::Name("b".into())).unwrap(), (exe_dir.join(&file), FoundIn::ExeDir));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn tempfile_dir() -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("eima-search-{}-{:?}", std::process::id(), std::thread::current().id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_missing_name_lists_every_folder() {
        let sp = SearchPath::with(None, Path::new("/nonexistent/m"), Some(PathBuf::from("/nonexistent/e/eima")));
        let (file, searched) = sp.locate(&BundleSource::Name("nope".into())).unwrap_err();
        assert_eq!(file, SearchPath::file_name("nope"));
        assert_eq!(searched.len(), 3);
    }
}
