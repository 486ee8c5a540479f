//! Attribute schemas and values. A component declares its attributes (name,
//! type, unit, default, range) so translation can check them before any run;
//! it receives them typed and already checked when it is built.

use std::fmt;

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
    /// `true` or `false`.
    Bool,
    /// A string.
    Text,
    /// A list of finite numbers (a position, a quaternion, waypoints, …).
    Vector,
}

impl AttrType {
    /// The lower-case name used in manifests and listings.
    pub fn name(self) -> &'static str {
        match self {
            AttrType::Number => "number",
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
    /// A boolean.
    Bool(bool),
    /// A string.
    Text(RString),
    /// A list of numbers.
    Vector(RVec<f64>),
}

impl AttrValue {
    /// The type of this value.
    pub fn ty(&self) -> AttrType {
        match self {
            AttrValue::Number(_) => AttrType::Number,
            AttrValue::Bool(_) => AttrType::Bool,
            AttrValue::Text(_) => AttrType::Text,
            AttrValue::Vector(_) => AttrType::Vector,
        }
    }

    /// The number, if this is one.
    pub fn as_number(&self) -> Option<f64> {
        match self {
            AttrValue::Number(v) => Some(*v),
            _ => None,
        }
    }

    /// The boolean, if this is one.
    pub fn as_bool(&self) -> Option<bool> {
        match self {
            AttrValue::Bool(v) => Some(*v),
            _ => None,
        }
    }

    /// The string, if this is one.
    pub fn as_text(&self) -> Option<&str> {
        match self {
            AttrValue::Text(v) => Some(v.as_str()),
            _ => None,
        }
    }

    /// The numbers, if this is a vector.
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

/// An inclusive range for a number, or for every element of a vector.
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
        }
    }

    /// A number attribute.
    pub fn number(name: &str, unit: &str) -> Self {
        Self::new(name, AttrType::Number, unit)
    }

    /// A boolean attribute.
    pub fn boolean(name: &str) -> Self {
        Self::new(name, AttrType::Bool, "")
    }

    /// A text attribute.
    pub fn text(name: &str) -> Self {
        Self::new(name, AttrType::Text, "")
    }

    /// A vector attribute with exactly `len` elements (0 = any).
    pub fn vector(name: &str, unit: &str, len: u32) -> Self {
        let mut s = Self::new(name, AttrType::Vector, unit);
        s.len = len;
        s
    }

    /// A vector attribute whose length is a multiple of `tuple` (e.g. 3 for a
    /// list of positions), possibly empty.
    pub fn vector_of(name: &str, unit: &str, tuple: u32) -> Self {
        let mut s = Self::vector(name, unit, tuple);
        s.len_is_multiple = true;
        s
    }

    /// Sets the documentation sentence.
    pub fn doc(mut self, doc: &str) -> Self {
        self.doc = doc.into();
        self
    }

    /// Sets the default value (making the attribute optional).
    pub fn default_value(mut self, value: AttrValue) -> Self {
        self.default = ROption::RSome(value);
        self
    }

    /// Sets a number default.
    pub fn default_number(self, value: f64) -> Self {
        self.default_value(AttrValue::Number(value))
    }

    /// Sets a vector default.
    pub fn default_vector(self, value: &[f64]) -> Self {
        self.default_value(AttrValue::Vector(value.iter().copied().collect()))
    }

    /// Sets a boolean default.
    pub fn default_bool(self, value: bool) -> Self {
        self.default_value(AttrValue::Bool(value))
    }

    /// Sets the inclusive range.
    pub fn range(mut self, min: f64, max: f64) -> Self {
        self.range = ROption::RSome(AttrRange { min, max });
        self
    }

    /// Checks `value` against this spec; the error says what is wrong in a
    /// sentence that names the attribute.
    pub fn check(&self, value: &AttrValue) -> Result<(), String> {
        if value.ty() != self.ty {
            return Err(format!("attribute `{}` must be a {}, found a {}", self.name, self.ty, value.ty()));
        }
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        let numbers: &[f64] = match value {
            AttrValue::Number(v) => std::slice::from_ref(v),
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
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) an attribute.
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
    pub fn get(&self, name: &str) -> Option<&AttrValue> {
        self.entries.iter().find(|a| a.name == name).map(|a| &a.value)
    }

    /// The number `name`, or an error naming it.
    pub fn number(&self, name: &str) -> Result<f64, String> {
        self.get(name).and_then(AttrValue::as_number).ok_or_else(|| format!("missing number attribute `{name}`"))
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
                (Some(v), _) => v.clone(),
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
