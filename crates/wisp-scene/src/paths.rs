//! Which files a scene may name. A scene reads (and writes its cache) only
//! inside its own folder, so a scene handed over from elsewhere cannot read
//! `/etc/…` or `../../secrets`, and a scene folder stays self-contained and
//! portable. `"allow_outside_paths": true` lifts the rule for one scene.
//!
//! The check of the scene's fields is lexical: absolute paths and `..` that
//! climbs above the folder are refused. When a file is read, where it really
//! leads is checked too ([`link_escape`]): a symbolic link inside the folder
//! may point elsewhere inside it, not to `/dev/zero` or `~/.ssh`.

use crate::error::SceneError;
use crate::types::Scene;
use serde_json::Value;
use std::path::{Component, Path, PathBuf};

/// The scene's fields that hold file paths (as their last JSON key).
const PATH_KEYS: [&str; 5] = ["path", "font", "file", "points", "dir"];

/// Why `path` leaves the folder it is relative to, or `None` when it stays inside.
pub(crate) fn escapes(path: &Path) -> Option<&'static str> {
    let mut depth: i64 = 0;
    for c in path.components() {
        match c {
            Component::Prefix(_) | Component::RootDir => return Some("it is an absolute path"),
            Component::ParentDir => {
                depth -= 1;
                if depth < 0 {
                    return Some("its `..` climbs above the scene's folder");
                }
            }
            Component::CurDir => {}
            Component::Normal(_) => depth += 1,
        }
    }
    None
}

/// Where `path` really leads (links resolved) when that is outside `folder`
/// (links resolved too); `None` when it stays inside, or when either cannot
/// be resolved (a missing file is the reader's error to report).
pub(crate) fn link_escape(folder: &Path, path: &Path) -> Option<PathBuf> {
    let root = folder.canonicalize().ok()?;
    let real = path.canonicalize().ok()?;
    (!real.starts_with(&root)).then_some(real)
}

/// Whether a URI found inside a referenced file (an OBJ's `mtllib`, a glTF
/// buffer) stays beside that file: relative, no scheme, no `..` above it.
pub(crate) fn inner_reference_ok(uri: &str) -> bool {
    !uri.contains("://") && !uri.starts_with("file:") && escapes(Path::new(uri)).is_none()
}

/// Check every path of the scene against the folder rule; an offending path
/// is an error at its JSON path (the first in a fixed order: keys
/// alphabetically, arrays in order).
pub(crate) fn check(scene: &Scene) -> Result<(), SceneError> {
    if scene.allow_outside_paths {
        return Ok(());
    }
    // The serialized scene has the file's shape, so the walk yields the same
    // JSON paths the parser reports (`keyframes[0].boundary.shape.mesh.path`).
    let value = serde_json::to_value(scene).unwrap_or(Value::Null);
    walk(&value, &mut String::new())
}

fn walk(v: &Value, at: &mut String) -> Result<(), SceneError> {
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                let len = at.len();
                if !at.is_empty() {
                    at.push('.');
                }
                at.push_str(k);
                if let (true, Value::String(s)) = (PATH_KEYS.contains(&k.as_str()), child) {
                    if let Some(why) = escapes(Path::new(s)) {
                        return Err(SceneError::invalid(
                            at.clone(),
                            format!(
                                "{s:?} is outside the scene's folder ({why}); scenes read and \
                                 write only inside their folder unless they set \
                                 \"allow_outside_paths\": true"
                            ),
                        ));
                    }
                }
                walk(child, at)?;
                at.truncate(len);
            }
        }
        Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                let len = at.len();
                at.push_str(&format!("[{i}]"));
                walk(child, at)?;
                at.truncate(len);
            }
        }
        _ => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lexical_rule() {
        for ok in [
            "a.obj",
            "./a.obj",
            "assets/a.obj",
            "assets/../b.obj",
            "a/b/../../c",
        ] {
            assert_eq!(escapes(Path::new(ok)), None, "{ok}");
        }
        for bad in ["/etc/passwd", "../a.obj", "a/../../b", "./../a"] {
            assert!(escapes(Path::new(bad)).is_some(), "{bad}");
        }
        assert!(inner_reference_ok("buffer.bin"));
        assert!(!inner_reference_ok("../buffer.bin"));
        assert!(!inner_reference_ok("/dev/zero"));
        assert!(!inner_reference_ok("file:///dev/zero"));
    }

    #[test]
    fn links_are_followed_only_inside_the_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let folder = tmp.path().join("scene");
        std::fs::create_dir_all(folder.join("assets")).unwrap();
        std::fs::write(folder.join("assets/a.obj"), b"v 0 0 0").unwrap();
        std::fs::write(tmp.path().join("secret"), b"x").unwrap();
        let inside = folder.join("b.obj");
        std::os::unix::fs::symlink(folder.join("assets/a.obj"), &inside).unwrap();
        let outside = folder.join("c.obj");
        std::os::unix::fs::symlink(tmp.path().join("secret"), &outside).unwrap();
        let dev = folder.join("d.obj");
        std::os::unix::fs::symlink("/dev/zero", &dev).unwrap();
        assert_eq!(link_escape(&folder, &inside), None);
        assert_eq!(link_escape(&folder, &folder.join("missing.obj")), None);
        let real = tmp.path().join("secret").canonicalize().unwrap();
        assert_eq!(link_escape(&folder, &outside), Some(real));
        assert_eq!(link_escape(&folder, &dev), Some(PathBuf::from("/dev/zero")));
    }
}
