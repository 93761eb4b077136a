//! Reading a world file: the TOML text to a checked [`World`], with every error naming the
//! file, the line and the key.
//!
//! - here: [`parse`] (TOML, then serde into the file's tables, then conversion and the
//!   checks) and the key paths ([`KeyPath`]) errors are named and located by;
//! - [`raw`]: the file's tables as serde structures, as they are written;
//! - [`convert`](mod@convert): those tables to the model (shapes, defaults, walkers);
//! - [`validate`](mod@validate): the range and consistency checks of every value.

use std::fmt;
use std::ops::Range;
use std::path::Path;

use agv_config::diag::{line_of, one_line};
use toml::de::{DeTable, DeValue};

use super::{World, WorldError};

mod convert;
mod raw;
#[cfg(test)]
mod tests;
mod validate;

use convert::convert;
use raw::RawWorld;
pub(super) use validate::validate;

/// One step of a key path.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Seg {
    /// A table key.
    Key(String),
    /// An array index.
    Index(usize),
}

/// A key path in the file's notation (`slip.patch[0].slip`).
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct KeyPath(pub(super) Vec<Seg>);

impl KeyPath {
    pub(super) fn root(key: &str) -> Self {
        KeyPath(vec![Seg::Key(key.to_string())])
    }
    pub(super) fn key(&self, key: &str) -> Self {
        let mut p = self.clone();
        p.0.push(Seg::Key(key.to_string()));
        p
    }
    pub(super) fn idx(&self, i: usize) -> Self {
        let mut p = self.clone();
        p.0.push(Seg::Index(i));
        p
    }
}

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            match s {
                Seg::Key(k) if i == 0 => write!(f, "{k}")?,
                Seg::Key(k) => write!(f, ".{k}")?,
                Seg::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

pub(super) type Invalid = (KeyPath, String);

/// The span of the deepest node of `path` that exists in the document: the key's span
/// for a table key, the element's span for an array index.
fn locate(doc: &DeTable<'_>, path: &KeyPath) -> Option<Range<usize>> {
    let mut table = Some(doc);
    let mut array: Option<&[toml::Spanned<DeValue<'_>>]> = None;
    let mut best = None;
    for seg in &path.0 {
        let value = match seg {
            Seg::Key(k) => {
                let Some(t) = table else { break };
                let Some((ks, v)) = t.iter().find(|(ks, _)| ks.get_ref().as_ref() == k.as_str())
                else {
                    break;
                };
                best = Some(ks.span());
                v
            }
            Seg::Index(i) => {
                let Some(a) = array else { break };
                let Some(v) = a.get(*i) else { break };
                best = Some(v.span());
                v
            }
        };
        table = None;
        array = None;
        match value.get_ref() {
            DeValue::Table(t) => table = Some(t),
            DeValue::Array(a) => array = Some(a),
            _ => {}
        }
    }
    best
}

pub(super) fn parse(text: &str, path: &Path) -> Result<World, WorldError> {
    let file = path.to_path_buf();
    let doc = DeTable::parse(text).map_err(|e| WorldError::Syntax {
        file: file.clone(),
        line: e.span().map(|s| line_of(text, s.start)),
        message: one_line(e.message()),
    })?;
    let line_at = |key: &KeyPath| locate(doc.get_ref(), key).map(|s| line_of(text, s.start));
    let de = toml::Deserializer::parse(text).map_err(|e| WorldError::Syntax {
        file: file.clone(),
        line: e.span().map(|s| line_of(text, s.start)),
        message: one_line(e.message()),
    })?;
    let raw: RawWorld = serde_path_to_error::deserialize(de).map_err(|e| {
        let mut key = KeyPath(
            e.path()
                .iter()
                .filter_map(|s| match s {
                    serde_path_to_error::Segment::Seq { index } => Some(Seg::Index(*index)),
                    serde_path_to_error::Segment::Map { key } => Some(Seg::Key(key.clone())),
                    serde_path_to_error::Segment::Enum { variant } => {
                        Some(Seg::Key(variant.clone()))
                    }
                    serde_path_to_error::Segment::Unknown => None,
                })
                .collect(),
        );
        let inner = e.into_inner();
        let message = one_line(inner.message());
        let mut line = None;
        // serde names a missing or unknown key only in the message: put it in the path.
        let named = message
            .strip_prefix("missing field `")
            .map(|m| (m, true))
            .or_else(|| message.strip_prefix("unknown field `").map(|m| (m, false)));
        if let Some((rest, missing)) = named
            && let Some(name) = rest.split('`').next()
        {
            let container = key.clone();
            if key.0.last() != Some(&Seg::Key(name.to_string())) {
                key.0.push(Seg::Key(name.to_string()));
            }
            // A missing key is located at its table; an unknown one at itself.
            line = if missing {
                line_at(&container)
            } else {
                line_at(&key)
            };
        }
        let line = line
            .or_else(|| inner.span().map(|s| line_of(text, s.start)))
            .or_else(|| line_at(&key));
        WorldError::Schema {
            file: file.clone(),
            line,
            key: key.to_string(),
            message,
        }
    })?;
    let invalid = |(key, message): Invalid| WorldError::Invalid {
        file: file.clone(),
        line: line_at(&key),
        key: key.to_string(),
        message,
    };
    let world = convert(raw, path).map_err(invalid)?;
    validate(&world).map_err(invalid)?;
    Ok(world)
}
