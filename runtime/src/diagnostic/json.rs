//! Locating a JSON Pointer (RFC 6901) in a JSON document's text, so that a
//! problem found in the parsed value (an embodied machine's) can be shown
//! at its line like any other.

use std::path::Path;

use super::{Report, Source, Span, Style};

/// The bytes of the entry at JSON Pointer `pointer` in JSON `text`: for an
/// object's member, its key through its value; for an array's element, the
/// element; for `""`, the whole document. `None` if `text` is not JSON or
/// holds no such entry.
pub fn json_pointer_span(text: &str, pointer: &str) -> Option<Span> {
    let b = text.as_bytes();
    let mut start = skip_ws(b, 0);
    let mut span = Span::new(start, value_end(b, start)?);
    if pointer.is_empty() {
        return Some(span);
    }
    for token in pointer.strip_prefix('/')?.split('/') {
        let token = token.replace("~1", "/").replace("~0", "~");
        let (entry, value) = child(text, start, &token)?;
        span = Span::new(entry, value_end(b, value)?);
        start = value;
    }
    Some(span)
}

/// Renders a problem of the JSON document `source` (read from `file`) at
/// `pointer`, as every diagnostic is: `FILE:LINE:COL: `pointer`: message`
/// (no severity: the caller says `error: `), the line with the entry
/// underlined, and the help. If the pointer cannot be found in the text,
/// the first line is `FILE: `pointer`: message` and no snippet is drawn.
pub fn render_json_issue(
    file: &Path,
    source: &Source,
    pointer: &str,
    message: &str,
    help: Option<&str>,
    style: Style,
) -> String {
    let span = json_pointer_span(source.text(), pointer);
    let location = match span {
        Some(s) => {
            let (line, col) = source.line_col(s.start);
            format!("{}:{line}:{col}", file.display())
        }
        None => file.display().to_string(),
    };
    let message = if pointer.is_empty() { message.to_owned() } else { format!("`{pointer}`: {message}") };
    Report { severity: None, location: Some(&location), message: &message, source, span, label: None, help }
        .render(style)
}

fn skip_ws(b: &[u8], mut i: usize) -> usize {
    while i < b.len() && b[i].is_ascii_whitespace() {
        i += 1;
    }
    i
}

/// One past the end of the JSON value that starts at `i` (no recursion:
/// brackets are counted outside strings).
fn value_end(b: &[u8], i: usize) -> Option<usize> {
    match *b.get(i)? {
        b'"' => string_end(b, i),
        b'{' | b'[' => {
            let (mut depth, mut j) = (0usize, i);
            while j < b.len() {
                match b[j] {
                    b'"' => {
                        j = string_end(b, j)?;
                        continue;
                    }
                    b'{' | b'[' => depth += 1,
                    b'}' | b']' => {
                        depth -= 1;
                        if depth == 0 {
                            return Some(j + 1);
                        }
                    }
                    _ => {}
                }
                j += 1;
            }
            None
        }
        _ => {
            let len = b[i..].iter().position(|c| matches!(c, b',' | b'}' | b']') || c.is_ascii_whitespace());
            Some(i + len.unwrap_or(b.len() - i))
        }
    }
}

/// One past the closing quote of the string that starts at `i`.
fn string_end(b: &[u8], i: usize) -> Option<usize> {
    let mut j = i + 1;
    while j < b.len() {
        match b[j] {
            b'\\' => j += 2,
            b'"' => return Some(j + 1),
            _ => j += 1,
        }
    }
    None
}

/// In the container that starts at `i`, the entry named `token`: where the
/// entry starts (a member's key) and where its value starts.
fn child(text: &str, i: usize, token: &str) -> Option<(usize, usize)> {
    let b = text.as_bytes();
    let (is_object, close) = match *b.get(i)? {
        b'{' => (true, b'}'),
        b'[' => (false, b']'),
        _ => return None,
    };
    let index: Option<usize> = if is_object { None } else { Some(token.parse().ok()?) };
    let mut j = skip_ws(b, i + 1);
    let mut n = 0;
    while *b.get(j)? != close {
        let entry = j;
        let mut name = None;
        if is_object {
            let key_end = string_end(b, j)?;
            name = serde_json::from_str::<String>(&text[j..key_end]).ok();
            j = skip_ws(b, key_end);
            if *b.get(j)? != b':' {
                return None;
            }
            j = skip_ws(b, j + 1);
        }
        if name.as_deref() == Some(token) || index == Some(n) {
            return Some((entry, j));
        }
        j = skip_ws(b, value_end(b, j)?);
        match *b.get(j)? {
            b',' => j = skip_ws(b, j + 1),
            c if c == close => {}
            _ => return None,
        }
        n += 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "{\n  \"platform\": \"x\",\n  \"states\": [\n    {\"name\": \"a\", \"type\": \"mvoe\"},\n    {\"name\": \"b/c\", \"ty~pe\": [1, {\"k\": \"}\"}]}\n  ]\n}\n";

    fn at(pointer: &str) -> Option<&'static str> {
        json_pointer_span(DOC, pointer).map(|s| &DOC[s.start..s.end])
    }

    #[test]
    fn pointers_find_their_entries() {
        assert_eq!(at(""), Some(DOC.trim_end()));
        assert_eq!(at("/platform"), Some("\"platform\": \"x\""));
        assert_eq!(at("/states/0/type"), Some("\"type\": \"mvoe\""));
        assert_eq!(at("/states/1"), Some("{\"name\": \"b/c\", \"ty~pe\": [1, {\"k\": \"}\"}]}"));
        assert_eq!(at("/states/1/ty~0pe/1/k"), Some("\"k\": \"}\""));
        assert_eq!(at("/states/2"), None);
        assert_eq!(at("/states/x"), None);
        assert_eq!(at("/nothing"), None);
        assert_eq!(json_pointer_span("{\"a\": ", "/a"), None);
        assert_eq!(json_pointer_span("", ""), None);
    }

    #[test]
    fn an_issue_at_a_pointer_is_shown_at_its_line() {
        let source = Source::new("e.json", DOC.to_owned());
        let out = render_json_issue(
            Path::new("e.json"),
            &source,
            "/states/0/type",
            "unknown state type `mvoe`",
            Some("did you mean `move`?"),
            Style::Plain,
        );
        assert!(out.starts_with("e.json:4:19: `/states/0/type`: unknown state type `mvoe`\n"), "{out}");
        assert!(out.contains("^^^^^^^^^^^^^^"), "{out}");
        assert!(out.contains("help: did you mean `move`?"), "{out}");
        let out = render_json_issue(Path::new("e.json"), &source, "/nope", "gone", None, Style::Plain);
        assert_eq!(out, "e.json: `/nope`: gone\n");
    }
}
