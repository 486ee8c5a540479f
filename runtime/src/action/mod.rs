//! Abstract actions: the paper's hardware-independent state machine (its
//! Table II made exact, see `actions/README.md`), parsed from XML with
//! quick-xml, validated completely, and exported as W3C SCXML.
//!
//! [`check_file`] reads an action file and returns every diagnostic at once
//! (errors and warnings, each with its span), and the [`AbstractMachine`]
//! when there is no error. Hostile input is refused before or while parsing:
//! files over a size limit, non-UTF-8 text, DOCTYPE declarations and entity
//! definitions, unknown entities, and deep nesting.
//!
//! ```
//! use eima_runtime::action::{ActionOptions, check_text};
//!
//! let xml = r#"<statemachine>
//!   <state name="approach" type="move"><movement>free</movement><hand_shape>open</hand_shape></state>
//!   <state name="done" type="success"/>
//!   <transition origin="approach" destination="done"><success/></transition>
//! </statemachine>"#;
//! let checked = check_text("inline.xml", xml.as_bytes(), &ActionOptions::default());
//! let machine = checked.machine.expect("valid");
//! assert_eq!(machine.states.len(), 2);
//! // No failure end state: valid, with a warning.
//! assert_eq!(checked.diagnostics.len(), 1);
//! ```

mod build;
mod model;
mod scxml;
mod xml;

use std::{fs, io::Read, path::Path};

pub use crate::diagnostic::{Diagnostic, Severity, Source, Span, Style};
pub use model::{
    AbstractMachine, FailureEnd, Frame, IMPLICIT_FAILURE, Movement, ObjectBelief, Obstacle, Pose, Property,
    PropertyUse, SEED_HAND_SHAPES, State, StateType, Trajectory, Transition, Waypoint, gets_implicit_from,
};
pub use scxml::to_scxml;

/// Limits for reading an action file.
#[derive(Debug, Clone, Copy)]
pub struct ActionOptions {
    /// Largest file read, bytes (default 16 MiB); larger files are refused
    /// before they are read.
    pub max_bytes: u64,
    /// Deepest element nesting accepted (default 32; a valid action needs 5).
    pub max_depth: usize,
}

impl Default for ActionOptions {
    fn default() -> Self {
        Self { max_bytes: 16 * 1024 * 1024, max_depth: 32 }
    }
}

/// An action file, checked.
#[derive(Debug, Clone)]
pub struct CheckedAction {
    /// The file's text, for rendering diagnostics.
    pub source: Source,
    /// The machine, if there is no error.
    pub machine: Option<AbstractMachine>,
    /// Every error and warning, in source order.
    pub diagnostics: Vec<Diagnostic>,
}

impl CheckedAction {
    /// Whether the action is valid (no error; warnings allowed).
    pub fn is_valid(&self) -> bool {
        self.machine.is_some()
    }

    /// The errors.
    pub fn errors(&self) -> impl Iterator<Item = &Diagnostic> {
        self.diagnostics.iter().filter(|d| d.severity == Severity::Error)
    }

    /// Every diagnostic rendered with its source snippet, without colours.
    pub fn render(&self) -> String {
        self.render_styled(Style::Plain)
    }

    /// Every diagnostic rendered with its source snippet, in `style`; a
    /// blank line between two.
    pub fn render_styled(&self, style: Style) -> String {
        self.diagnostics.iter().map(|d| d.render_styled(&self.source, style)).collect::<Vec<_>>().join("\n")
    }

    fn refused(source: Source, d: Diagnostic) -> Self {
        Self { source, machine: None, diagnostics: vec![d] }
    }
}

/// Why an action file could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum ActionError {
    /// The file cannot be opened or read.
    #[error("{}: cannot read the action: {source}", path.display())]
    Read {
        /// The path given.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Reads and checks the action file at `path`. The size limit is checked
/// before the file is read.
pub fn check_file(path: &Path, options: &ActionOptions) -> Result<CheckedAction, ActionError> {
    let read_err = |source| ActionError::Read { path: path.to_path_buf(), source };
    let file = fs::File::open(path).map_err(read_err)?;
    let len = file.metadata().map_err(read_err)?.len();
    let name = path.display().to_string();
    if len > options.max_bytes {
        return Ok(too_large(&name, len, options.max_bytes));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    // Read at most one byte past the limit, in case the file grows meanwhile.
    file.take(options.max_bytes.saturating_add(1)).read_to_end(&mut bytes).map_err(read_err)?;
    let mut checked = check_bytes(&name, bytes, options);
    checked.source = checked.source.with_path(path);
    Ok(checked)
}

fn too_large(name: &str, len: u64, max: u64) -> CheckedAction {
    CheckedAction::refused(
        Source::new(name, String::new()),
        Diagnostic::error(Span::at(0), format!("the file is {len} bytes, over the limit of {max} bytes"))
            .help("an action of 10,000 states is about 3 MB; raise the limit with --max-bytes if this one is meant"),
    )
}

/// Checks action XML given as bytes; `name` is used in messages.
pub fn check_text(name: &str, bytes: &[u8], options: &ActionOptions) -> CheckedAction {
    if bytes.len() as u64 > options.max_bytes {
        return too_large(name, bytes.len() as u64, options.max_bytes);
    }
    check_bytes(name, bytes.to_vec(), options)
}

/// Checks action XML, taking ownership of its bytes (no copy); `name` is
/// used in messages.
pub fn check_bytes(name: &str, mut bytes: Vec<u8>, options: &ActionOptions) -> CheckedAction {
    if bytes.len() as u64 > options.max_bytes {
        return too_large(name, bytes.len() as u64, options.max_bytes);
    }
    if bytes.starts_with(b"\xef\xbb\xbf") {
        bytes.drain(..3);
    }
    let text = match String::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let bytes = e.as_bytes();
            let e = e.utf8_error();
            let at = e.valid_up_to();
            // The bytes before the bad one are valid UTF-8 and come through the
            // lossy conversion unchanged, so `at` is the bad byte's offset there
            // too, and its byte column its distance from its line's start.
            let source = Source::new(name, String::from_utf8_lossy(bytes).into_owned());
            let (line, _) = source.line_col(at);
            let col = at - source.text()[..at].rfind('\n').map_or(0, |i| i + 1) + 1;
            return CheckedAction::refused(
                source,
                Diagnostic::error(
                    Span::at(at),
                    format!("the file is not UTF-8: invalid byte {:#04x} at line {line}, byte {col}", bytes[at]),
                )
                .help("action files are UTF-8; convert it (e.g. `iconv -t UTF-8`)"),
            );
        }
    };
    let source = Source::new(name, text);
    let mut builder = build::MachineBuilder::new(&source);
    let parsed = xml::parse(&source, xml::XmlLimits { max_depth: options.max_depth }, &mut builder);
    let (machine, diagnostics) = match parsed {
        Ok(root) => builder.finish(&root),
        Err(d) => (None, vec![d]),
    };
    CheckedAction { source, machine, diagnostics }
}
