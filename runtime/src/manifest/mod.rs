//! Platform manifests (TOML): which platform, which bundles.
//!
//! This is the `[[bundle]]` part of DESIGN.md's manifest, with the
//! `manifest_version` and `[platform]` header; the drivers, limits and the
//! mapping are added by the translation work. Unknown keys are errors, and
//! validation reports every issue at once with its TOML path and line.

use std::{
    fmt, fs,
    path::{Path, PathBuf},
};

use serde::Deserialize;
use toml::Spanned;

use crate::plugin::{BundleRequest, BundleSource, absolute};

/// The manifest format version this runtime reads.
pub const MANIFEST_VERSION: i64 = 1;

/// A platform manifest, validated.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// The manifest file (full path).
    pub file: PathBuf,
    /// The folder relative paths in it are resolved against.
    pub dir: PathBuf,
    /// The platform's name.
    pub platform: String,
    /// One sentence on the platform.
    pub description: String,
    /// The bundles it loads, in order.
    pub bundles: Vec<BundleRequest>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawManifest {
    manifest_version: Spanned<i64>,
    platform: RawPlatform,
    #[serde(default)]
    bundle: Vec<Spanned<RawBundle>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlatform {
    name: Spanned<String>,
    #[serde(default)]
    description: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBundle {
    name: Option<Spanned<String>>,
    path: Option<Spanned<String>>,
    sha256: Option<Spanned<String>>,
}

/// One problem in a manifest, located by TOML path and line:column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ManifestIssue {
    /// The TOML path (`bundle[1].sha256`); empty for the document itself.
    pub toml_path: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column (characters).
    pub column: usize,
    /// What is wrong and what to do.
    pub message: String,
}

/// Why a manifest could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file cannot be read.
    #[error("{}: cannot read the manifest: {source}", path.display())]
    Read {
        /// The full path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The manifest is invalid; every issue found is listed.
    #[error("{}", Issues { path, issues })]
    Invalid {
        /// The full path.
        path: PathBuf,
        /// Every issue.
        issues: Vec<ManifestIssue>,
    },
}

struct Issues<'a> {
    path: &'a Path,
    issues: &'a [ManifestIssue],
}

impl fmt::Display for Issues<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, issue) in self.issues.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{}:{}:{}: ", self.path.display(), issue.line, issue.column)?;
            if !issue.toml_path.is_empty() {
                write!(f, "`{}`: ", issue.toml_path)?;
            }
            f.write_str(&issue.message)?;
        }
        Ok(())
    }
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..text.floor_char_boundary(offset)];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

impl Manifest {
    /// Reads and validates the manifest at `path`.
    pub fn from_path(path: &Path) -> Result<Manifest, ManifestError> {
        let file = absolute(path);
        let text = fs::read_to_string(&file).map_err(|source| ManifestError::Read { path: file.clone(), source })?;
        Self::from_str(&text, &file)
    }

    /// Validates manifest `text` read from `file`.
    pub fn from_str(text: &str, file: &Path) -> Result<Manifest, ManifestError> {
        let file = absolute(file);
        let invalid = |issues| ManifestError::Invalid { path: file.clone(), issues };
        let at = |toml_path: &str, span: Option<std::ops::Range<usize>>, message: String| {
            let (line, column) = line_col(text, span.map_or(0, |s| s.start));
            ManifestIssue { toml_path: toml_path.to_owned(), line, column, message }
        };
        let deserializer = toml::Deserializer::parse(text)
            .map_err(|e| invalid(vec![at("", e.span(), format!("not valid TOML: {}", e.message()))]))?;
        let raw: RawManifest = serde_path_to_error::deserialize(deserializer).map_err(|e| {
            let toml_path = e.path().to_string();
            let inner = e.into_inner();
            let toml_path = if toml_path == "." { String::new() } else { toml_path };
            invalid(vec![at(&toml_path, inner.span(), inner.message().to_owned())])
        })?;

        let mut issues = Vec::new();
        if *raw.manifest_version.get_ref() != MANIFEST_VERSION {
            issues.push(at(
                "manifest_version",
                Some(raw.manifest_version.span()),
                format!(
                    "manifest_version {} is not one this runtime reads (it reads {MANIFEST_VERSION})",
                    raw.manifest_version.get_ref()
                ),
            ));
        }
        if raw.platform.name.get_ref().trim().is_empty() {
            issues.push(at("platform.name", Some(raw.platform.name.span()), "the platform needs a name".to_owned()));
        }
        let mut bundles = Vec::new();
        for (i, entry) in raw.bundle.iter().enumerate() {
            let b = entry.get_ref();
            let here = format!("bundle[{i}]");
            let source = match (&b.name, &b.path) {
                (Some(name), None) => {
                    let n = name.get_ref();
                    if n.is_empty() || n.contains(['/', '\\']) {
                        issues.push(at(
                            &format!("{here}.name"),
                            Some(name.span()),
                            format!("`{n}` is not a bundle name (a library name such as `eima_common`); use `path = …` for a file"),
                        ));
                        continue;
                    }
                    BundleSource::Name(n.clone())
                }
                (None, Some(path)) => BundleSource::Path(PathBuf::from(path.get_ref())),
                (Some(_), Some(path)) => {
                    issues.push(at(
                        &format!("{here}.path"),
                        Some(path.span()),
                        "give either `name` or `path`, not both".to_owned(),
                    ));
                    continue;
                }
                (None, None) => {
                    issues.push(at(
                        &here,
                        Some(entry.span()),
                        "a bundle needs `name = \"…\"` (searched for) or `path = \"…\"` (relative to this manifest)"
                            .to_owned(),
                    ));
                    continue;
                }
            };
            let sha256 = match &b.sha256 {
                None => None,
                Some(pin) => {
                    let p = pin.get_ref();
                    if p.len() != 64 || !p.chars().all(|c| c.is_ascii_hexdigit()) {
                        issues.push(at(
                            &format!("{here}.sha256"),
                            Some(pin.span()),
                            "a sha256 pin is 64 hexadecimal digits (as `sha256sum` prints them)".to_owned(),
                        ));
                        continue;
                    }
                    Some(p.to_ascii_lowercase())
                }
            };
            bundles.push(BundleRequest { source, sha256 });
        }
        if raw.bundle.is_empty() {
            issues.push(at("bundle", None, "the manifest names no `[[bundle]]`".to_owned()));
        }
        if !issues.is_empty() {
            return Err(invalid(issues));
        }
        let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(Manifest {
            file,
            dir,
            platform: raw.platform.name.into_inner(),
            description: raw.platform.description,
            bundles,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Manifest, Vec<ManifestIssue>> {
        Manifest::from_str(text, Path::new("/m/p.toml")).map_err(|e| match e {
            ManifestError::Invalid { issues, .. } => issues,
            ManifestError::Read { .. } => unreachable!(),
        })
    }

    #[test]
    fn a_good_manifest_parses() {
        let m = parse(
            "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"eima_common\"\n[[bundle]]\npath = \"../lib/y.so\"\n",
        )
        .unwrap();
        assert_eq!(m.platform, "x");
        assert_eq!(m.bundles.len(), 2);
        assert_eq!(m.dir, PathBuf::from("/m"));
    }

    #[test]
    fn an_unknown_key_names_its_path_and_line() {
        let issues = parse(
            "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\n[[bundle]]\nname = \"b\"\nsha = \"00\"\n",
        )
        .unwrap_err();
        assert_eq!(issues.len(), 1);
        assert_eq!(issues[0].line, 8, "{issues:?}");
        assert!(issues[0].toml_path.starts_with("bundle[1]"), "{issues:?}");
        assert!(issues[0].message.contains("unknown field `sha`"), "{issues:?}");
    }

    #[test]
    fn every_bundle_problem_is_reported() {
        let issues = parse(
            "manifest_version = 2\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\npath = \"b\"\n[[bundle]]\nsha256 = \"zz\"\n[[bundle]]\nname = \"c\"\nsha256 = \"abc\"\n",
        )
        .unwrap_err();
        let paths: Vec<_> = issues.iter().map(|i| (i.toml_path.as_str(), i.line)).collect();
        assert_eq!(
            paths,
            vec![("manifest_version", 1), ("bundle[0].path", 6), ("bundle[1]", 7), ("bundle[2].sha256", 11)]
        );
    }

    #[test]
    fn line_col_counts_characters() {
        assert_eq!(line_col("ab\ncdé\nf", 7), (2, 4));
        assert_eq!(line_col("x", 0), (1, 1));
    }
}
