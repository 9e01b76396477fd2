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

/// Why [`object_entries`] refused a text.
#[derive(Debug)]
pub enum ObjectError {
    /// Not JSON, or not an object (`is_data()` for the latter).
    Json(serde_json::Error),
    /// A key given twice.
    Duplicate(DuplicateKey),
}

/// The entries of the JSON object `text` in order, each value kept as raw
/// text for the caller to parse (or stream) itself, refusing a key given
/// twice at the top and inside every value except those named in
/// `streamed` (large values the caller reads with a parser of its own, so
/// that they are not walked twice).
pub fn object_entries<'a>(
    text: &'a str,
    streamed: &[&str],
) -> Result<Vec<(String, &'a serde_json::value::RawValue)>, ObjectError> {
    let Entries(entries) = serde_json::from_str(text).map_err(ObjectError::Json)?;
    // Line and column (1-based) where `part`, a slice of `text`, begins.
    let place = |part: &str| {
        let before = &text[..part.as_ptr() as usize - text.as_ptr() as usize];
        let line = before.matches('\n').count() + 1;
        (line, before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1)
    };
    let mut seen = std::collections::HashSet::new();
    for (key, value) in &entries {
        if !seen.insert(key.as_str()) {
            let (line, column) = place(value.get());
            return Err(ObjectError::Duplicate(DuplicateKey { key: key.clone(), line, column }));
        }
        if !streamed.contains(&key.as_str()) {
            check_unique_keys(value.get()).map_err(|e| {
                let (line, column) = place(value.get());
                ObjectError::Duplicate(DuplicateKey {
                    key: e.key,
                    line: line + e.line - 1,
                    column: if e.line == 1 { column + e.column - 1 } else { e.column },
                })
            })?;
        }
    }
    Ok(entries)
}

/// A JSON object's entries, values raw.
struct Entries<'a>(Vec<(String, &'a serde_json::value::RawValue)>);

impl<'de> serde::Deserialize<'de> for Entries<'de> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Entries<'de>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Entries<'de>, A::Error> {
                let mut out = Vec::new();
                while let Some(entry) = map.next_entry()? {
                    out.push(entry);
                }
                Ok(Entries(out))
            }
        }
        d.deserialize_map(V)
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

    #[test]
    fn object_entries_place_a_key_given_twice_at_the_top_or_inside_and_skip_streamed_values() {
        let e = |text: &str, streamed: &[&str]| match object_entries(text, streamed) {
            Err(ObjectError::Duplicate(d)) => Some((d.key, d.line)),
            Ok(_) => None,
            Err(ObjectError::Json(j)) => panic!("{j}"),
        };
        assert_eq!(e("{\"a\": 1,\n \"a\": 2}", &[]), Some(("a".into(), 2)));
        assert_eq!(e("{\"a\": 1,\n \"b\": {\n\"c\": 1, \"c\": 2}}", &[]), Some(("c".into(), 3)));
        assert_eq!(e(r#"{"big": [{"c": 1, "c": 2}]}"#, &["big"]), None, "a streamed value is its reader's");
        let ok = object_entries(r#"{"a": 1, "b": [2]}"#, &[]).unwrap();
        assert_eq!(ok.iter().map(|(k, v)| (k.as_str(), v.get())).collect::<Vec<_>>(), [("a", "1"), ("b", "[2]")]);
        assert!(matches!(object_entries("[1]", &[]), Err(ObjectError::Json(j)) if j.is_data()));
    }
}
