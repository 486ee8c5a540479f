//! Attribute values and sets in the runtime's text formats (the embodied
//! machine's JSON, the control socket): a value is a JSON number, boolean,
//! string or array of numbers; a set is an object of name → value, in order.
//!
//! A whole number reads as [`AttrValue::Integer`] and a fraction as
//! [`AttrValue::Number`]; [`AttrSpec::coerce`](crate::AttrSpec::coerce)
//! turns either into the type an attribute's schema declares.

use std::fmt;

use serde::{
    Deserialize, Deserializer, Serialize, Serializer,
    de::{self, MapAccess, SeqAccess, Visitor},
    ser::{SerializeMap, SerializeSeq},
};

use crate::{AttrValue, AttributeSet};

/// What every attribute value must be.
const EXPECTED: &str = "a number, a boolean, a string or an array of numbers";

impl Serialize for AttrValue {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AttrValue::Number(x) => s.serialize_f64(*x),
            AttrValue::Integer(i) => s.serialize_i64(*i),
            AttrValue::Bool(b) => s.serialize_bool(*b),
            AttrValue::Text(t) => s.serialize_str(t),
            AttrValue::Vector(xs) => {
                let mut seq = s.serialize_seq(Some(xs.len()))?;
                for x in xs.iter() {
                    seq.serialize_element(x)?;
                }
                seq.end()
            }
        }
    }
}

struct ValueVisitor;

impl<'de> Visitor<'de> for ValueVisitor {
    type Value = AttrValue;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(EXPECTED)
    }

    fn visit_bool<E: de::Error>(self, b: bool) -> Result<AttrValue, E> {
        Ok(AttrValue::Bool(b))
    }

    fn visit_i64<E: de::Error>(self, i: i64) -> Result<AttrValue, E> {
        Ok(AttrValue::Integer(i))
    }

    fn visit_u64<E: de::Error>(self, u: u64) -> Result<AttrValue, E> {
        Ok(i64::try_from(u).map_or(AttrValue::Number(u as f64), AttrValue::Integer))
    }

    fn visit_f64<E: de::Error>(self, x: f64) -> Result<AttrValue, E> {
        Ok(AttrValue::Number(x))
    }

    fn visit_str<E: de::Error>(self, s: &str) -> Result<AttrValue, E> {
        Ok(AttrValue::Text(s.into()))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<AttrValue, A::Error> {
        let mut xs = Vec::with_capacity(seq.size_hint().unwrap_or(0));
        while let Some(x) = seq.next_element::<Number>()? {
            xs.push(x.0);
        }
        Ok(AttrValue::Vector(xs.into()))
    }
}

/// One element of a vector value: any JSON number, with a plain error.
struct Number(f64);

impl<'de> Deserialize<'de> for Number {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Number;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an array of numbers")
            }
            fn visit_i64<E: de::Error>(self, i: i64) -> Result<Number, E> {
                Ok(Number(i as f64))
            }
            fn visit_u64<E: de::Error>(self, u: u64) -> Result<Number, E> {
                Ok(Number(u as f64))
            }
            fn visit_f64<E: de::Error>(self, x: f64) -> Result<Number, E> {
                Ok(Number(x))
            }
        }
        d.deserialize_f64(V)
    }
}

impl<'de> Deserialize<'de> for AttrValue {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ValueVisitor)
    }
}

impl Serialize for AttributeSet {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.entries.len()))?;
        for a in self.entries.iter() {
            map.serialize_entry(a.name.as_str(), &a.value)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for AttributeSet {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = AttributeSet;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an object of attribute name → value")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<AttributeSet, A::Error> {
                let mut set = AttributeSet::new();
                while let Some((name, value)) = map.next_entry::<String, AttrValue>()? {
                    if set.get(&name).is_some() {
                        return Err(de::Error::custom(format_args!("attribute `{name}` is given twice")));
                    }
                    set.set(&name, value);
                }
                Ok(set)
            }
        }
        d.deserialize_map(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_round_trips_through_json_in_order_with_every_type() {
        let set = AttributeSet::new()
            .with("speed", AttrValue::Number(0.25))
            .with("samples", AttrValue::Integer(7))
            .with("guarded", AttrValue::Bool(true))
            .with("mode", AttrValue::Text("slow".into()))
            .with("positions", AttrValue::Vector(vec![0.5, -1.0, 2.0].into()));
        let text = serde_json::to_string(&set).unwrap();
        assert_eq!(text, r#"{"speed":0.25,"samples":7,"guarded":true,"mode":"slow","positions":[0.5,-1.0,2.0]}"#);
        assert_eq!(serde_json::from_str::<AttributeSet>(&text).unwrap(), set);
    }

    #[test]
    fn whole_numbers_read_as_integers_and_vectors_take_any_number() {
        let v: AttrValue = serde_json::from_str("3").unwrap();
        assert_eq!(v, AttrValue::Integer(3));
        let v: AttrValue = serde_json::from_str("[1, 2.5]").unwrap();
        assert_eq!(v, AttrValue::Vector(vec![1.0, 2.5].into()));
    }

    #[test]
    fn other_json_is_refused_with_what_is_expected() {
        for bad in ["null", "{}", r#"[1, "a"]"#] {
            let e = serde_json::from_str::<AttrValue>(bad).unwrap_err().to_string();
            assert!(e.contains("expected a"), "{bad}: {e}");
        }
        let e = serde_json::from_str::<AttributeSet>(r#"{"a": 1, "a": 2}"#).unwrap_err().to_string();
        assert!(e.contains("attribute `a` is given twice"), "{e}");
    }
}
