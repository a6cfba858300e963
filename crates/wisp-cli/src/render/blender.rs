//! `wisp render --engine blender`: the embedded addon's `render.py` under
//! Blender (or a Python with bpy), in an environment that no other Python on
//! the machine can leak into, with its progress read from its output.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use wisp_export::pov::shot;
use wisp_export::Manifest;

use super::camera::View;
use super::{addon::ADDON, progress, RenderArgs, ScratchDir};
use crate::error::CliError;
use crate::tools::find_on_path;

/// The only `PATH` Blender gets: a pyenv, conda or venv `bin` first on the
/// user's PATH makes Debian's Blender load that Python's standard library.
const CLEAN_PATH: &str = "/usr/bin:/bin";

/// Variables passed through to Blender; every other one (PYTHONHOME,
/// PYTHONPATH, VIRTUAL_ENV, CONDA_PREFIX, ...) is dropped.
const KEPT_VARIABLES: &[&str] = &[
    "HOME", "USER", "LOGNAME", "TMPDIR", "LANG", "LC_ALL", "LC_CTYPE", "TZ",
];

/// A Blender to run: the executable (`-b -P script --`) or a Python with bpy.
enum BlenderRunner {
    Executable(PathBuf),
    Python(PathBuf),
}

fn find_blender(explicit: Option<&Path>) -> Option<BlenderRunner> {
    let classify = |p: PathBuf| {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        if name.starts_with("python") {
            BlenderRunner::Python(p)
        } else {
            BlenderRunner::Executable(p)
        }
    };
    if let Some(p) = explicit {
        return Some(classify(p.to_path_buf()));
    }
    if let Some(p) = std::env::var_os("WISP_BLENDER") {
        return Some(classify(PathBuf::from(p)));
    }
    if let Some(p) = find_on_path("blender") {
        return Some(BlenderRunner::Executable(p));
    }
    // The bpy virtual environments scripts/blender/install.sh makes.
    let tools = std::env::var_os("WISP_TOOLS")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/wisp-tools")))?;
    ["bpy-4.5", "bpy-5.0"]
        .iter()
        .map(|v| tools.join(v).join("bin/python"))
        .find(|p| p.is_file())
        .map(BlenderRunner::Python)
}

fn vec3(v: wisp_core::Vec3) -> String {
    format!("{},{},{}", v.x, v.y, v.z)
}

/// `render.py`'s arguments for this call.
fn script_args(
    dir: &Path,
    manifest: &Manifest,
    view: &View,
    (first, last): (u32, u32),
    out: &Path,
    opts: &RenderArgs,
) -> Vec<String> {
    let (lo, hi) = view.framed;
    let radius = shot::smoke_radius(manifest.particle_count, lo, hi);
    let mut args: Vec<String> = vec![
        "--cache".into(),
        dir.to_string_lossy().into_owned(),
        "--out".into(),
        out.to_string_lossy().into_owned(),
        "--frames".into(),
        format!("{first}..{last}"),
        "--size".into(),
        format!("{}x{}", opts.size.0, opts.size.1),
        "--samples".into(),
        opts.samples.to_string(),
        "--look".into(),
        opts.chosen_look().name().into(),
        "--smoke-radius".into(),
        radius.to_string(),
        "--smoke-extinction".into(),
        shot::smoke_extinction(manifest.particle_count, lo, hi, radius).to_string(),
    ];
    match &opts.camera_from {
        Some(from) => args.extend(["--camera-from".into(), from.clone()]),
        // `--eye=-1,..`: argparse takes a separate "-1,.." for an option.
        None => args.extend([
            format!("--eye={}", vec3(view.camera.eye)),
            format!("--look-at={}", vec3(view.camera.look_at)),
            format!("--fov={}", view.camera.fov_degrees),
        ]),
    }
    if let Some(s) = opts.motion_blur {
        args.extend(["--motion-blur".into(), s.to_string()]);
    }
    args
}

/// Checks `--camera-from FILE.blend[:OBJECT]` names a file.
fn check_camera_from(from: &str) -> Result<(), CliError> {
    let file = match from.rsplit_once(':') {
        Some((f, _)) if f.ends_with(".blend") => f,
        _ => from,
    };
    if Path::new(file).is_file() {
        return Ok(());
    }
    Err(CliError::user(format!(
        "--camera-from {from}: {file} is not a file"
    )))
}

/// Renders frames `first..=last` of the cache `dir` into `out`.
pub(super) fn render(
    dir: &Path,
    manifest: &Manifest,
    view: &View,
    frames: (u32, u32),
    out: &Path,
    opts: &RenderArgs,
) -> Result<(), CliError> {
    if let Some(from) = &opts.camera_from {
        check_camera_from(from)?;
    }
    let runner = find_blender(opts.blender.as_deref()).ok_or_else(|| {
        CliError::user(
            "Blender not found: install it with scripts/blender/install.sh (Debian's blender \
             and the bpy wheels), put it on PATH, set WISP_BLENDER, or pass --blender",
        )
    })?;
    let addon_parent = ScratchDir::new("addon")?;
    let package = addon_parent.path().join("wisp_blender");
    std::fs::create_dir_all(&package)
        .map_err(|e| CliError::internal(format!("{}: {e}", package.display())))?;
    for (name, text) in ADDON {
        std::fs::write(package.join(name), text)
            .map_err(|e| CliError::internal(format!("{}: {e}", package.display())))?;
    }
    let script = package.join("render.py");
    let mut cmd = match &runner {
        BlenderRunner::Executable(b) => {
            let mut c = Command::new(b);
            c.args(["-b", "--factory-startup", "--python-exit-code", "1", "-P"])
                .arg(&script)
                .arg("--");
            c
        }
        BlenderRunner::Python(p) => {
            let mut c = Command::new(p);
            c.arg(&script);
            c
        }
    };
    cmd.args(script_args(dir, manifest, view, frames, out, opts));
    isolate(&mut cmd);
    let count = u64::from(frames.1 - frames.0 + 1);
    let (code, stdout, stderr) = run_with_progress(cmd, count)?;
    if code == Some(0) {
        return Ok(());
    }
    let msg = format!(
        "Blender render of {} failed: {}",
        dir.display(),
        failure_line(&stderr, &stdout, code == Some(2))
    );
    Err(if code == Some(2) {
        CliError::user(msg)
    } else {
        CliError::internal(msg)
    })
}

/// An environment no foreign Python can leak into: [`CLEAN_PATH`], the
/// [`KEPT_VARIABLES`], and no user site-packages.
fn isolate(cmd: &mut Command) {
    cmd.env_clear();
    for key in KEPT_VARIABLES {
        if let Some(v) = std::env::var_os(key) {
            cmd.env(key, v);
        }
    }
    cmd.env("PATH", CLEAN_PATH).env("PYTHONNOUSERSITE", "1");
}

/// Runs `cmd`, ticking a progress bar at each "render.py: wrote" line;
/// returns its exit code and everything it printed.
fn run_with_progress(
    mut cmd: Command,
    frames: u64,
) -> Result<(Option<i32>, String, String), CliError> {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| CliError::user(format!("running Blender: {e}")))?;
    let mut err_pipe = child.stderr.take();
    let stderr_reader = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(p) = err_pipe.as_mut() {
            let _ = p.read_to_string(&mut s);
        }
        s
    });
    let bar = progress(frames, "blender");
    let mut stdout = String::new();
    if let Some(out) = child.stdout.take() {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if line.starts_with("render.py: wrote") {
                bar.inc(1);
            }
            stdout.push_str(&line);
            stdout.push('\n');
        }
    }
    bar.finish_and_clear();
    let status = child
        .wait()
        .map_err(|e| CliError::internal(format!("waiting for Blender: {e}")))?;
    let stderr = stderr_reader.join().unwrap_or_default();
    Ok((status.code(), stdout, stderr))
}

/// The line that says why Blender failed: render.py's own message for bad
/// input, else Python's error line (`ModuleNotFoundError: ...`), else the
/// last line printed.
fn failure_line<'a>(stderr: &'a str, stdout: &'a str, user: bool) -> &'a str {
    let lines = || stderr.lines().chain(stdout.lines()).map(str::trim);
    let ours = || lines().rev().find(|l| l.starts_with("render.py:"));
    let python = || lines().rev().find(|l| is_python_error(l));
    let found = if user {
        ours().or_else(python)
    } else {
        python().or_else(ours)
    };
    found
        .or_else(|| lines().rev().find(|l| !l.is_empty()))
        .unwrap_or("no message")
}

/// `SomethingError: ...` or `package.SomeException: ...` (not Blender's
/// own `Error: script failed, ...`).
fn is_python_error(line: &str) -> bool {
    let Some((head, _)) = line.split_once(": ") else {
        return false;
    };
    head != "Error"
        && head
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.')
        && (head.ends_with("Error") || head.ends_with("Exception"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_python_error_line_is_reported() {
        let stderr = "Traceback (most recent call last):\n  File \"render.py\", line 3\n\
                      ModuleNotFoundError: No module named 'numpy'\n";
        let stdout = "Blender 3.4.1\nError: script failed, file: '/tmp/x/render.py', exiting.\n";
        assert_eq!(
            failure_line(stderr, stdout, false),
            "ModuleNotFoundError: No module named 'numpy'"
        );
        let bad = "render.py: --frames 5..9 is outside the cache's 1..2\n";
        assert_eq!(failure_line(bad, "", true), bad.trim());
        assert_eq!(failure_line("", "last words\n\n", false), "last words");
        assert!(!is_python_error("Error: script failed, file: x"));
        assert!(is_python_error("bpy.types.SomeException: x"));
    }
}
