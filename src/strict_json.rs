//! JSON as riskplan's inputs take it: an object that names a key twice is
//! an error, never "the last one wins" (serde_json's `Value` and maps keep
//! the last silently, so `{"epsilon": 0.9, "epsilon": 0.1}` would mean 0.1
//! to us and 0.9 to a reader). Every JSON input (maps, geofences, plan
//! files, goal files) is checked here before it is parsed.

use serde::de::{DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use std::fmt;

/// A key given twice in one object.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}, column {column}: the key \"{key}\" appears twice in one object")]
pub struct DuplicateKey {
    /// The key.
    pub key: String,
    /// 1-based line of the second occurrence's end.
    pub line: usize,
    /// 1-based column there.
    pub column: usize,
}

/// Checks that no object in `text` names a key twice. Text that is not
/// JSON passes: the parser that follows says what is wrong with it.
pub fn check_unique_keys(text: &str) -> Result<(), DuplicateKey> {
    let mut de = serde_json::Deserializer::from_str(text);
    match Unique.deserialize(&mut de) {
        Err(e) if e.is_data() => {
            let msg = e.to_string();
            let key = msg.strip_prefix(PREFIX).and_then(|m| m.split('\u{1}').next()).unwrap_or_default();
            Err(DuplicateKey { key: key.to_string(), line: e.line(), column: e.column() })
        }
        _ => Ok(()),
    }
}

/// Marks our own error among serde_json's.
const PREFIX: &str = "duplicate key\u{1}";

/// Walks any JSON value, checking every object's keys.
struct Unique;

impl<'de> DeserializeSeed<'de> for Unique {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Unique {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<(), E> {
        Ok(())
    }
    fn visit_i64<E>(self, _: i64) -> Result<(), E> {
        Ok(())
    }
    fn visit_u64<E>(self, _: u64) -> Result<(), E> {
        Ok(())
    }
    fn visit_f64<E>(self, _: f64) -> Result<(), E> {
        Ok(())
    }
    fn visit_str<E>(self, _: &str) -> Result<(), E> {
        Ok(())
    }
    fn visit_unit<E>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        while seq.next_element_seed(Unique)?.is_some() {}
        Ok(())
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let mut seen = std::collections::HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            if !seen.insert(key.clone()) {
                return Err(serde::de::Error::custom(format!("{PREFIX}{key}\u{1}")));
            }
            map.next_value_seed(Unique)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_twice_in_any_object_is_named_with_its_place() {
        assert_eq!(check_unique_keys(r#"{"a": 1, "b": {"c": [1, {"d": 2}]}}"#), Ok(()));
        let e = check_unique_keys("{\"a\": 1,\n \"b\": [{\"c\": 1, \"c\": 2}]}").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("c", 2));
        let e = check_unique_keys(r#"{"epsilon": 0.9, "epsilon": 0.1}"#).unwrap_err();
        assert_eq!(e.key, "epsilon");
        // The same key in two objects is fine; broken JSON is left to the parser.
        assert_eq!(check_unique_keys(r#"[{"a": 1}, {"a": 2}]"#), Ok(()));
        assert_eq!(check_unique_keys(r#"{"a": "#), Ok(()));
    }
}
