//! Helpers shared by the CLI's end-to-end tests (each module uses some).
#![allow(clippy::unwrap_used)]
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `samples/NAME.json` of the repository.
pub fn sample(name: &str) -> PathBuf {
    root().join(format!("samples/{name}.json"))
}

/// The `wisp` binary under test as a command, not started yet.
pub fn wisp_command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_wisp"));
    c.args(args);
    c
}

/// Run the `wisp` binary under test.
pub fn wisp(args: &[&str]) -> std::process::Output {
    wisp_command(args).output().expect("run wisp")
}

/// Run `wisp` with extra environment variables.
pub fn wisp_env(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = wisp_command(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run wisp")
}

/// The arguments `run SCENE --out OUT`, then `extra`.
pub fn run_args<'a>(scene: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["run", s(scene), "--out", s(out)];
    args.extend_from_slice(extra);
    args
}

/// Stderr as text.
pub fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Run `wisp` and require success; returns its stderr.
pub fn ok(args: &[&str]) -> String {
    let o = wisp(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "wisp {args:?} failed: {err}");
    err
}

/// A path as a `&str` argument.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

/// Every file of a folder, by name, with its bytes, sorted by name.
pub fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .expect("read the folder")
        .map(|e| {
            let e = e.expect("a folder entry");
            (
                e.file_name().into_string().expect("a UTF-8 name"),
                std::fs::read(e.path()).expect("read a file"),
            )
        })
        .collect();
    v.sort();
    v
}

/// The two folders hold the same files with the same bytes.
pub fn assert_same_files(got: &Path, want: &Path, what: &str) {
    let (a, b) = (files(got), files(want));
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b), "{what}: file lists");
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{what}: {name} differs");
    }
}

/// A 1 MiB tmpfs mounted at `dir` (created), unmounted when dropped.
pub struct SmallTmpfs(pub PathBuf);

impl SmallTmpfs {
    /// Mounts it, or `None` where that is not allowed (not root); the
    /// caller then says the test was skipped.
    pub fn mount(dir: &Path) -> Option<Self> {
        std::fs::create_dir_all(dir).expect("mkdir");
        let mounted = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=1m", "tmpfs"])
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        mounted.then(|| Self(dir.to_path_buf()))
    }

    /// [`SmallTmpfs::mount`], saying on stderr that the test is skipped
    /// when it cannot be mounted.
    pub fn mount_or_skip(dir: &Path) -> Option<Self> {
        let mounted = Self::mount(dir);
        if mounted.is_none() {
            eprintln!("skipped: cannot mount a tmpfs here (not root?)");
        }
        mounted
    }
}

impl Drop for SmallTmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Run `wisp`, require exit 2 (bad input); returns its stderr.
pub fn refused(args: &[&str]) -> String {
    let o = wisp(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "wisp {args:?}: {err}");
    err
}
