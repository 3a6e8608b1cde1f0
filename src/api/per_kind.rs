//! A value per kind, as a JSON object keyed by kind name in the study's kind order.

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::marker::PhantomData;

#[derive(Debug, Clone, PartialEq, Default)]
pub struct PerKind<T>(pub Vec<(String, T)>);

impl<T> PerKind<T> {
    /// Pairs the study's kind names with one value each.
    pub fn new<'a>(kinds: impl IntoIterator<Item = &'a String>, values: impl IntoIterator<Item = T>) -> Self {
        PerKind(kinds.into_iter().cloned().zip(values).collect())
    }

    pub fn get(&self, kind: &str) -> Option<&T> {
        self.0.iter().find(|(k, _)| k == kind).map(|(_, v)| v)
    }

    pub fn iter(&self) -> impl Iterator<Item = (&str, &T)> {
        self.0.iter().map(|(k, v)| (k.as_str(), v))
    }
}

impl<T: Serialize> Serialize for PerKind<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for PerKind<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Entries<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for Entries<T> {
            type Value = PerKind<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an object keyed by kind name")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<PerKind<T>, A::Error> {
                let mut out = Vec::new();
                while let Some(e) = a.next_entry()? {
                    out.push(e);
                }
                Ok(PerKind(out))
            }
        }
        d.deserialize_map(Entries(PhantomData))
    }
}
