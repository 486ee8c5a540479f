//! Opening one bundle: file checks, the sha256 pin, the info-symbol probe,
//! then abi_stable's version and layout check. Libraries are never unloaded.

use std::{
    fs,
    io::{Read, Seek, SeekFrom},
    path::{Path, PathBuf},
};

#[cfg(unix)]
fn fd_of(file: &fs::File) -> i32 {
    std::os::fd::AsRawFd::as_raw_fd(file)
}

#[cfg(not(unix))]
fn fd_of(_file: &fs::File) -> i32 {
    -1
}

use eima_plugin_api::{
    ApiVersion, BUNDLE_INFO_MAGIC, BUNDLE_INFO_SYMBOL, BundleInfoFn, BundleRootRef, ComponentDescriptor,
    abi_stable::library::{RootModule, lib_header_from_path},
    info_str,
};
use sha2::{Digest, Sha256};

use super::{FoundIn, LoadError, error::ApiMismatch};

/// A bundle loaded into this process (for good: it is never unloaded, since
/// thread-local destructors make `dlclose` unsound).
pub struct LoadedBundle {
    /// The bundle's name (its library name).
    pub name: String,
    /// The bundle's own version.
    pub version: String,
    /// The plugin-api version it was built against.
    pub api_version: ApiVersion,
    /// The rustc it was built with.
    pub rustc: String,
    /// Its file.
    pub path: PathBuf,
    /// How the file was found.
    pub found_in: FoundIn,
    /// Its one-line description, if its plugin-api has it (0.1.1 on) and it gave one.
    pub description: Option<String>,
    /// Its components, as it describes them.
    pub components: Vec<ComponentDescriptor>,
    /// The bundle's allocation counter, if it exports one.
    pub allocations: Option<eima_plugin_api::BundleAllocationsFn>,
    pub(crate) root: BundleRootRef,
}

impl std::fmt::Debug for LoadedBundle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedBundle")
            .field("name", &self.name)
            .field("version", &self.version)
            .field("api_version", &self.api_version)
            .field("path", &self.path)
            .field("found_in", &self.found_in)
            .field("components", &self.components.len())
            .finish_non_exhaustive()
    }
}

/// The sha256 of a file, lower-case hex.
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    sha256_of(&mut fs::File::open(path)?)
}

/// The sha256 of what is left to read of `file`, lower-case hex.
fn sha256_of(file: &mut fs::File) -> std::io::Result<String> {
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hasher.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// What the first bytes of a file say it is, if not a shared library of this
/// platform; `None` if it may be one.
fn sniff(head: &[u8]) -> Option<String> {
    const ELF: &[u8] = b"\x7fELF";
    const MACHO: [[u8; 4]; 4] =
        [[0xfe, 0xed, 0xfa, 0xce], [0xfe, 0xed, 0xfa, 0xcf], [0xce, 0xfa, 0xed, 0xfe], [0xcf, 0xfa, 0xed, 0xfe]];
    let native = if cfg!(target_os = "windows") {
        head.starts_with(b"MZ")
    } else if cfg!(target_vendor = "apple") {
        MACHO.iter().any(|m| head.starts_with(m))
    } else {
        head.starts_with(ELF)
    };
    if native {
        return None;
    }
    let text = std::str::from_utf8(head).map(|s| s.chars().all(|c| !c.is_control() || c.is_ascii_whitespace()));
    Some(if matches!(text, Ok(true)) {
        "it is a text file".to_owned()
    } else {
        format!(
            "it does not start with {} header",
            if cfg!(target_os = "windows") {
                "a PE"
            } else if cfg!(target_vendor = "apple") {
                "a Mach-O"
            } else {
                "an ELF"
            }
        )
    })
}

/// Whether an ELF file has a program interpreter (is a program, not only a library).
fn elf_is_program(path: &Path) -> bool {
    let Ok(bytes) = fs::read(path) else {
        return false;
    };
    // 64-bit little-endian ELF only; otherwise we do not guess.
    if bytes.len() < 64 || bytes[4] != 2 || bytes[5] != 1 {
        return false;
    }
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
    let e_type = u16_at(16);
    if e_type == 2 {
        return true; // ET_EXEC
    }
    let phoff = u64::from_le_bytes(bytes[32..40].try_into().unwrap_or_default()) as usize;
    let (phentsize, phnum) = (u16_at(54), u16_at(56));
    (0..phnum).any(|i| {
        let o = phoff + i * phentsize;
        bytes.get(o..o + 4).is_some_and(|t| u32::from_le_bytes([t[0], t[1], t[2], t[3]]) == 3) // PT_INTERP
    })
}

/// Loads the bundle at `path` (already located), checking in order: the file,
/// the sha256 pin, the file type, the info symbol and its plugin-api version,
/// then abi_stable's root-module version and layout.
pub fn load_bundle(path: &Path, found_in: FoundIn, sha256: Option<&str>) -> Result<LoadedBundle, LoadError> {
    let path = path.to_path_buf();
    let meta = match fs::metadata(&path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(LoadError::MissingFile { path }),
        Err(source) => return Err(LoadError::Unreadable { path, source }),
    };
    if !meta.is_file() {
        return Err(LoadError::NotSharedLibrary { path, what: "it is a folder, not a file".to_owned() });
    }
    let unreadable = |source| LoadError::Unreadable { path: path.clone(), source };
    let mut file = fs::File::open(&path).map_err(unreadable)?;
    if let Some(expected) = sha256 {
        let actual = sha256_of(&mut file).map_err(unreadable)?;
        if !actual.eq_ignore_ascii_case(expected) {
            return Err(LoadError::PinMismatch { path, expected: expected.to_ascii_lowercase(), actual });
        }
        file.seek(SeekFrom::Start(0)).map_err(unreadable)?;
    }
    if meta.len() == 0 {
        return Err(LoadError::EmptyFile { path });
    }
    let mut head = [0u8; 512];
    let n = file.read(&mut head).map_err(unreadable)?;
    if let Some(what) = sniff(&head[..n]) {
        return Err(LoadError::NotSharedLibrary { path, what });
    }
    // A pinned bundle is loaded from the very file that was hashed (the open
    // descriptor, which stays open for good), so a file swapped in at the
    // path after the check is never loaded. Elsewhere than on Linux the path
    // is opened again.
    let load_path = if sha256.is_some() && cfg!(target_os = "linux") {
        let proc = PathBuf::from(format!("/proc/self/fd/{}", fd_of(&file)));
        std::mem::forget(file);
        proc
    } else {
        path.clone()
    };

    // SAFETY: opening a library runs its initialisers. The manifest names the
    // bundles it trusts, as any plugin host must; the file has passed the
    // checks above. The library is never closed (it is leaked below).
    let library = match unsafe { libloading::Library::new(&load_path) } {
        Ok(l) => l,
        Err(e) => {
            let reason = e.to_string();
            if elf_is_program(&path) {
                return Err(LoadError::NotSharedLibrary {
                    path,
                    what: format!("it is an executable program ({reason})"),
                });
            }
            return Err(LoadError::OpenFailed { path, reason });
        }
    };

    let info_fn = {
        // SAFETY: the symbol, if present, is the bundle's info function of
        // type `BundleInfoFn` (the one symbol name eima bundles export it under).
        let symbol = unsafe { library.get::<BundleInfoFn>(BUNDLE_INFO_SYMBOL.as_bytes()) };
        match symbol {
            Ok(s) => *s,
            Err(_) => {
                std::mem::forget(library);
                return Err(LoadError::NotABundle { path });
            }
        }
    };
    // SAFETY: the symbol, if present, is the bundle's allocation counter of
    // type `BundleAllocationsFn`, exported by `export_bundle!`.
    let allocations = unsafe {
        library.get::<eima_plugin_api::BundleAllocationsFn>(eima_plugin_api::BUNDLE_ALLOCATIONS_SYMBOL.as_bytes())
    }
    .ok()
    .map(|s| *s);
    // Never unloaded: the function pointers stay valid for the process.
    std::mem::forget(library);

    let info_ptr = info_fn();
    if info_ptr.is_null() {
        return Err(LoadError::BadInfo { path, reason: "it returned a null pointer".to_owned() });
    }
    // SAFETY: a non-null pointer from the info function points at data of
    // the bundle; only its first eight bytes are read before the magic number
    // says it is an eima `BundleInfo` (unaligned, in case it is not).
    let magic = unsafe { std::ptr::read_unaligned(info_ptr.cast::<u64>()) };
    if magic != BUNDLE_INFO_MAGIC {
        return Err(LoadError::BadInfo { path, reason: format!("bad magic number {magic:#018x}") });
    }
    // SAFETY: the magic number says this is a `'static` `BundleInfo`.
    let info = unsafe { &*info_ptr };
    if info.info_version < 1 {
        return Err(LoadError::BadInfo { path, reason: format!("unknown info layout version {}", info.info_version) });
    }
    // SAFETY: the info struct's strings are nul-terminated `'static` strings
    // in the bundle, which is never unloaded.
    let text = |p| unsafe { info_str(p) }.unwrap_or("?").to_owned();
    let name = text(info.bundle_name);
    let version = text(info.bundle_version);
    let rustc = text(info.rustc_version);
    let api_version = ApiVersion { major: info.api_major, minor: info.api_minor, patch: info.api_patch };
    let runtime = ApiVersion::CURRENT;
    // `panic_unwind` exists from info version 2 on; an older bundle is
    // refused below by its plugin-api version or abi_stable's layout check.
    if info.info_version >= 2 && info.panic_unwind != 1 && api_version.same_line(&runtime) {
        return Err(LoadError::PanicAbort { path, bundle: name });
    }
    if !api_version.same_line(&runtime) {
        return Err(LoadError::ApiMismatch(Box::new(ApiMismatch {
            path,
            bundle: name,
            bundle_version: version,
            bundle_api: api_version.to_string(),
            rustc,
            runtime_api: runtime.line(),
        })));
    }

    if !api_version.loads_in(&runtime) {
        return Err(LoadError::BundleNewer(Box::new(ApiMismatch {
            path,
            bundle: name,
            bundle_version: version,
            bundle_api: api_version.to_string(),
            rustc,
            runtime_api: runtime.to_string(),
        })));
    }

    let root = init_root(&load_path).map_err(|e| LoadError::Layout {
        path: path.clone(),
        bundle: name.clone(),
        detail: abridge(&e),
    })?;
    debug_assert_eq!(BundleRootRef::NAME, "eima bundle");

    let components = match (root.components())() {
        eima_plugin_api::abi_stable::std_types::RResult::ROk(list) => list.into_vec(),
        eima_plugin_api::abi_stable::std_types::RResult::RErr(error) => {
            return Err(LoadError::Components { path, bundle: name, error });
        }
    };
    // Absent from bundles built against plugin-api 0.1.0.
    let description = Some((root.description())().as_str().to_owned()).filter(|d| !d.is_empty());
    let bundle =
        LoadedBundle { name, version, api_version, rustc, path, found_in, description, components, allocations, root };
    check_descriptors(&bundle)?;
    Ok(bundle)
}

/// Initialises a bundle's root module, checking its layout the way the
/// compatibility policy needs (docs/writing-plugins.md).
///
/// abi_stable's own `init_root_module` takes the runtime's layout as the
/// interface and the bundle's as the implementation, so a bundle built
/// against an older plugin-api of the line — whose root module lacks the
/// fields appended since — is refused ("too many fields"). Here the check is
/// the other way round: the bundle's layout is the interface, and this
/// runtime's must be a compatible extension of it (the same types, field for
/// field, plus prefix fields appended after the last one the bundle has).
/// Every other type reachable from the root must still match exactly. A
/// field the bundle does not have is then read as absent, since every
/// appended field is `missing_field(option)`. abi_stable's version check
/// runs as before.
fn init_root(load_path: &Path) -> Result<BundleRootRef, String> {
    use eima_plugin_api::abi_stable::{StableAbi, abi_stability::abi_checking::check_layout_compatibility};

    let header = lib_header_from_path(load_path).map_err(|e| e.to_string())?;
    let bundle_layout = header
        .layout()
        .ok_or_else(|| "its root module carries no layout to check (built without abi_stable's checks)".to_owned())?;
    check_layout_compatibility(bundle_layout, <BundleRootRef as StableAbi>::LAYOUT).map_err(|e| e.to_string())?;
    // SAFETY: the layout check above established that the bundle's root
    // module is a prefix of this runtime's `BundleRootRef`: every type
    // reachable from it matches, and the prefix fields the bundle lacks are
    // read through accessors that check the bundle's own field count.
    unsafe { header.init_root_module_with_unchecked_layout::<BundleRootRef>() }.map_err(|e| e.to_string())
}

/// abi_stable's layout reports run to hundreds of lines. Keep its `Error:`
/// lines with what was expected and found; fall back to the report's head.
/// The whole report goes to the debug log (`eima -vv`).
fn abridge(report: &str) -> String {
    tracing::debug!("abi_stable's report:\n{report}");
    let lines: Vec<&str> = report.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    let mut errors = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let Some(what) = line.strip_prefix("Error:") else {
            continue;
        };
        let mut text = what.trim().to_owned();
        let mut j = i + 1;
        while let (Some(&label @ ("Expected:" | "Found:")), Some(value)) = (lines.get(j), lines.get(j + 1)) {
            text += &format!("; {} {value}", label.to_lowercase());
            j += 2;
        }
        errors.push(text);
    }
    if errors.is_empty() {
        const HEAD: usize = 12;
        let mut head = lines[..lines.len().min(HEAD)].join("\n    ");
        if lines.len() > HEAD {
            head += &format!("\n    … ({} more lines; `eima -vv` shows them)", lines.len() - HEAD);
        }
        return head;
    }
    errors.join("\n  ")
}

/// Checks what the bundle says of its own components, so a buggy descriptor
/// is caught at load time rather than as a confusing translation error.
fn check_descriptors(bundle: &LoadedBundle) -> Result<(), LoadError> {
    let bad = |component: &str, problem: String| LoadError::BadDescriptor {
        path: bundle.path.clone(),
        bundle: bundle.name.clone(),
        component: component.to_owned(),
        problem,
    };
    let mut seen = std::collections::HashSet::new();
    for d in &bundle.components {
        let id = d.id.as_str();
        if id.is_empty() || id.chars().any(|c| c.is_whitespace()) {
            return Err(bad(id, "the id is empty or contains white space".to_owned()));
        }
        if !seen.insert(id) {
            return Err(bad(id, "the bundle lists this id twice".to_owned()));
        }
        if d.kind == eima_plugin_api::ComponentKind::Controller && d.actuators.len() != 1 {
            return Err(bad(
                id,
                format!("a controller claims exactly one actuator, this one claims {}", d.actuators.len()),
            ));
        }
        let mut names = std::collections::HashSet::new();
        for a in d.attributes.iter() {
            if !names.insert(a.name.as_str()) {
                return Err(bad(id, format!("attribute `{}` is declared twice", a.name)));
            }
            if let eima_plugin_api::abi_stable::std_types::ROption::RSome(r) = a.range
                && !matches!(r.min.partial_cmp(&r.max), Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal))
            {
                return Err(bad(id, format!("attribute `{}` has an empty range", a.name)));
            }
            if let eima_plugin_api::abi_stable::std_types::ROption::RSome(v) = &a.default
                && let Err(e) = a.check(v)
            {
                return Err(bad(id, format!("the default of attribute `{}` is invalid: {e}", a.name)));
            }
        }
        for c in d.provides.iter() {
            if !(c.period_s > 0.0 && c.period_s.is_finite()) || c.len == 0 {
                return Err(bad(id, format!("channel `{}` needs a positive period and length", c.name)));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sniff_tells_text_and_binary_from_elf() {
        assert_eq!(sniff(b"hello\nworld\n").as_deref(), Some("it is a text file"));
        assert!(sniff(&[0x00, 0xff, 0x13, 0x37]).unwrap().contains("header"));
        if cfg!(target_os = "linux") {
            assert_eq!(sniff(b"\x7fELF\x02\x01"), None);
        }
    }
}
