//! The bundle info symbol: a plain `extern "C"` function the runtime reads with
//! `dlsym` before abi_stable's own checks, so an incompatible bundle is refused
//! with a sentence a person can act on rather than a layout dump.

use std::ffi::{CStr, c_char};

/// The name of the info symbol every bundle exports.
pub const BUNDLE_INFO_SYMBOL: &str = "eima_bundle_info";

/// The first field of every [`BundleInfo`]: `"eimabndl"` in ASCII.
pub const BUNDLE_INFO_MAGIC: u64 = u64::from_be_bytes(*b"eimabndl");

/// The layout version of [`BundleInfo`] itself. Fields are only ever
/// appended, and each addition bumps it, so a loader reads only the fields
/// the bundle has: version 2 added `panic_unwind`.
pub const BUNDLE_INFO_VERSION: u32 = 2;

const fn parse_u32(s: &str) -> u32 {
    let b = s.as_bytes();
    let mut i = 0;
    let mut v = 0u32;
    while i < b.len() {
        v = v * 10 + (b[i] - b'0') as u32;
        i += 1;
    }
    v
}

/// The plugin-api version this crate is: major.
pub const API_VERSION_MAJOR: u32 = parse_u32(env!("CARGO_PKG_VERSION_MAJOR"));
/// The plugin-api version this crate is: minor.
pub const API_VERSION_MINOR: u32 = parse_u32(env!("CARGO_PKG_VERSION_MINOR"));
/// The plugin-api version this crate is: patch.
pub const API_VERSION_PATCH: u32 = parse_u32(env!("CARGO_PKG_VERSION_PATCH"));
/// The plugin-api version this crate is, as text.
pub const API_VERSION: &str = env!("CARGO_PKG_VERSION");
/// The rustc this crate (and so every bundle built with it) was compiled by.
pub const RUSTC_VERSION: &str = env!("EIMA_RUSTC_VERSION");
/// [`RUSTC_VERSION`], nul-terminated.
pub const RUSTC_VERSION_NUL: &str = concat!(env!("EIMA_RUSTC_VERSION"), "\0");

/// What a bundle says about itself, readable by any C-ABI loader.
///
/// Every pointer points at a nul-terminated `'static` string in the bundle.
#[repr(C)]
#[derive(Debug)]
pub struct BundleInfo {
    /// Always [`BUNDLE_INFO_MAGIC`].
    pub magic: u64,
    /// Always [`BUNDLE_INFO_VERSION`] for this layout.
    pub info_version: u32,
    /// The plugin-api major version the bundle was built against.
    pub api_major: u32,
    /// The plugin-api minor version the bundle was built against.
    pub api_minor: u32,
    /// The plugin-api patch version the bundle was built against.
    pub api_patch: u32,
    /// The bundle's name (its library name, `eima_common`).
    pub bundle_name: *const c_char,
    /// The bundle's own version.
    pub bundle_version: *const c_char,
    /// The rustc the bundle was built with.
    pub rustc_version: *const c_char,
    /// 1 if the bundle was built with `panic = "unwind"` (so its panics can be
    /// caught and contained), 0 if with `panic = "abort"`. Since info version 2.
    pub panic_unwind: u32,
}

// SAFETY: the pointers point at immutable `'static` string literals.
unsafe impl Sync for BundleInfo {}

/// The signature of the info symbol.
pub type BundleInfoFn = extern "C" fn() -> *const BundleInfo;

/// A plugin-api version, as the runtime and a bundle report it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct ApiVersion {
    /// Major.
    pub major: u32,
    /// Minor.
    pub minor: u32,
    /// Patch.
    pub patch: u32,
}

impl ApiVersion {
    /// The version of this plugin-api crate.
    pub const CURRENT: ApiVersion =
        ApiVersion { major: API_VERSION_MAJOR, minor: API_VERSION_MINOR, patch: API_VERSION_PATCH };

    /// The release line within which versions are ABI-compatible, as text:
    /// `0.y` for 0.y.z (cargo's rule: y acts as the major version), `x` for
    /// x.y.z with x ≥ 1.
    #[must_use]
    pub fn line(&self) -> String {
        if self.major == 0 { format!("0.{}", self.minor) } else { format!("{}", self.major) }
    }

    /// Whether a bundle built against `self` belongs to the same release line
    /// as a runtime built against `runtime`.
    #[must_use]
    pub fn same_line(&self, runtime: &ApiVersion) -> bool {
        if self.major == 0 || runtime.major == 0 {
            self.major == runtime.major && self.minor == runtime.minor
        } else {
            self.major == runtime.major
        }
    }
}

impl ApiVersion {
    /// Whether a bundle built against `self` loads in a runtime built
    /// against `runtime` (the compatibility policy): the same release line,
    /// and not newer than the runtime — a runtime reads every root-module
    /// field an older bundle of its line has, and treats the ones appended
    /// since as absent; it cannot know what a newer bundle added.
    #[must_use]
    pub fn loads_in(&self, runtime: &ApiVersion) -> bool {
        self.same_line(runtime) && self <= runtime
    }
}

impl std::fmt::Display for ApiVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}.{}", self.major, self.minor, self.patch)
    }
}

/// Reads one of the info struct's strings.
///
/// # Safety
/// `p` must be null or point at a nul-terminated string that outlives `'a`.
#[must_use]
pub unsafe fn info_str<'a>(p: *const c_char) -> Option<&'a str> {
    if p.is_null() {
        return None;
    }
    // SAFETY: the caller guarantees `p` is a valid nul-terminated string.
    unsafe { CStr::from_ptr(p) }.to_str().ok()
}
