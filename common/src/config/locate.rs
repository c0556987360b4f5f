//! Maps a byte offset or a dotted field path back to the TOML source, so every error
//! names a line and a field. `toml` reports spans; `toml_edit` keeps every key's span.

use std::ops::Range;

/// The 1-based line of byte `offset` of `src`.
pub(super) fn line_of(src: &str, offset: usize) -> usize {
    src.as_bytes()[..offset.min(src.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// The first `backticked` word of a message (serde names fields that way).
pub(super) fn backticked(msg: &str) -> Option<&str> {
    let a = msg.find('`')?;
    let b = msg[a + 1..].find('`')?;
    Some(&msg[a + 1..a + 1 + b])
}

/// Every key and array element of the document with its byte span, by dotted path.
pub(super) struct Locator {
    entries: Vec<(String, Range<usize>)>,
}

impl Locator {
    pub(super) fn new(src: &str) -> Self {
        let mut entries = Vec::new();
        if let Ok(doc) = toml_edit::Document::parse(src.to_string()) {
            walk_table(doc.as_table(), "", &mut entries);
        }
        Self { entries }
    }

    /// The innermost field whose span holds `offset`.
    pub(super) fn path_at(&self, offset: usize) -> Option<String> {
        self.entries
            .iter()
            .filter(|(_, s)| s.start <= offset && offset < s.end.max(s.start + 1))
            .min_by_key(|(_, s)| s.end - s.start)
            .map(|(p, _)| p.clone())
    }

    /// Line of `path`, or of its nearest present ancestor (a defaulted field has no
    /// line of its own; its table does, if written).
    pub(super) fn line_of_path(&self, path: &str, src: &str) -> Option<usize> {
        let mut p = path.to_string();
        loop {
            if let Some((_, s)) = self.entries.iter().find(|(q, _)| *q == p) {
                return Some(line_of(src, s.start));
            }
            match p.rfind(['.', '[']) {
                Some(i) => p.truncate(i),
                None => return None,
            }
        }
    }
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() { key.to_string() } else { format!("{prefix}.{key}") }
}

fn walk_table(t: &toml_edit::Table, prefix: &str, out: &mut Vec<(String, Range<usize>)>) {
    for (k, item) in t.iter() {
        let path = join(prefix, k);
        let key_span = t.key(k).and_then(|key| key.span());
        walk_item(item, &path, key_span, out);
    }
}

fn walk_item(item: &toml_edit::Item, path: &str, key_span: Option<Range<usize>>, out: &mut Vec<(String, Range<usize>)>) {
    match item {
        toml_edit::Item::Table(t) => {
            if let Some(s) = t.span().or(key_span) {
                out.push((path.to_string(), s));
            }
            walk_table(t, path, out);
        }
        toml_edit::Item::ArrayOfTables(a) => {
            for (i, t) in a.iter().enumerate() {
                let p = format!("{path}[{i}]");
                if let Some(s) = t.span() {
                    out.push((p.clone(), s));
                }
                walk_table(t, &p, out);
            }
        }
        toml_edit::Item::Value(v) => {
            // Key through value: an error on either names this field.
            match (key_span, v.span()) {
                (Some(k), Some(s)) => out.push((path.to_string(), k.start..s.end)),
                (None, Some(s)) | (Some(s), None) => out.push((path.to_string(), s)),
                (None, None) => {}
            }
            walk_value(v, path, out);
        }
        toml_edit::Item::None => {}
    }
}

fn walk_value(v: &toml_edit::Value, path: &str, out: &mut Vec<(String, Range<usize>)>) {
    match v {
        toml_edit::Value::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                let p = format!("{path}[{i}]");
                if let Some(s) = e.span() {
                    out.push((p.clone(), s));
                }
                walk_value(e, &p, out);
            }
        }
        toml_edit::Value::InlineTable(t) => {
            for (k, e) in t.iter() {
                let p = join(path, k);
                let ks = t.key(k).and_then(|key| key.span());
                match (ks, e.span()) {
                    (Some(a), Some(b)) => out.push((p.clone(), a.start..b.end)),
                    (_, Some(b)) => out.push((p.clone(), b)),
                    _ => {}
                }
                walk_value(e, &p, out);
            }
        }
        _ => {}
    }
}
