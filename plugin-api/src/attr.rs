//! Attribute schemas and values. A component declares its attributes (name,
//! type, unit, default, range) so translation can check them before any run;
//! it receives them typed and already checked when it is built.

use std::fmt;

use crate::error::PluginError;

use abi_stable::{
    StableAbi,
    std_types::{ROption, RString, RVec},
};

/// The type of an attribute.
#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttrType {
    /// A finite floating-point number.
    Number,
    /// A whole number (written without a fraction in a manifest).
    Integer,
    /// `true` or `false`.
    Bool,
    /// A string; with `choices`, one of a closed set.
    Text,
    /// A list of finite numbers (a position, a quaternion, waypoints, …).
    Vector,
}

impl AttrType {
    /// The lower-case name used in manifests and listings.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            AttrType::Number => "number",
            AttrType::Integer => "integer",
            AttrType::Bool => "bool",
            AttrType::Text => "text",
            AttrType::Vector => "vector",
        }
    }
}

impl fmt::Display for AttrType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A typed attribute value.
#[repr(u8)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub enum AttrValue {
    /// A number.
    Number(f64),
    /// A whole number.
    Integer(i64),
    /// A boolean.
    Bool(bool),
    /// A string.
    Text(RString),
    /// A list of numbers.
    Vector(RVec<f64>),
}

impl AttrValue {
    /// The type of this value.
    #[must_use]
    pub fn ty(&self) -> AttrType {
        match self {
            AttrValue::Number(_) => AttrType::Number,
            AttrValue::Integer(_) => AttrType::Integer,
            AttrValue::Bool(_) => AttrType::Bool,
            AttrValue::Text(_) => AttrType::Text,
            AttrValue::Vector(_) => AttrType::Vector,
        }
    }

    /// The number, if this is one.
    #[must_use]
    pub fn as_number(&self) -> Option<f64> {
        match self {
            AttrValue::Number(v) => Some(*v),
            _ => None,
        }
    }

    /// The whole number, if this is one.
    #[must_use]
    pub fn as_integer(&self) -> Option<i64> {
        match self {
            AttrValue::Integer(v) => Some(*v),
            _ => None,
        }
    }

    /// The boolean, if this is one.
    #[must_use]
    pub fn as_bool(&self) -> Option<bool> {
        match self {
            AttrValue::Bool(v) => Some(*v),
            _ => None,
        }
    }

    /// The string, if this is one.
    #[must_use]
    pub fn as_text(&self) -> Option<&str> {
        match self {
            AttrValue::Text(v) => Some(v.as_str()),
            _ => None,
        }
    }

    /// The numbers, if this is a vector.
    #[must_use]
    pub fn as_vector(&self) -> Option<&[f64]> {
        match self {
            AttrValue::Vector(v) => Some(v.as_slice()),
            _ => None,
        }
    }
}

impl fmt::Display for AttrValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AttrValue::Number(v) => write!(f, "{v}"),
            AttrValue::Integer(v) => write!(f, "{v}"),
            AttrValue::Bool(v) => write!(f, "{v}"),
            AttrValue::Text(v) => write!(f, "{:?}", v.as_str()),
            AttrValue::Vector(v) => {
                f.write_str("[")?;
                for (i, x) in v.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{x}")?;
                }
                f.write_str("]")
            }
        }
    }
}

/// An inclusive range for a number or an integer, or for every element of a vector.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq)]
pub struct AttrRange {
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
}

impl AttrRange {
    /// Whether `v` lies in the range. NaN never does.
    #[must_use]
    pub fn contains(&self, v: f64) -> bool {
        v >= self.min && v <= self.max
    }
}

/// One attribute a component accepts.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct AttrSpec {
    /// Attribute name, as written in a manifest.
    pub name: RString,
    /// Its type.
    pub ty: AttrType,
    /// Its unit (`m`, `m/s`, `N`, `s`, …; empty when unitless).
    pub unit: RString,
    /// One sentence on what it does.
    pub doc: RString,
    /// The value used when none is given; `None` makes the attribute required.
    pub default: ROption<AttrValue>,
    /// Allowed range (for a vector: of each element).
    pub range: ROption<AttrRange>,
    /// For a vector: the number of elements it must have, or for a list of
    /// tuples, the tuple size its length must be a multiple of (see
    /// `len_is_multiple`); 0 = any length.
    pub len: u32,
    /// Whether `len` is a multiple (waypoint lists) rather than an exact length.
    pub len_is_multiple: bool,
    /// For a text attribute: the values it may take (empty: any text).
    pub choices: RVec<RString>,
    /// For a text attribute: it names a file, and the runtime resolves a
    /// relative path against the folder of the manifest that gives it (an
    /// empty value stays empty), so a component receives a path it can open.
    pub file: bool,
}

impl AttrSpec {
    fn new(name: &str, ty: AttrType, unit: &str) -> Self {
        Self {
            name: name.into(),
            ty,
            unit: unit.into(),
            doc: RString::new(),
            default: ROption::RNone,
            range: ROption::RNone,
            len: 0,
            len_is_multiple: false,
            choices: RVec::new(),
            file: false,
        }
    }

    /// The attribute `name` of the Rust type `T` (what
    /// `#[derive(Attributes)]` writes for each field).
    #[must_use]
    pub fn of<T: AttrField>(name: &str, unit: &str) -> Self {
        let mut s = Self::new(name, T::TYPE, unit);
        s.len = T::LEN;
        s.choices(&T::choices())
    }

    /// An integer attribute.
    #[must_use]
    pub fn integer(name: &str, unit: &str) -> Self {
        Self::new(name, AttrType::Integer, unit)
    }

    /// Makes a vector attribute a list of `tuple`-sized groups (positions:
    /// 3, quaternions: 4), possibly empty.
    #[must_use]
    pub fn tuple(mut self, tuple: u32) -> Self {
        self.len = tuple;
        self.len_is_multiple = true;
        self
    }

    /// Restricts a text attribute to `choices`.
    #[must_use]
    pub fn choices(mut self, choices: &[&str]) -> Self {
        self.choices = choices.iter().map(|c| RString::from(*c)).collect();
        self
    }

    /// Marks a text attribute as naming a file (see [`AttrSpec::file`]).
    #[must_use]
    pub fn file(mut self) -> Self {
        self.file = true;
        self
    }

    /// A number attribute.
    #[must_use]
    pub fn number(name: &str, unit: &str) -> Self {
        Self::new(name, AttrType::Number, unit)
    }

    /// A boolean attribute.
    #[must_use]
    pub fn boolean(name: &str) -> Self {
        Self::new(name, AttrType::Bool, "")
    }

    /// A text attribute.
    #[must_use]
    pub fn text(name: &str) -> Self {
        Self::new(name, AttrType::Text, "")
    }

    /// A vector attribute with exactly `len` elements (0 = any).
    #[must_use]
    pub fn vector(name: &str, unit: &str, len: u32) -> Self {
        let mut s = Self::new(name, AttrType::Vector, unit);
        s.len = len;
        s
    }

    /// A vector attribute whose length is a multiple of `tuple` (e.g. 3 for a
    /// list of positions), possibly empty.
    #[must_use]
    pub fn vector_of(name: &str, unit: &str, tuple: u32) -> Self {
        let mut s = Self::vector(name, unit, tuple);
        s.len_is_multiple = true;
        s
    }

    /// Sets the documentation sentence.
    #[must_use]
    pub fn doc(mut self, doc: &str) -> Self {
        self.doc = doc.into();
        self
    }

    /// Sets the default value (making the attribute optional).
    #[must_use]
    pub fn default_value(mut self, value: AttrValue) -> Self {
        self.default = ROption::RSome(value);
        self
    }

    /// Sets a number default.
    #[must_use]
    pub fn default_number(self, value: f64) -> Self {
        self.default_value(AttrValue::Number(value))
    }

    /// Sets a vector default.
    #[must_use]
    pub fn default_vector(self, value: &[f64]) -> Self {
        self.default_value(AttrValue::Vector(value.iter().copied().collect()))
    }

    /// Sets a boolean default.
    #[must_use]
    pub fn default_bool(self, value: bool) -> Self {
        self.default_value(AttrValue::Bool(value))
    }

    /// Sets the inclusive range.
    #[must_use]
    pub fn range(mut self, min: f64, max: f64) -> Self {
        self.range = ROption::RSome(AttrRange { min, max });
        self
    }

    /// `value` in this spec's numeric type where it is a number of the
    /// other one: an integer for a number attribute; a whole number for an
    /// integer attribute (a manifest's `8.0`, a JSON `8`). Anything else
    /// is returned as it is, for [`check`](Self::check) to judge.
    #[must_use]
    pub fn coerce(&self, value: &AttrValue) -> AttrValue {
        match (self.ty, value) {
            (AttrType::Number, AttrValue::Integer(i)) => AttrValue::Number(*i as f64),
            (AttrType::Integer, AttrValue::Number(x)) if x.fract() == 0.0 && x.abs() <= 9.007_199_254_740_992e15 => {
                AttrValue::Integer(*x as i64)
            }
            _ => value.clone(),
        }
    }

    /// Checks `value` against this spec; the error says what is wrong in a
    /// sentence that names the attribute.
    pub fn check(&self, value: &AttrValue) -> Result<(), String> {
        if value.ty() != self.ty {
            return Err(format!("attribute `{}` must be a {}, found a {}", self.name, self.ty, value.ty()));
        }
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        if let AttrValue::Text(t) = value
            && !self.choices.is_empty()
            && !self.choices.iter().any(|c| c == t)
        {
            let list: Vec<&str> = self.choices.iter().map(|c| c.as_str()).collect();
            return Err(format!("attribute `{}` = {:?} is not one of: {}", self.name, t.as_str(), list.join(", ")));
        }
        let integer;
        let numbers: &[f64] = match value {
            AttrValue::Number(v) => std::slice::from_ref(v),
            AttrValue::Integer(v) => {
                integer = *v as f64;
                std::slice::from_ref(&integer)
            }
            AttrValue::Vector(v) => {
                let n = v.len();
                let want = self.len as usize;
                if want != 0 {
                    let ok = if self.len_is_multiple { n % want == 0 } else { n == want };
                    if !ok {
                        let how = if self.len_is_multiple {
                            format!("a multiple of {want}")
                        } else {
                            format!("exactly {want}")
                        };
                        return Err(format!("attribute `{}` must have {how} numbers, found {n}", self.name));
                    }
                }
                v.as_slice()
            }
            AttrValue::Bool(_) | AttrValue::Text(_) => &[],
        };
        for &x in numbers {
            if !x.is_finite() {
                return Err(format!("attribute `{}` must be finite, found {x}", self.name));
            }
            if let ROption::RSome(r) = self.range
                && !r.contains(x)
            {
                return Err(format!(
                    "attribute `{}` = {x}{unit} is outside its range [{}, {}]{unit}",
                    self.name, r.min, r.max
                ));
            }
        }
        Ok(())
    }
}

/// One named, typed attribute value.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct Attribute {
    /// The attribute's name.
    pub name: RString,
    /// Its value.
    pub value: AttrValue,
}

/// The attributes a component is built with: every attribute of its schema,
/// checked against it, defaults filled in, in schema order.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Default)]
pub struct AttributeSet {
    /// The attributes.
    pub entries: RVec<Attribute>,
}

impl AttributeSet {
    /// An empty set.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) an attribute.
    #[must_use]
    pub fn with(mut self, name: &str, value: AttrValue) -> Self {
        self.set(name, value);
        self
    }

    /// Sets an attribute, replacing one of the same name.
    pub fn set(&mut self, name: &str, value: AttrValue) {
        if let Some(a) = self.entries.iter_mut().find(|a| a.name == name) {
            a.value = value;
        } else {
            self.entries.push(Attribute { name: name.into(), value });
        }
    }

    /// The value of `name`, if present.
    #[must_use]
    pub fn get(&self, name: &str) -> Option<&AttrValue> {
        self.entries.iter().find(|a| a.name == name).map(|a| &a.value)
    }

    /// The number `name`, or an error naming it.
    pub fn number(&self, name: &str) -> Result<f64, String> {
        self.get(name).and_then(AttrValue::as_number).ok_or_else(|| format!("missing number attribute `{name}`"))
    }

    /// The integer `name`, or an error naming it.
    pub fn integer(&self, name: &str) -> Result<i64, String> {
        self.get(name).and_then(AttrValue::as_integer).ok_or_else(|| format!("missing integer attribute `{name}`"))
    }

    /// The boolean `name`, or an error naming it.
    pub fn boolean(&self, name: &str) -> Result<bool, String> {
        self.get(name).and_then(AttrValue::as_bool).ok_or_else(|| format!("missing bool attribute `{name}`"))
    }

    /// The string `name`, or an error naming it.
    pub fn text(&self, name: &str) -> Result<&str, String> {
        self.get(name).and_then(AttrValue::as_text).ok_or_else(|| format!("missing text attribute `{name}`"))
    }

    /// The vector `name`, or an error naming it.
    pub fn vector(&self, name: &str) -> Result<&[f64], String> {
        self.get(name).and_then(AttrValue::as_vector).ok_or_else(|| format!("missing vector attribute `{name}`"))
    }

    /// Completes `given` against `schema`: checks every given attribute, fills
    /// defaults, and orders the result as the schema does. Returns every
    /// problem found, each a sentence naming the attribute.
    pub fn resolve(schema: &[AttrSpec], given: &AttributeSet) -> Result<AttributeSet, Vec<String>> {
        let mut problems = Vec::new();
        for a in given.entries.iter() {
            if !schema.iter().any(|s| s.name == a.name) {
                let known: Vec<&str> = schema.iter().map(|s| s.name.as_str()).collect();
                problems.push(format!(
                    "unknown attribute `{}` (this component accepts: {})",
                    a.name,
                    if known.is_empty() { "none".to_owned() } else { known.join(", ") }
                ));
            }
        }
        let mut out = AttributeSet::new();
        for spec in schema {
            let value = match (given.get(&spec.name), &spec.default) {
                (Some(v), _) => spec.coerce(v),
                (None, ROption::RSome(d)) => d.clone(),
                (None, ROption::RNone) => {
                    problems.push(format!(
                        "missing required attribute `{}` ({}{})",
                        spec.name,
                        spec.ty,
                        if spec.unit.is_empty() { String::new() } else { format!(", {}", spec.unit) }
                    ));
                    continue;
                }
            };
            if let Err(e) = spec.check(&value) {
                problems.push(e);
            }
            out.entries.push(Attribute { name: spec.name.clone(), value });
        }
        if problems.is_empty() { Ok(out) } else { Err(problems) }
    }
}

/// A component's attributes as one typed struct: written by
/// `#[derive(Attributes)]` (see [`derive@crate::Attributes`]), which declares each
/// attribute once, on a field, with its doc comment, unit, range and
/// default. The runtime checks what a manifest gives against
/// [`schema`](Self::schema) before anything is built, so
/// [`from_set`](Self::from_set) only converts.
pub trait Attributes: Sized + Clone + Send + 'static {
    /// Every attribute, in field order.
    fn schema() -> Vec<AttrSpec>;

    /// The struct from a set already checked against the schema (every
    /// attribute present, defaults filled in).
    fn from_set(set: &AttributeSet) -> Result<Self, PluginError>;

    /// Sets the attribute at `index` of the schema (the slow interface,
    /// while running); `value` is already checked against its spec.
    fn set(&mut self, index: usize, value: &AttrValue) -> Result<(), PluginError>;

    /// Checks `given` against the schema, fills the defaults and converts:
    /// what the runtime does before a build, for tests and tools. The error
    /// lists every problem.
    fn parse(given: &AttributeSet) -> Result<Self, PluginError> {
        let set = AttributeSet::resolve(&Self::schema(), given).map_err(|p| PluginError::new(p.join("; ")))?;
        Self::from_set(&set)
    }

    /// Every attribute at its default ([`parse`](Self::parse) of nothing).
    fn defaults() -> Result<Self, PluginError> {
        Self::parse(&AttributeSet::new())
    }
}

/// No attributes.
impl Attributes for () {
    fn schema() -> Vec<AttrSpec> {
        Vec::new()
    }
    fn from_set(_: &AttributeSet) -> Result<Self, PluginError> {
        Ok(())
    }
    fn set(&mut self, index: usize, _: &AttrValue) -> Result<(), PluginError> {
        Err(PluginError::new(format!("no attribute at index {index}: this component has none")))
    }
}

/// A Rust type an attribute field may have, and its attribute type.
pub trait AttrField: Sized {
    /// The attribute type.
    const TYPE: AttrType;
    /// For a vector: its exact length (0: any).
    const LEN: u32 = 0;
    /// The value as an attribute.
    fn to_value(&self) -> AttrValue;
    /// The field from a value of its type; `None` for another type (or an
    /// integer out of this type's range).
    fn from_value(value: &AttrValue) -> Option<Self>;
    /// For an enumerated text attribute: the names it may take.
    #[must_use]
    fn choices() -> Vec<&'static str> {
        Vec::new()
    }
}

impl AttrField for f64 {
    const TYPE: AttrType = AttrType::Number;
    fn to_value(&self) -> AttrValue {
        AttrValue::Number(*self)
    }
    fn from_value(value: &AttrValue) -> Option<Self> {
        value.as_number()
    }
}

macro_rules! integer_field {
    ($($t:ty),*) => {$(
        impl AttrField for $t {
            const TYPE: AttrType = AttrType::Integer;
            fn to_value(&self) -> AttrValue {
                AttrValue::Integer(i64::try_from(*self).unwrap_or(i64::MAX))
            }
            fn from_value(value: &AttrValue) -> Option<Self> {
                value.as_integer().and_then(|v| <$t>::try_from(v).ok())
            }
        }
    )*};
}
integer_field!(i32, i64, u8, u16, u32, u64, usize);

impl AttrField for bool {
    const TYPE: AttrType = AttrType::Bool;
    fn to_value(&self) -> AttrValue {
        AttrValue::Bool(*self)
    }
    fn from_value(value: &AttrValue) -> Option<Self> {
        value.as_bool()
    }
}

impl AttrField for String {
    const TYPE: AttrType = AttrType::Text;
    fn to_value(&self) -> AttrValue {
        AttrValue::Text(self.as_str().into())
    }
    fn from_value(value: &AttrValue) -> Option<Self> {
        value.as_text().map(str::to_owned)
    }
}

impl AttrField for Vec<f64> {
    const TYPE: AttrType = AttrType::Vector;
    fn to_value(&self) -> AttrValue {
        AttrValue::Vector(self.iter().copied().collect())
    }
    fn from_value(value: &AttrValue) -> Option<Self> {
        value.as_vector().map(<[f64]>::to_vec)
    }
}

impl<const N: usize> AttrField for [f64; N] {
    const TYPE: AttrType = AttrType::Vector;
    const LEN: u32 = N as u32;
    fn to_value(&self) -> AttrValue {
        AttrValue::Vector(self.iter().copied().collect())
    }
    fn from_value(value: &AttrValue) -> Option<Self> {
        value.as_vector().and_then(|v| v.try_into().ok())
    }
}

/// An enumerated text attribute: a closed set of names, each a variant of a
/// fieldless enum. Implement it (or use [`choices!`](crate::choices)) and
/// the enum is an [`AttrField`] whose spec lists its choices.
pub trait Choice: Sized + Copy + 'static {
    /// Every variant with its name, in the order listings show them.
    const CHOICES: &'static [(&'static str, Self)];
}

impl<T: Choice + PartialEq> AttrField for T {
    const TYPE: AttrType = AttrType::Text;
    fn to_value(&self) -> AttrValue {
        let name = T::CHOICES.iter().find(|(_, v)| v == self).map_or("", |(n, _)| n);
        AttrValue::Text(name.into())
    }
    fn from_value(value: &AttrValue) -> Option<Self> {
        let text = value.as_text()?;
        T::CHOICES.iter().find(|(n, _)| *n == text).map(|(_, v)| *v)
    }
    fn choices() -> Vec<&'static str> {
        T::CHOICES.iter().map(|(n, _)| *n).collect()
    }
}

/// Declares a fieldless enum as an enumerated text attribute ([`Choice`]):
///
/// ```
/// eima_plugin_api::choices! {
///     /// Which pad a condition watches.
///     pub enum Pad { Left = "left", Right = "right", Both = "both" }
/// }
/// use eima_plugin_api::{AttrField, AttrValue};
/// assert_eq!(Pad::from_value(&AttrValue::Text("both".into())), Some(Pad::Both));
/// assert_eq!(Pad::choices(), ["left", "right", "both"]);
/// ```
#[macro_export]
macro_rules! choices {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident { $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)? }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        $vis enum $name { $($(#[$vmeta])* $variant),+ }

        impl $crate::Choice for $name {
            const CHOICES: &'static [(&'static str, Self)] = &[$(($text, $name::$variant)),+];
        }
    };
}
