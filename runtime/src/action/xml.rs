//! A small, strict XML tree with source spans, read with quick-xml.
//!
//! Hostile input is refused here: DOCTYPE declarations (so no entity can be
//! defined, expanded or fetched), entities other than the five predefined
//! ones and character references, encodings other than UTF-8, and nesting
//! deeper than a bound. Size and UTF-8 are checked by the caller before.

use std::borrow::Cow;

use quick_xml::{
    Reader,
    errors::{Error as XmlError, IllFormedError, SyntaxError},
    events::{BytesDecl, BytesRef, BytesStart, Event},
};

use crate::diagnostic::{Diagnostic, Source, Span};

/// An attribute with the spans of its name and value. Names and values
/// borrow from the source text where no entity had to be resolved.
#[derive(Debug, Clone)]
pub struct Attr<'a> {
    pub name: &'a str,
    pub value: Cow<'a, str>,
    pub name_span: Span,
    pub value_span: Span,
}

/// An element: its name, attributes, child elements and text.
#[derive(Debug, Clone)]
pub struct Element<'a> {
    pub name: &'a str,
    /// The element's name in its start tag.
    pub name_span: Span,
    /// The whole start tag.
    pub tag_span: Span,
    pub attrs: Vec<Attr<'a>>,
    pub children: Vec<Element<'a>>,
    /// The element's text, decoded (entities resolved), chunks joined.
    pub text: Cow<'a, str>,
    /// From the first to the last non-blank character of the text (raw).
    pub text_span: Option<Span>,
    /// Whether the text is exactly the raw source of `text_span` (no entity
    /// or CDATA), so per-token spans can be computed.
    pub text_is_raw: bool,
}

impl<'a> Element<'a> {
    fn new(name: &'a str, name_span: Span, tag_span: Span) -> Self {
        Self {
            name,
            name_span,
            tag_span,
            attrs: Vec::new(),
            children: Vec::new(),
            text: Cow::Borrowed(""),
            text_span: None,
            text_is_raw: true,
        }
    }

    fn add_text(&mut self, decoded: Cow<'a, str>, raw_span: Span, raw: bool) {
        if decoded.trim().is_empty() && raw {
            // Pure indentation: keep nothing but the raw-ness.
            if self.text.is_empty() {
                return;
            }
        }
        // Several chunks (text around a comment, say) no longer map to one
        // raw span character by character.
        let (start, end) = trimmed(&decoded, raw_span, raw);
        self.text_is_raw &= raw && self.text.is_empty();
        if self.text.is_empty() {
            self.text = decoded;
        } else {
            self.text.to_mut().push_str(&decoded);
        }
        self.text_span = Some(match self.text_span {
            None => Span::new(start, end),
            Some(s) => Span::new(s.start.min(start), s.end.max(end)),
        });
    }

    /// The span to point at for the element's text, or its tag if it has none.
    pub fn text_or_tag_span(&self) -> Span {
        self.text_span.unwrap_or(self.tag_span)
    }
}

fn trimmed(text: &str, span: Span, raw: bool) -> (usize, usize) {
    if !raw {
        return (span.start, span.end);
    }
    let lead = text.len() - text.trim_start().len();
    let trail = text.len() - text.trim_end().len();
    let (s, e) = (span.start + lead, span.end.saturating_sub(trail));
    if s >= e { (span.start, span.end) } else { (s, e) }
}

/// Limits for reading untrusted XML.
#[derive(Debug, Clone, Copy)]
pub struct XmlLimits {
    /// Deepest element nesting accepted.
    pub max_depth: usize,
}

/// Where the parser delivers the document: the root's start tag first, then
/// each child of the root, whole, as soon as it closes (so a long document
/// never lives as one tree).
pub trait Sink<'a> {
    /// The root element, before its children (it has none yet).
    fn root(&mut self, root: &Element<'a>);
    /// One closed child of the root.
    fn child(&mut self, child: Element<'a>);
}

/// Collects the root's children (for tests and small documents).
impl<'a> Sink<'a> for Vec<Element<'a>> {
    fn root(&mut self, _root: &Element<'a>) {}
    fn child(&mut self, child: Element<'a>) {
        self.push(child);
    }
}

/// Parses `source`, giving the root and its children to `sink`; returns the
/// root (its own attributes and text, no children). On failure, one
/// diagnostic at the first place the document stops being well-formed (or
/// is refused).
pub fn parse<'a>(source: &'a Source, limits: XmlLimits, sink: &mut impl Sink<'a>) -> Result<Element<'a>, Diagnostic> {
    let mut reader = Reader::from_str(source.text());
    let config = reader.config_mut();
    config.check_end_names = true;
    config.expand_empty_elements = false;
    config.trim_text(false);
    config.check_comments = true;

    let mut tree = Tree { source, stack: Vec::new(), root: None };
    loop {
        let start = reader.buffer_position() as usize;
        let event = match reader.read_event() {
            Ok(e) => e,
            Err(e) => return Err(xml_error(source, &e, start, reader.error_position() as usize, &tree.stack)),
        };
        let span = Span::new(start, reader.buffer_position() as usize);
        match event {
            Event::Start(tag) => tree.open(&tag, span, false, limits, sink)?,
            Event::Empty(tag) => tree.open(&tag, span, true, limits, sink)?,
            Event::End(_) => tree.close(span, sink)?,
            Event::Text(t) => {
                let decoded = t.xml_content().map_err(|e| Diagnostic::error(span, format!("undecodable text: {e}")))?;
                tree.text(&decoded, span)?;
            }
            Event::CData(c) => {
                let decoded =
                    c.xml_content().map_err(|e| Diagnostic::error(span, format!("undecodable CDATA: {e}")))?;
                tree.add_decoded(decoded.into_owned(), span, "CDATA outside the root element")?;
            }
            Event::GeneralRef(r) => {
                tree.add_decoded(resolve_reference(&r, span)?, span, "an entity reference outside the root element")?
            }
            Event::DocType(_) => {
                return Err(Diagnostic::error(span, "DOCTYPE declarations are refused")
                    .label("no DTD is read, no entity is defined or expanded, nothing is fetched")
                    .help("remove the <!DOCTYPE …> declaration; an action file needs none"));
            }
            Event::Decl(decl) => check_encoding_is_utf8(&decl, span)?,
            Event::Comment(_) | Event::PI(_) => {}
            Event::Eof => break,
        }
    }
    tree.finish()
}

/// The elements open so far, and the root once it is closed.
struct Tree<'a> {
    source: &'a Source,
    stack: Vec<Element<'a>>,
    root: Option<Element<'a>>,
}

impl<'a> Tree<'a> {
    /// An opening (or empty) tag: one root only, nested no deeper than the limit.
    fn open(
        &mut self,
        tag: &BytesStart<'_>,
        span: Span,
        is_empty: bool,
        limits: XmlLimits,
        sink: &mut impl Sink<'a>,
    ) -> Result<(), Diagnostic> {
        if self.root.is_some() && self.stack.is_empty() {
            return Err(Diagnostic::error(span, "a second root element: an action file holds one <statemachine>")
                .label("after the root element closed"));
        }
        if self.stack.len() >= limits.max_depth {
            return Err(Diagnostic::error(
                span,
                format!("elements are nested deeper than {} levels", limits.max_depth),
            )
            .help("an action is a flat list of states and transitions; this file is not one"));
        }
        let element = start_element(self.source, tag, span)?;
        if self.stack.is_empty() {
            sink.root(&element);
        }
        if is_empty {
            attach(&mut self.stack, &mut self.root, element, sink);
        } else {
            self.stack.push(element);
        }
        Ok(())
    }

    /// A closing tag (quick-xml has checked that it matches).
    fn close(&mut self, span: Span, sink: &mut impl Sink<'a>) -> Result<(), Diagnostic> {
        let Some(element) = self.stack.pop() else {
            return Err(Diagnostic::error(span, "a closing tag with no element open"));
        };
        attach(&mut self.stack, &mut self.root, element, sink);
        Ok(())
    }

    /// Text, `decoded` from the source at `span`; outside the root, only
    /// white space.
    fn text(&mut self, decoded: &str, span: Span) -> Result<(), Diagnostic> {
        let raw = self.source.slice(span);
        // Raw unless an entity changed it: XML's end-of-line normalisation
        // (\r\n → \n) alone keeps the raw text, whose \r is white space to
        // every reader below, and exact spans.
        let is_raw = decoded == raw || (raw.contains('\r') && decoded == raw.replace("\r\n", "\n").replace('\r', "\n"));
        match self.stack.last_mut() {
            Some(el) if is_raw => el.add_text(Cow::Borrowed(raw), span, true),
            Some(el) => el.add_text(Cow::Owned(decoded.to_owned()), span, false),
            None if decoded.trim().is_empty() => {}
            None => {
                let (s, e) = trimmed(decoded, span, true);
                return Err(Diagnostic::error(Span::new(s, e), "text outside the root element"));
            }
        }
        Ok(())
    }

    /// Text that is not the source's (CDATA, a resolved reference); outside
    /// the root it is the error `outside`.
    fn add_decoded(&mut self, text: String, span: Span, outside: &str) -> Result<(), Diagnostic> {
        match self.stack.last_mut() {
            Some(el) => {
                el.add_text(Cow::Owned(text), span, false);
                Ok(())
            }
            None => Err(Diagnostic::error(span, outside)),
        }
    }

    /// The root, once the file has ended with every element closed.
    fn finish(self) -> Result<Element<'a>, Diagnostic> {
        if let Some(open) = self.stack.last() {
            return Err(Diagnostic::error(open.tag_span, format!("<{}> is never closed", open.name))
                .label("the file ends before its closing tag"));
        }
        self.root.ok_or_else(|| {
            Diagnostic::error(Span::at(0), "the file holds no XML element")
                .help("an action file holds one <statemachine> element")
        })
    }
}

/// A character reference or one of the five predefined entities; any other
/// entity is refused (none is ever expanded).
fn resolve_reference(r: &BytesRef<'_>, span: Span) -> Result<String, Diagnostic> {
    let name = r.decode().map_err(|e| Diagnostic::error(span, format!("undecodable reference: {e}")))?;
    match r.resolve_char_ref() {
        Ok(Some(c)) => Ok(c.to_string()),
        Ok(None) => match predefined(&name) {
            Some(c) => Ok(c.to_string()),
            None => Err(Diagnostic::error(span, format!("unknown entity `&{name};`"))
                .label("entities are not expanded")
                .help("only &lt; &gt; &amp; &apos; &quot; and character references (&#38;) are read")),
        },
        Err(e) => Err(Diagnostic::error(span, format!("bad character reference `&{name};`: {e}"))),
    }
}

/// An XML declaration may only declare UTF-8.
fn check_encoding_is_utf8(decl: &BytesDecl<'_>, span: Span) -> Result<(), Diagnostic> {
    if let Some(Ok(enc)) = decl.encoding() {
        let enc = String::from_utf8_lossy(&enc).to_ascii_lowercase();
        if enc != "utf-8" && enc != "utf8" {
            return Err(Diagnostic::error(span, format!("the file declares encoding `{enc}`; only UTF-8 is read"))
                .help("convert the file to UTF-8 (e.g. `iconv -t UTF-8`) and declare encoding=\"UTF-8\""));
        }
    }
    Ok(())
}

fn predefined(name: &str) -> Option<char> {
    Some(match name {
        "lt" => '<',
        "gt" => '>',
        "amp" => '&',
        "apos" => '\'',
        "quot" => '"',
        _ => return None,
    })
}

fn attach<'a>(
    stack: &mut [Element<'a>],
    root: &mut Option<Element<'a>>,
    element: Element<'a>,
    sink: &mut impl Sink<'a>,
) {
    match stack {
        [] => *root = Some(element),
        [_root] => sink.child(element),
        [.., parent] => parent.children.push(element),
    }
}

fn start_element<'a>(source: &'a Source, tag: &BytesStart<'_>, span: Span) -> Result<Element<'a>, Diagnostic> {
    let name_len = tag.name().as_ref().len();
    let name_span = Span::new(span.start + 1, span.start + 1 + name_len);
    let mut element = Element::new(source.slice(name_span), name_span, span);
    let raw_tag = source.slice(span);
    // Where to search for the next attribute name in the raw tag.
    let mut cursor = 1 + element.name.len();
    for attr in tag.attributes().with_checks(true) {
        let attr =
            attr.map_err(|e| Diagnostic::error(span, format!("malformed attribute in <{}>: {e}", element.name)))?;
        let key = std::str::from_utf8(attr.key.as_ref()).unwrap_or("?");
        let value = attr.unescape_value().map_err(|e| {
            Diagnostic::error(span, format!("attribute `{key}`: {e}"))
                .help("only &lt; &gt; &amp; &apos; &quot; and character references are read")
        })?;
        let (name_span, value_span) = match find_attr(raw_tag, cursor, key) {
            Some((k, v0, v1)) => {
                cursor = v1;
                (Span::new(span.start + k, span.start + k + key.len()), Span::new(span.start + v0, span.start + v1))
            }
            None => (span, span),
        };
        let name = if name_span == span { "?" } else { source.slice(name_span) };
        // Borrow the value from the source unless an entity changed it.
        let raw_value = source.slice(value_span);
        let value = if value_span != span && value == raw_value {
            Cow::Borrowed(raw_value)
        } else {
            Cow::Owned(value.into_owned())
        };
        element.attrs.push(Attr { name, value, name_span, value_span });
    }
    Ok(element)
}

/// Finds `key="…"` in a raw start tag from byte `from`: the key's offset and
/// the value's (inside the quotes).
fn find_attr(tag: &str, from: usize, key: &str) -> Option<(usize, usize, usize)> {
    let bytes = tag.as_bytes();
    let mut i = from;
    while i < bytes.len() {
        let found = tag.get(i..)?.find(key)? + i;
        let before_ok = found > 0 && bytes[found - 1].is_ascii_whitespace();
        let mut j = found + key.len();
        while j < bytes.len() && bytes[j].is_ascii_whitespace() {
            j += 1;
        }
        if before_ok && bytes.get(j) == Some(&b'=') {
            j += 1;
            while j < bytes.len() && bytes[j].is_ascii_whitespace() {
                j += 1;
            }
            let quote = *bytes.get(j)?;
            if quote == b'"' || quote == b'\'' {
                let v0 = j + 1;
                let v1 = v0 + tag.get(v0..)?.find(quote as char)?;
                return Some((found, v0, v1));
            }
        }
        i = found + 1;
    }
    None
}

/// A well-formedness error, pointed at the spot a person would fix.
fn xml_error(source: &Source, e: &XmlError, event_start: usize, error_pos: usize, stack: &[Element<'_>]) -> Diagnostic {
    let end_tag_span = || {
        let rest = &source.text()[event_start.min(source.text().len())..];
        let len = rest.find('>').map_or(rest.len(), |i| i + 1);
        Span::new(event_start, event_start + len)
    };
    match e {
        XmlError::IllFormed(IllFormedError::MismatchedEndTag { expected, found }) => {
            let open = stack.last();
            let at = open.map(|o| source.line_col(o.tag_span.start));
            let opened = at.map(|(l, c)| format!(" (opened at {l}:{c})")).unwrap_or_default();
            // A misspelt closing tag is fixed at the closing tag; a missing one
            // at the element that was never closed.
            if crate::suggest::is_typo(found, expected) {
                Diagnostic::error(end_tag_span(), format!("closing tag </{found}> does not match <{expected}>{opened}"))
                    .label(format!("expected </{expected}>"))
                    .help(format!("write </{expected}>"))
            } else if let Some(open) = open {
                let (l, c) = source.line_col(event_start);
                Diagnostic::error(open.tag_span, format!("<{expected}> is never closed"))
                    .label(format!("</{found}> at {l}:{c} closes an outer element first"))
                    .help(format!("close it with </{expected}> before </{found}>"))
            } else {
                Diagnostic::error(end_tag_span(), format!("closing tag </{found}> does not match <{expected}>"))
            }
        }
        XmlError::IllFormed(IllFormedError::UnmatchedEndTag(name)) => {
            Diagnostic::error(end_tag_span(), format!("closing tag </{name}> has no opening tag"))
        }
        XmlError::IllFormed(IllFormedError::MissingEndTag(name)) => {
            let span = stack.last().map_or(Span::at(error_pos), |o| o.tag_span);
            Diagnostic::error(span, format!("<{name}> is never closed"))
        }
        XmlError::IllFormed(other) => {
            Diagnostic::error(Span::at(error_pos.max(event_start)), format!("not well-formed XML: {other}"))
        }
        XmlError::Syntax(s) => {
            let what = match s {
                SyntaxError::UnclosedTag => "a tag is not closed with `>`".to_owned(),
                SyntaxError::UnclosedComment => "a comment is not closed with `-->`".to_owned(),
                SyntaxError::UnclosedCData => "a CDATA section is not closed with `]]>`".to_owned(),
                SyntaxError::UnclosedDoctype => "a DOCTYPE is not closed".to_owned(),
                SyntaxError::UnclosedPIOrXmlDecl => "a processing instruction is not closed with `?>`".to_owned(),
                SyntaxError::InvalidBangMarkup => "`<!` starts neither a comment nor CDATA".to_owned(),
            };
            Diagnostic::error(Span::at(event_start), format!("not well-formed XML: {what}"))
        }
        XmlError::Escape(esc) => Diagnostic::error(Span::at(error_pos.max(event_start)), format!("bad escape: {esc}"))
            .help("write & as &amp; and < as &lt;"),
        other => Diagnostic::error(Span::at(error_pos.max(event_start)), format!("not well-formed XML: {other}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: XmlLimits = XmlLimits { max_depth: 16 };

    fn parse_str(s: &str) -> Result<(), Diagnostic> {
        parse(&Source::new("t.xml", s.to_owned()), LIMITS, &mut Vec::new()).map(|_| ())
    }

    #[test]
    fn builds_a_tree_with_spans() {
        let src = "<a x=\"1\" y='two &amp; three'>\n  <b>  hello </b><c/>\n</a>";
        let source = Source::new("t.xml", src.to_owned());
        let mut children = Vec::new();
        let mut root = parse(&source, LIMITS, &mut children).unwrap();
        root.children = children;
        assert_eq!(root.name, "a");
        assert_eq!(root.attrs[1].value, "two & three");
        assert_eq!(&src[root.attrs[0].name_span.start..root.attrs[0].name_span.end], "x");
        assert_eq!(&src[root.attrs[0].value_span.start..root.attrs[0].value_span.end], "1");
        let b = &root.children[0];
        assert_eq!(b.text.trim(), "hello");
        let ts = b.text_span.unwrap();
        assert_eq!(&src[ts.start..ts.end], "hello");
        assert_eq!(root.children[1].name, "c");
    }

    #[test]
    fn refuses_doctype_and_entities() {
        let e = parse_str("<!DOCTYPE a [<!ENTITY x \"boom\">]><a>&x;</a>").unwrap_err();
        assert!(e.message.contains("DOCTYPE"), "{e:?}");
        let e = parse_str("<a>&x;</a>").unwrap_err();
        assert!(e.message.contains("unknown entity"), "{e:?}");
    }

    #[test]
    fn bounds_depth() {
        let deep = "<a>".repeat(20) + &"</a>".repeat(20);
        assert!(parse_str(&deep).unwrap_err().message.contains("nested deeper"));
    }

    #[test]
    fn points_at_the_unclosed_element_or_the_misspelt_end_tag() {
        let src = "<s>\n <h>x/h>\n</s>";
        let e = parse_str(src).unwrap_err();
        assert!(e.message.contains("<h> is never closed"), "{e:?}");
        assert_eq!(e.span.start, 5);
        let src = "<s>\n <trajectory>x</traiectory>\n</s>";
        let e = parse_str(src).unwrap_err();
        assert!(e.message.contains("</traiectory> does not match <trajectory>"), "{e:?}");
        assert_eq!(&src[e.span.start..e.span.end], "</traiectory>");
    }
}
