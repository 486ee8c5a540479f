//! Reading a TOML document against a fixed schema by hand, so that every
//! problem is reported at once with its TOML path and line (serde stops at
//! the first). Platform manifests and scenarios (`crate::scenario`) are both
//! read with it.

use std::{borrow::Cow, ops::Range};

use eima_plugin_api::{AttrValue, AttributeSet};
use toml::{
    Spanned,
    de::{DeTable, DeValue},
};

use crate::{
    diagnostic::{Issue, Source, Span},
    suggest::did_you_mean,
};

/// Where a manifest entry is: its TOML path and its line:column.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Located {
    /// The TOML path (`state[2].controller[0].id`).
    pub toml_path: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// The entry's bytes in the document.
    pub span: Span,
}

impl Located {
    /// An issue with `message` at this entry, reported as `toml_path`.
    pub fn issue(&self, toml_path: impl Into<String>, message: impl Into<String>) -> Issue {
        Issue {
            toml_path: toml_path.into(),
            line: self.line,
            column: self.column,
            span: self.span,
            message: message.into(),
        }
    }
}

impl std::fmt::Display for Located {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{} (`{}`)", self.line, self.column, self.toml_path)
    }
}

/// Collects issues while walking one document.
pub struct Walker<'t> {
    /// The document (its text, where its lines start).
    pub source: &'t Source,
    pub issues: Vec<Issue>,
    /// What the document is, for messages about its top level (`the manifest`).
    pub document: &'static str,
}

/// A table being read, with its path.
#[derive(Clone, Copy)]
pub struct Table<'a, 'i> {
    pub table: &'a DeTable<'i>,
    pub path: &'a str,
    pub span: &'a Range<usize>,
}

pub type Value<'a, 'i> = &'a Spanned<DeValue<'i>>;

pub fn join(path: &str, key: &str) -> String {
    if path.is_empty() { key.to_owned() } else { format!("{path}.{key}") }
}

pub fn type_name(v: &DeValue<'_>) -> &'static str {
    match v {
        DeValue::String(_) => "a string",
        DeValue::Integer(_) => "an integer",
        DeValue::Float(_) => "a number",
        DeValue::Boolean(_) => "a boolean",
        DeValue::Datetime(_) => "a date",
        DeValue::Array(_) => "an array",
        DeValue::Table(_) => "a table",
    }
}

impl<'t> Walker<'t> {
    pub fn locate(&self, toml_path: &str, span: &Range<usize>) -> Located {
        let (line, column) = self.source.line_col(span.start);
        Located { toml_path: toml_path.to_owned(), line, column, span: Span::new(span.start, span.end) }
    }

    pub fn issue(&mut self, toml_path: &str, span: &Range<usize>, message: impl Into<String>) {
        self.issues.push(Issue::new(self.source, toml_path, Span::new(span.start, span.end), message));
    }

    /// Walks the TOML `text` of `file` with `read`: its result, or every
    /// issue found (in file order) and the document.
    pub fn walk<T>(
        text: &str,
        name: String,
        document: &'static str,
        read: impl FnOnce(&mut Walker<'_>, Table<'_, '_>) -> Option<T>,
    ) -> Result<T, (Vec<Issue>, Box<Source>)> {
        let source = Source::new(name, text.to_owned());
        let root = match DeTable::parse(text) {
            Ok(t) => t,
            Err(e) => {
                let span = e.span().map_or(Span::at(0), |s| Span::new(s.start, s.end));
                let issue = Issue::new(&source, "", span, format!("not valid TOML: {}", e.message().trim_end()));
                return Err((vec![issue], Box::new(source)));
            }
        };
        let mut w = Walker { source: &source, issues: Vec::new(), document };
        let whole = 0..text.len().min(1);
        let top = Table { table: root.get_ref(), path: "", span: &whole };
        let read = read(&mut w, top);
        let mut issues = w.issues;
        match read {
            Some(t) if issues.is_empty() => Ok(t),
            _ => {
                issues.sort_by_key(|i| (i.line, i.column));
                Err((issues, Box::new(source)))
            }
        }
    }

    /// How many issues have been reported so far.
    pub fn issue_count(&self) -> usize {
        self.issues.len()
    }

    /// Prefixes the message of every issue reported since `since` issues.
    pub fn prefix_issues_since(&mut self, since: usize, prefix: &str) {
        for i in self.issues.iter_mut().skip(since) {
            i.message.insert_str(0, prefix);
        }
    }

    /// Reports every key of `t` not in `allowed`.
    pub fn allow(&mut self, t: Table<'_, '_>, allowed: &[&str]) {
        for (key, _) in t.table.iter() {
            let k: &str = key.get_ref();
            if !allowed.contains(&k) {
                let hint = match did_you_mean(k, allowed) {
                    Some(h) => format!(" ({h})"),
                    None if allowed.is_empty() => String::new(),
                    None => format!(" (expected one of: {})", allowed.join(", ")),
                };
                self.issue(&join(t.path, k), &key.span(), format!("unknown key `{k}`{hint}"));
            }
        }
    }

    pub fn get<'a, 'i>(&mut self, t: Table<'a, 'i>, key: &str, required: bool) -> Option<Value<'a, 'i>> {
        let v = t.table.get(key);
        if v.is_none() && required {
            let what = if t.path.is_empty() { self.document.to_owned() } else { format!("`{}`", t.path) };
            self.issue(&join(t.path, key), t.span, format!("{what} needs `{key}`"));
        }
        v
    }

    fn expected(&mut self, path: &str, v: Value<'_, '_>, what: &str) {
        self.issue(path, &v.span(), format!("expected {what}, found {}", type_name(v.get_ref())));
    }

    /// A number (integer or float), which must be finite.
    pub fn number_value(&mut self, path: &str, v: Value<'_, '_>) -> Option<f64> {
        let x = match v.get_ref() {
            DeValue::Integer(i) => i64::from_str_radix(i.as_str(), i.radix()).ok().map(|x| x as f64),
            DeValue::Float(f) => f.as_str().replace('_', "").parse::<f64>().ok(),
            _ => {
                self.expected(path, v, "a number");
                return None;
            }
        };
        match x {
            Some(x) if x.is_finite() => Some(x),
            Some(x) => {
                self.issue(path, &v.span(), format!("{x} is not a finite number"));
                None
            }
            None => {
                self.issue(path, &v.span(), "not a number this runtime can read");
                None
            }
        }
    }

    /// A whole number (a TOML integer).
    pub fn integer_value(&mut self, path: &str, v: Value<'_, '_>) -> Option<i64> {
        match v.get_ref() {
            DeValue::Integer(i) => match i64::from_str_radix(&i.as_str().replace('_', ""), i.radix()) {
                Ok(x) => Some(x),
                Err(_) => {
                    self.issue(path, &v.span(), "not a whole number this runtime can read");
                    None
                }
            },
            _ => {
                self.expected(path, v, "a whole number");
                None
            }
        }
    }

    pub fn boolean(&mut self, path: &str, v: Value<'_, '_>) -> Option<bool> {
        match v.get_ref() {
            DeValue::Boolean(b) => Some(*b),
            _ => {
                self.expected(path, v, "`true` or `false`");
                None
            }
        }
    }

    pub fn table<'a, 'i>(&mut self, path: &str, v: Value<'a, 'i>) -> Option<&'a DeTable<'i>> {
        match v.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => {
                self.expected(path, v, "a table");
                None
            }
        }
    }

    pub fn string<'a>(&mut self, path: &str, v: Value<'a, '_>) -> Option<&'a str> {
        match v.get_ref() {
            DeValue::String(s) => Some(s.as_ref()),
            _ => {
                self.expected(path, v, "a string");
                None
            }
        }
    }

    pub fn array<'a, 'i>(&mut self, path: &str, v: Value<'a, 'i>) -> Option<&'a [Spanned<DeValue<'i>>]> {
        match v.get_ref() {
            DeValue::Array(a) => Some(a),
            _ => {
                self.expected(path, v, "an array");
                None
            }
        }
    }

    /// A number in `[min, max]` (NaN never passes).
    pub fn number_in(
        &mut self,
        t: Table<'_, '_>,
        key: &str,
        required: bool,
        min: f64,
        max: f64,
        unit: &str,
    ) -> Option<f64> {
        let path = join(t.path, key);
        let v = self.get(t, key, required)?;
        let x = self.number_value(&path, v)?;
        if !(min..=max).contains(&x) {
            self.issue(&path, &v.span(), format!("{x} {unit} is outside [{min}, {max}] {unit}"));
            return None;
        }
        Some(x)
    }

    /// Exactly `N` finite numbers.
    pub fn numbers<const N: usize>(&mut self, t: Table<'_, '_>, key: &str, required: bool) -> Option<[f64; N]> {
        let path = join(t.path, key);
        let v = self.get(t, key, required)?;
        let list = self.vector(&path, v)?;
        if list.len() != N {
            self.issue(&path, &v.span(), format!("expected {N} numbers, found {}", list.len()));
            return None;
        }
        list.try_into().ok()
    }

    /// Any number of finite numbers.
    pub fn vector(&mut self, path: &str, v: Value<'_, '_>) -> Option<Vec<f64>> {
        let items = self.array(path, v)?;
        let mut out = Vec::with_capacity(items.len());
        let mut ok = true;
        for (i, item) in items.iter().enumerate() {
            match self.number_value(&format!("{path}[{i}]"), item) {
                Some(x) => out.push(x),
                None => ok = false,
            }
        }
        ok.then_some(out)
    }

    /// A table of attribute values: number, bool, string, or array of numbers.
    pub fn attributes(&mut self, t: Table<'_, '_>, key: &str) -> (AttributeSet, Vec<(String, Located)>) {
        let path = join(t.path, key);
        let Some(v) = t.table.get(key) else { return (AttributeSet::new(), Vec::new()) };
        let Some(table) = self.table(&path, v) else { return (AttributeSet::new(), Vec::new()) };
        self.attribute_table(&path, table)
    }

    /// The attribute values of `table`, at `path`.
    pub fn attribute_table(&mut self, path: &str, table: &DeTable<'_>) -> (AttributeSet, Vec<(String, Located)>) {
        let mut set = AttributeSet::new();
        let mut locs = Vec::new();
        for (k, v) in table.iter() {
            let name: &str = k.get_ref();
            let p = join(path, name);
            let value = match v.get_ref() {
                DeValue::Boolean(b) => Some(AttrValue::Bool(*b)),
                DeValue::String(s) => Some(AttrValue::Text(s.as_ref().into())),
                DeValue::Integer(_) | DeValue::Float(_) => self.number_value(&p, v).map(AttrValue::Number),
                DeValue::Array(_) => self.vector(&p, v).map(|xs| AttrValue::Vector(xs.into())),
                _ => {
                    self.expected(&p, v, "a number, a boolean, a string or an array of numbers");
                    None
                }
            };
            if let Some(value) = value {
                set.set(name, value);
                locs.push((name.to_owned(), self.locate(&p, &v.span())));
            }
        }
        (set, locs)
    }

    /// An array of tables (`[[key]]`), each with its path and span.
    pub fn tables<'a, 'i>(&mut self, t: Table<'a, 'i>, key: &str) -> Vec<(String, &'a DeTable<'i>, Range<usize>)> {
        let path = join(t.path, key);
        let Some(v) = t.table.get(key) else { return Vec::new() };
        let Some(items) = self.array(&path, v) else { return Vec::new() };
        let mut out = Vec::new();
        for (i, item) in items.iter().enumerate() {
            let p = format!("{path}[{i}]");
            if let Some(table) = self.table(&p, item) {
                out.push((p, table, item.span()));
            }
        }
        out
    }
}

/// A key as text.
pub fn key_str<'k>(k: &'k Spanned<Cow<'_, str>>) -> &'k str {
    k.get_ref()
}
