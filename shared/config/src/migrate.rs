//! Renamed configuration keys. A key renamed in a release keeps working for that release: on
//! load its value moves to the new name and a warning names the new key. `servo config migrate
//! FILE` rewrites a file with the new names, keeping its comments and layout
//! (`toml_edit`). The next release drops the old name; it is then an unknown key.
//!
//! Renaming a key is one entry in [`RENAMED`] (and the field's new name).

use toml_edit::{DocumentMut, Item, Table};

/// One renamed key, dotted paths from the top of the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rename {
    pub old: &'static str,
    pub new: &'static str,
    /// The release that renamed it.
    pub release: &'static str,
}

/// Every key renamed in this release.
pub const RENAMED: &[Rename] = &[
    Rename {
        old: "logging.telemetry",
        new: "logging.telemetry_csv",
        release: "0.2",
    },
    Rename {
        old: "camera.synthetic.readout_ms",
        new: "camera.readout_ms",
        release: "0.3",
    },
];

/// Why a file cannot be migrated.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MigrateError {
    /// Both the old and the new key are set: which one was meant is not ours to guess.
    Both(Rename),
    /// The new key's place is taken by a value that is not a table.
    NotATable { key: String },
}

impl std::fmt::Display for MigrateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MigrateError::Both(r) => write!(
                f,
                "`{}` and `{}` are both set; `{}` is the old name of `{}` (renamed in {}): keep only `{}`",
                r.old, r.new, r.old, r.new, r.release, r.new
            ),
            MigrateError::NotATable { key } => write!(f, "`{key}` is not a table"),
        }
    }
}

/// The table-like item at `path` (none when a part is missing).
fn table_at<'a>(
    doc: &'a mut DocumentMut,
    path: &[&str],
) -> Option<&'a mut dyn toml_edit::TableLike> {
    let mut t: &mut dyn toml_edit::TableLike = doc.as_table_mut();
    for part in path {
        t = t.get_mut(part)?.as_table_like_mut()?;
    }
    Some(t)
}

/// Moves every old key of `doc` to its new name; returns the renames carried out.
pub fn apply(doc: &mut DocumentMut) -> Result<Vec<Rename>, MigrateError> {
    let mut done = Vec::new();
    for r in RENAMED {
        let old: Vec<&str> = r.old.split('.').collect();
        let new: Vec<&str> = r.new.split('.').collect();
        let (old_leaf, old_parent) = old.split_last().expect("a key has one part at least");
        let (new_leaf, new_parent) = new.split_last().expect("a key has one part at least");
        let has_old = table_at(doc, old_parent).is_some_and(|t| t.contains_key(old_leaf));
        if !has_old {
            continue;
        }
        if table_at(doc, new_parent).is_some_and(|t| t.contains_key(new_leaf)) {
            return Err(MigrateError::Both(*r));
        }
        let value: Item = table_at(doc, old_parent)
            .and_then(|t| t.remove(old_leaf))
            .expect("checked above");
        // Make the new key's tables where they are missing.
        let mut t: &mut dyn toml_edit::TableLike = doc.as_table_mut();
        for (i, part) in new_parent.iter().enumerate() {
            if !t.contains_key(part) {
                let mut table = Table::new();
                table.set_implicit(true);
                t.insert(part, Item::Table(table));
            }
            t = t
                .get_mut(part)
                .and_then(Item::as_table_like_mut)
                .ok_or_else(|| MigrateError::NotATable {
                    key: new_parent[..=i].join("."),
                })?;
        }
        t.insert(new_leaf, value);
        done.push(*r);
    }
    Ok(done)
}

/// The text with its old keys renamed, and the renames; `None` when the text has none (or is
/// not TOML at all: the parser proper reports that, with its position).
pub fn apply_text(text: &str) -> Result<Option<(String, Vec<Rename>)>, MigrateError> {
    let Ok(mut doc) = text.parse::<DocumentMut>() else {
        return Ok(None);
    };
    let done = apply(&mut doc)?;
    Ok((!done.is_empty()).then(|| (doc.to_string(), done)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_old_key_moves_to_its_new_name_and_comments_stay() {
        let text = "# my cell\n[logging]\n# rows per tick\ntelemetry = false\nlevel = \"debug\"\n";
        let (out, done) = apply_text(text).unwrap().unwrap();
        assert_eq!(done, RENAMED[..1]);
        assert!(out.contains("# my cell"), "{out}");
        assert!(out.contains("telemetry_csv = false"), "{out}");
        assert!(!out.contains("telemetry ="), "{out}");
        assert!(out.contains("level = \"debug\""), "{out}");
    }

    #[test]
    fn the_synthetic_cameras_readout_becomes_every_cameras() {
        let text =
            "[camera]\nsource = \"synthetic\"\n\n[camera.synthetic]\nseed = 3\nreadout_ms = 0.8\n";
        let (out, done) = apply_text(text).unwrap().unwrap();
        assert_eq!(done, RENAMED[1..]);
        let doc: DocumentMut = out.parse().unwrap();
        assert_eq!(doc["camera"]["readout_ms"].as_float(), Some(0.8), "{out}");
        assert!(
            doc["camera"]["synthetic"].get("readout_ms").is_none(),
            "{out}"
        );
    }

    #[test]
    fn a_dotted_or_inline_old_key_moves_too() {
        let (out, _) = apply_text("logging = { telemetry = false }\n")
            .unwrap()
            .unwrap();
        assert!(out.contains("telemetry_csv = false"), "{out}");
        let (out, _) = apply_text("logging.telemetry = true\n").unwrap().unwrap();
        assert!(out.contains("telemetry_csv = true"), "{out}");
    }

    #[test]
    fn nothing_to_do_without_old_keys() {
        assert_eq!(
            apply_text("[logging]\ntelemetry_csv = true\n").unwrap(),
            None
        );
        assert_eq!(
            apply_text("not = [toml").unwrap(),
            None,
            "left to the parser"
        );
    }

    #[test]
    fn both_names_at_once_is_refused_with_both_named() {
        let e = apply_text("[logging]\ntelemetry = true\ntelemetry_csv = false\n").unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("`logging.telemetry`") && s.contains("`logging.telemetry_csv`"),
            "{s}"
        );
    }
}
