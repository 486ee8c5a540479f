//! Diagnostics: a severity, a message, where, and what to do.

use std::fmt::Write as _;

use super::source::{Source, Span};

/// How bad a diagnostic is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// The action is still valid.
    Warning,
    /// The action is invalid.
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

/// One problem found in an action file.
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

    /// Renders the diagnostic the way compilers do: the message, the
    /// `file:line:col` location, the source line with a caret under the span,
    /// and the help line.
    pub fn render(&self, source: &Source) -> String {
        let (line, col) = source.line_col(self.span.start);
        let mut out = format!("{}: {}\n", self.severity.name(), self.message);
        let gutter = line.to_string().len();
        let pad = " ".repeat(gutter);
        let _ = writeln!(out, "{pad}--> {}:{line}:{col}", source.name());
        if let Some(text) = source.line_text(line) {
            let text = text.replace('\t', " ");
            let line_chars = text.chars().count();
            let (end_line, end_col) = source.line_col(self.span.end.max(self.span.start));
            let width = if end_line == line && end_col > col {
                end_col - col
            } else {
                line_chars.saturating_sub(col - 1).max(1)
            };
            let width = width.clamp(1, 200);
            let _ = writeln!(out, "{pad} |");
            let _ = writeln!(out, "{line} | {text}");
            let _ = write!(out, "{pad} | {}{}", " ".repeat(col - 1), "^".repeat(width));
            if let Some(label) = &self.label {
                let _ = write!(out, " {label}");
            }
            out.push('\n');
        }
        if let Some(help) = &self.help {
            let _ = writeln!(out, "{pad} = help: {help}");
        }
        out
    }
}
