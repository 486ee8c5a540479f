//! The one renderer: miette's graphical handler draws the snippet and the
//! help; the first line (`FILE:LINE:COL: message`) is ours, so that it keeps
//! the form editors and scripts read.

use std::fmt::{self, Write as _};

use miette::{GraphicalReportHandler, GraphicalTheme, LabeledSpan, SourceCode};

use super::{Severity, Source, Span};

/// How diagnostics are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Style {
    /// Plain ASCII, no colour: for pipes, files and tests (stable output).
    #[default]
    Plain,
    /// Colour and box-drawing characters, for a terminal.
    Terminal,
}

impl Style {
    /// [`Style::Terminal`] if stderr is a terminal, else [`Style::Plain`].
    pub fn for_stderr() -> Style {
        if std::io::IsTerminal::is_terminal(&std::io::stderr()) { Style::Terminal } else { Style::Plain }
    }

    fn theme(self) -> GraphicalTheme {
        match self {
            Style::Plain => GraphicalTheme::none(),
            Style::Terminal => GraphicalTheme::unicode(),
        }
    }
}

/// One diagnostic to render, whatever the input format. Its first line is
/// `severity: LOCATION: message`; then, if it has a span inside the source,
/// the source line with the span underlined (and the label under it); then
/// `help: …`.
///
/// For a document located otherwise than by a byte span (an embodied
/// machine's JSON Pointer), give `location` (`FILE: /states/2/controllers/0`)
/// and the span if one is known, else `None`.
#[derive(Debug, Clone, Copy)]
pub struct Report<'a> {
    /// `error: `/`warning: ` before the first line; `None` when the caller
    /// prints its own (the command line's `error: `).
    pub severity: Option<Severity>,
    /// Where, for the first line; `None`: `NAME:LINE:COL` of the span's start
    /// in `source`.
    pub location: Option<&'a str>,
    /// What is wrong.
    pub message: &'a str,
    /// The document.
    pub source: &'a Source,
    /// The bytes to underline.
    pub span: Option<Span>,
    /// A short note under the underline.
    pub label: Option<&'a str>,
    /// What to do.
    pub help: Option<&'a str>,
}

impl Report<'_> {
    /// The rendered text, ending with a line break.
    pub fn render(&self, style: Style) -> String {
        let mut out = String::new();
        match (self.severity, style) {
            (None, _) => {}
            (Some(severity), Style::Plain) => {
                let _ = write!(out, "{}: ", severity.name());
            }
            // Bold red or yellow, as miette draws its own marks.
            (Some(severity), Style::Terminal) => {
                let colour = if severity == Severity::Error { 31 } else { 33 };
                let _ = write!(out, "\x1b[{colour};1m{}\x1b[0m: ", severity.name());
            }
        }
        match (self.location, self.span) {
            (Some(location), _) => out.push_str(location),
            (None, span) => {
                let (line, col) = self.source.line_col(span.map_or(0, |s| s.start));
                let _ = write!(out, "{}:{line}:{col}", self.source.name());
            }
        }
        if !self.message.is_empty() {
            let _ = write!(out, ": {}", self.message);
        }
        out.push('\n');
        let snippet = Snippet {
            text: self.source.text(),
            label: self
                .span
                .and_then(|s| first_line_span(self.source.text(), s))
                .map(|(offset, len)| LabeledSpan::new_primary_with_span(self.label.map(str::to_owned), (offset, len))),
            help: self.help,
        };
        let handler = GraphicalReportHandler::new_themed(style.theme()).with_wrap_lines(false).without_cause_chain();
        let mut drawn = String::new();
        if handler.render_report(&mut drawn, &snippet).is_ok() {
            // miette's first line is its own headline (an icon and our empty
            // message): ours replaces it.
            out.push_str(drawn.split_once('\n').map_or("", |(_, rest)| rest));
        } else if let Some(help) = self.help {
            let _ = writeln!(out, "  help: {help}");
        }
        out
    }
}

/// The part of `span` on its first line, as miette's `(offset, length)`, if
/// it lies in `text`; an empty span at a character widens to that character.
fn first_line_span(text: &str, span: Span) -> Option<(usize, usize)> {
    if text.is_empty() || span.start > text.len() || !text.is_char_boundary(span.start) {
        return None;
    }
    let line_end = text[span.start..].find('\n').map_or(text.len(), |i| span.start + i);
    let mut end = span.end.clamp(span.start, line_end);
    if end == span.start {
        end = text[span.start..line_end].chars().next().map_or(span.start, |c| span.start + c.len_utf8());
    }
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    Some((span.start, end - span.start))
}

/// What miette draws: the source, one label, the help. Its message is empty
/// (the headline is ours).
#[derive(Debug)]
struct Snippet<'a> {
    text: &'a str,
    label: Option<LabeledSpan>,
    help: Option<&'a str>,
}

impl fmt::Display for Snippet<'_> {
    fn fmt(&self, _: &mut fmt::Formatter<'_>) -> fmt::Result {
        Ok(())
    }
}

impl std::error::Error for Snippet<'_> {}

impl miette::Diagnostic for Snippet<'_> {
    fn help<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        self.help.map(|h| Box::new(h) as Box<dyn fmt::Display>)
    }

    fn source_code(&self) -> Option<&dyn SourceCode> {
        self.label.as_ref().map(|_| &self.text as &dyn SourceCode)
    }

    fn labels(&self) -> Option<Box<dyn Iterator<Item = LabeledSpan> + '_>> {
        self.label.clone().map(|l| Box::new(std::iter::once(l)) as Box<dyn Iterator<Item = LabeledSpan>>)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn render(text: &str, span: Span, label: Option<&str>, help: Option<&str>) -> String {
        let source = Source::new("a.xml", text.to_owned());
        Report {
            severity: Some(Severity::Error),
            location: None,
            message: "bad",
            source: &source,
            span: Some(span),
            label,
            help,
        }
        .render(Style::Plain)
    }

    #[test]
    fn the_first_line_is_file_line_col_message_and_the_span_is_underlined() {
        let out =
            render("<a>\n  <traiectory/>\n</a>\n", Span::new(7, 17), Some("here"), Some("did you mean `trajectory`?"));
        let mut lines = out.lines();
        assert_eq!(lines.next(), Some("error: a.xml:2:4: bad"), "{out}");
        assert!(out.contains("  <traiectory/>"), "{out}");
        assert!(out.contains(" ^^^^^|^^^^\n"), "{out}");
        assert!(out.contains("here"), "{out}");
        assert!(out.contains("help: did you mean `trajectory`?"), "{out}");
        assert!(!out.contains('\u{1b}'), "plain output has no colour: {out}");
    }

    #[test]
    fn empty_sources_and_spans_out_of_range_still_render() {
        let out = render("", Span::at(0), None, Some("raise the limit"));
        assert_eq!(out, "error: a.xml:1:1: bad\n  help: raise the limit\n");
        let out = render("abc", Span::new(10, 20), None, None);
        assert!(out.starts_with("error: a.xml:1:4: bad\n"), "{out}");
        let out = render("abc\n", Span::at(1), None, None);
        assert!(out.contains('^'), "an empty span underlines one character: {out}");
        let out = render("é\nx", Span::new(0, 3), None, None);
        assert!(out.contains('^'), "{out}");
    }

    #[test]
    fn any_span_of_awkward_text_renders_without_panicking() {
        let text = "a\tb\r\nçé😀\n\n\rx\u{200b}y\n";
        for start in 0..=text.len() + 1 {
            for end in start..=text.len() + 1 {
                let out = render(text, Span::new(start, end), Some("l"), Some("h"));
                assert!(out.starts_with("error: a.xml:"), "{start}..{end}: {out}");
            }
        }
    }
}
