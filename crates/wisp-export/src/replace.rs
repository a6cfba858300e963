//! What a new cache may replace: nothing, an empty folder, or a wisp cache
//! holding only what wisp wrote into it — so `--out ~/Documents` cannot
//! delete documents, and a re-run does not delete the renders or notes
//! someone put into the cache — and never one of the command's inputs.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::manifest::{FORMAT_NAME, MANIFEST_FILE};
use crate::ExportError;

/// The entries a wisp cache's manifest accounts for.
enum Owned {
    /// Its `files` list (wisp 0.2 and later).
    Listed(BTreeSet<String>),
    /// A cache of an earlier wisp, without the list: files whose names its
    /// formats' patterns begin (`frame_`, `pov_`, `usd_` …), the plain file
    /// names its formats record (the USD stage) and `shard.json`.
    Legacy {
        exact: BTreeSet<String>,
        prefixes: Vec<String>,
    },
}

impl Owned {
    fn owns(&self, name: &str, is_file: bool) -> bool {
        match self {
            Owned::Listed(names) => names.contains(name),
            Owned::Legacy { exact, prefixes } => {
                is_file && (exact.contains(name) || prefixes.iter().any(|p| name.starts_with(p)))
            }
        }
    }
}

/// Refuses to replace `dir` unless it is absent, empty, or a wisp cache
/// holding nothing its manifest does not account for (naming the first
/// such entry).
///
/// # Errors
/// [`ExportError::InvalidInput`] saying why, or the file system's error.
pub(crate) fn check_replaceable(dir: &Path) -> Result<(), ExportError> {
    let meta = match std::fs::symlink_metadata(dir) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(ExportError::io(dir, e)),
    };
    let refuse = |why: String| {
        Err(ExportError::InvalidInput(format!(
            "{}: {why}",
            dir.display()
        )))
    };
    if meta.file_type().is_symlink() {
        // Renaming onto the link would replace the link, not the folder.
        let to = std::fs::read_link(dir).map_err(|e| ExportError::io(dir, e))?;
        return refuse(format!(
            "is a symbolic link (to {}); give the folder it points to as the output",
            to.display()
        ));
    }
    if !meta.is_dir() {
        return refuse("exists and is not a folder; refusing to replace it with a cache".into());
    }
    let names = entry_names(dir)?;
    if names.is_empty() {
        return Ok(());
    }
    let Some(owned) = owned(dir) else {
        return refuse(
            "exists and is not a wisp cache (no wisp manifest.json); refusing to replace it".into(),
        );
    };
    let foreign: Vec<&String> = names
        .iter()
        .filter(|n| {
            let is_file = std::fs::symlink_metadata(dir.join(n)).is_ok_and(|m| m.is_file());
            n.as_str() != MANIFEST_FILE && !owned.owns(n, is_file)
        })
        .collect();
    let Some(first) = foreign.first() else {
        return Ok(());
    };
    let more = match foreign.len() {
        1 => String::new(),
        n => format!(" and {} more", n - 1),
    };
    let what = if foreign.len() == 1 {
        "a file"
    } else {
        "files"
    };
    refuse(format!(
        "a wisp cache that also holds {what} it did not write (\"{first}\"{more}); refusing to \
         replace it: move them out or choose another output folder"
    ))
}

/// The names in folder `dir`, sorted.
pub(crate) fn entry_names(dir: &Path) -> Result<Vec<String>, ExportError> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| ExportError::io(dir, e))? {
        let entry = entry.map_err(|e| ExportError::io(dir, e))?;
        names.push(entry.file_name().to_string_lossy().into_owned());
    }
    names.sort();
    Ok(names)
}

/// What the wisp manifest in `dir` accounts for; `None` without one.
fn owned(dir: &Path) -> Option<Owned> {
    // A manifest is JSON like a scene: the same cap.
    let path = dir.join(MANIFEST_FILE);
    let bytes = wisp_io::input::read_regular(&path, wisp_io::input::MAX_SCENE_BYTES).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
    if v.get("format").and_then(|f| f.as_str()) != Some(FORMAT_NAME) {
        return None;
    }
    if let Some(files) = v.get("files").and_then(|f| f.as_array()) {
        let names = files.iter().filter_map(|f| f.as_str().map(String::from));
        return Some(Owned::Listed(names.collect()));
    }
    let mut exact: BTreeSet<String> = BTreeSet::from(["shard.json".to_string()]);
    let mut prefixes = Vec::new();
    let formats = v.get("formats").and_then(|f| f.as_object());
    let values = formats.into_iter().flat_map(|m| m.values());
    let strings = values
        .filter_map(|f| f.as_object())
        .flat_map(|f| f.values().filter_map(|x| x.as_str()));
    for s in strings.filter(|s| !s.contains(['/', '\\']) && !s.starts_with('.')) {
        match s.split_once('%') {
            Some((p, _)) if !p.is_empty() => prefixes.push(p.to_string()),
            Some(_) => {}
            None => {
                exact.insert(s.to_string());
            }
        }
    }
    Some(Owned::Legacy { exact, prefixes })
}

/// Refuses an output folder `out` that is one of the command's `inputs`
/// or, when the command replaces `out` whole (`replaces`), holds one:
/// replacing it would delete what is being read (`wisp merge s0 s1 --out
/// s1`, `wisp convert A --out A`). Paths are compared after resolving
/// links; an `out` that does not exist yet is no input.
///
/// # Errors
/// [`ExportError::InvalidInput`] naming `out` and the input.
pub fn check_not_input(out: &Path, inputs: &[PathBuf], replaces: bool) -> Result<(), ExportError> {
    let Ok(real_out) = out.canonicalize() else {
        return Ok(());
    };
    for input in inputs {
        let Ok(real) = input.canonicalize() else {
            continue;
        };
        if real == real_out || (replaces && real.starts_with(&real_out)) {
            let what = if real == real_out { "is" } else { "holds" };
            return Err(ExportError::InvalidInput(format!(
                "--out {}: {what} {}, an input of this command; refusing to replace it: \
                 write the new cache elsewhere",
                out.display(),
                input.display()
            )));
        }
    }
    Ok(())
}
