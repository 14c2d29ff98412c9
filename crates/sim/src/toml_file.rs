//! What the TOML files (airframes, scenarios) share: a parse error reported
//! as the field it is on, and a file's path added to every message, so a bad
//! file reads like any other invalid argument.

use std::path::Path;

use skyhold_control::{Error, FieldViolation, Result};

/// Reads `path` and parses it with `parse`, the path added to every
/// violation; `root` names the field a file that cannot be read is.
pub(crate) fn read<T>(path: &Path, root: &str, parse: impl FnOnce(&str) -> Result<T>) -> Result<T> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::invalid(root, format!("cannot read {}: {e}", path.display())))?;
    parse(&text).map_err(|err| match err {
        Error::InvalidArgument(v) => Error::InvalidArgument(
            v.into_iter()
                .map(|f| {
                    FieldViolation::new(
                        f.field,
                        format!("{} (in {})", f.description, path.display()),
                    )
                })
                .collect(),
        ),
        other => other,
    })
}

/// A parse error as a violation of the key it points at (`root` when it
/// points at no key).
pub(crate) fn parse_error(text: &str, err: &toml::de::Error, root: &str) -> Error {
    let field = err
        .span()
        .map_or_else(|| root.to_string(), |span| key_at(text, span, root));
    Error::invalid(field, err.message().to_string())
}

/// The dotted key path of the TOML line a parse error points at
/// (`[inertia]` then `jx = "x"` gives `inertia.jx`), so a bad value is
/// reported with its field like every other violation.
fn key_at(text: &str, span: std::ops::Range<usize>, root: &str) -> String {
    let mut table = String::new();
    let mut key = String::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim();
        if trimmed.starts_with('[') {
            table = trimmed
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string();
            key.clear();
        } else if let Some((k, _)) = trimmed.split_once('=') {
            key = k.trim().to_string();
        }
        offset += line.len();
        if offset > span.start {
            break;
        }
    }
    match (table.is_empty(), key.is_empty()) {
        (true, true) => root.to_string(),
        (false, true) => table,
        (true, false) => key,
        (false, false) => format!("{table}.{key}"),
    }
}
