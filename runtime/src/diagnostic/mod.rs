//! Diagnostics: what is wrong, where, and what to do, for every input the
//! runtime reads: actions (XML, [`Diagnostic`] at a byte [`Span`]),
//! manifests and scenarios (TOML, [`Issue`] at a TOML path), and embodied
//! machines (JSON).
//!
//! miette's graphical handler is the one renderer ([`Report::render`]). The
//! first line of every rendered diagnostic is `FILE:LINE:COL: message` (after
//! `error: ` or `warning: `), which editors and tests rely on; then the
//! source line with the span underlined, then the help. On a terminal it is
//! drawn in colour with box-drawing characters ([`Style::Terminal`]);
//! otherwise in plain ASCII ([`Style::Plain`]), so captured output is stable.

mod json;
mod render;
mod source;

use std::{fmt, path::Path};

pub use json::{json_pointer_span, render_json_issue};
pub use render::{Report, Style};
pub use source::{Source, Span};

/// How bad a diagnostic is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// The input is still usable.
    Warning,
    /// The input is refused.
    Error,
}

impl Severity {
    /// `"error"` or `"warning"`.
    pub fn name(self) -> &'static str {
        match self {
            Severity::Warning => "warning",
            Severity::Error => "error",
        }
    }
}

/// One problem found in an action file, at a byte span.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// What is wrong, in a sentence.
    pub message: String,
    /// Where (byte offsets into the file).
    pub span: Span,
    /// A short note under the caret.
    pub label: Option<String>,
    /// What to do, where we can tell (`did you mean …?`).
    pub help: Option<String>,
}

impl Diagnostic {
    /// An error at `span`.
    pub fn error(span: Span, message: impl Into<String>) -> Self {
        Self { severity: Severity::Error, message: message.into(), span, label: None, help: None }
    }

    /// A warning at `span`.
    pub fn warning(span: Span, message: impl Into<String>) -> Self {
        Self { severity: Severity::Warning, message: message.into(), span, label: None, help: None }
    }

    /// Adds a label under the caret.
    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }

    /// Adds a help line.
    pub fn help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }

    /// Adds a help line if there is one.
    pub fn maybe_help(mut self, help: Option<String>) -> Self {
        if help.is_some() {
            self.help = help;
        }
        self
    }

    /// Renders the diagnostic without colours: see [`Diagnostic::render_styled`].
    pub fn render(&self, source: &Source) -> String {
        self.render_styled(source, Style::Plain)
    }

    /// Renders the diagnostic: `severity: FILE:LINE:COL: message`, then the
    /// source line with the span underlined (and the label), then the help.
    pub fn render_styled(&self, source: &Source, style: Style) -> String {
        Report {
            severity: Some(self.severity),
            location: None,
            message: &self.message,
            source,
            span: Some(self.span),
            label: self.label.as_deref(),
            help: self.help.as_deref(),
        }
        .render(style)
    }
}

/// One problem in a TOML document (a platform manifest, a scenario),
/// located by TOML path and line:column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issue {
    /// The TOML path (`bundle[1].sha256`); empty for the document itself.
    pub toml_path: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column (characters).
    pub column: usize,
    /// The bytes the issue is about.
    pub span: Span,
    /// What is wrong and what to do.
    pub message: String,
}

impl Issue {
    /// An issue at `span` of `source`, about the entry at `toml_path`.
    pub fn new(source: &Source, toml_path: impl Into<String>, span: Span, message: impl Into<String>) -> Self {
        let (line, column) = source.line_col(span.start);
        Self { toml_path: toml_path.into(), line, column, span, message: message.into() }
    }

    /// `FILE:LINE:COL`, for the document at `file`.
    fn location(&self, file: &Path) -> String {
        format!("{}:{}:{}", file.display(), self.line, self.column)
    }

    /// `` `path`: message `` (the message alone for the document itself).
    fn located_message(&self) -> String {
        if self.toml_path.is_empty() { self.message.clone() } else { format!("`{}`: {}", self.toml_path, self.message) }
    }

    /// Renders the issue of the document at `file` (without a severity: the
    /// caller says `error: `): `FILE:LINE:COL: `path`: message`, then the TOML
    /// line with the entry underlined.
    pub fn render(&self, file: &Path, source: &Source, style: Style) -> String {
        let location = self.location(file);
        let message = self.located_message();
        Report {
            severity: None,
            location: Some(&location),
            message: &message,
            source,
            span: Some(self.span),
            label: None,
            help: None,
        }
        .render(style)
    }
}

/// Every issue of the document at `path`, one a line:
/// `FILE:LINE:COL: `path`: message` (the errors' `Display`).
pub struct IssueList<'a> {
    /// The document.
    pub path: &'a Path,
    /// Its issues.
    pub issues: &'a [Issue],
}

impl fmt::Display for IssueList<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, issue) in self.issues.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{}: {}", issue.location(self.path), issue.located_message())?;
        }
        Ok(())
    }
}
