//! Test helpers shared by this crate's tests and wisp-export's (not part of
//! the API).

use std::path::Path;
use std::process::Command;

/// Runs `script` with Debian's python3-openvdb (`python -c script args…`)
/// through the system interpreter (a pyenv or venv `python3` first on PATH
/// does not see it) and returns its standard output; panics with the fix
/// when pyopenvdb is absent, and with the script's stderr when it fails.
pub fn pyopenvdb(script: &str, args: &[&Path]) -> String {
    let python = ["/usr/bin/python3", "python3"]
        .into_iter()
        .find(|p| {
            Command::new(p)
                .args(["-c", "import pyopenvdb"])
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .unwrap_or_else(|| {
            panic!("pyopenvdb not importable: run scripts/install-vdb-deps.sh (python3-openvdb)")
        });
    let out = Command::new(python)
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python}: {e}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}
