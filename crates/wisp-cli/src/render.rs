//! `wisp render`: final frames of a cache with POV-Ray or Blender (Cycles, CPU).
//!
//! Both engines run as child processes. POV-Ray renders the `pov` (or
//! `pov_blob` / `pov_smoke`) frames the cache already holds; Blender runs the
//! addon's `render.py`, which this binary carries inside itself so an
//! installed `wisp` needs no checkout.

use crate::args::{parse_frames, parse_render_size};
use crate::error::CliError;
use crate::tools::find_on_path;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The addon, embedded: (file name, contents).
const ADDON: &[(&str, &str)] = &[
    (
        "__init__.py",
        include_str!("../../../blender_addon/wisp_blender/__init__.py"),
    ),
    (
        "blender_manifest.toml",
        include_str!("../../../blender_addon/wisp_blender/blender_manifest.toml"),
    ),
    (
        "build.py",
        include_str!("../../../blender_addon/wisp_blender/build.py"),
    ),
    (
        "cache.py",
        include_str!("../../../blender_addon/wisp_blender/cache.py"),
    ),
    (
        "glb.py",
        include_str!("../../../blender_addon/wisp_blender/glb.py"),
    ),
    (
        "handlers.py",
        include_str!("../../../blender_addon/wisp_blender/handlers.py"),
    ),
    (
        "manifest.py",
        include_str!("../../../blender_addon/wisp_blender/manifest.py"),
    ),
    (
        "operators.py",
        include_str!("../../../blender_addon/wisp_blender/operators.py"),
    ),
    (
        "panel.py",
        include_str!("../../../blender_addon/wisp_blender/panel.py"),
    ),
    (
        "props.py",
        include_str!("../../../blender_addon/wisp_blender/props.py"),
    ),
    (
        "render.py",
        include_str!("../../../blender_addon/wisp_blender/render.py"),
    ),
];

/// Which renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// POV-Ray 3.7 on the cache's pov frames (`--format pov`, `pov-blob` or `pov-smoke`).
    Povray,
    /// Blender's Cycles on the CPU through the wisp addon.
    Blender,
}

/// Examples shown by `wisp render --help`.
pub const EXAMPLES: &str = "Examples:
  wisp run samples/drift_and_return.json --format glb,pov
  wisp render samples/drift_and_return --engine povray --frames 1..24 --size 640x360
  wisp render samples/drift_and_return --engine blender --frames 73 --samples 32";

/// Arguments of `wisp render`.
#[derive(Debug, Clone, clap::Args)]
pub struct RenderArgs {
    /// The cache directory (holding manifest.json).
    pub dir: PathBuf,
    /// Renderer.
    #[arg(long, value_enum, default_value = "povray")]
    pub engine: Engine,
    /// Frames a..b or one frame n (default: all).
    #[arg(long, value_parser = parse_frames)]
    pub frames: Option<(u32, u32)>,
    /// Picture size WxH.
    #[arg(long, value_parser = parse_render_size, default_value = "960x540")]
    pub size: (u32, u32),
    /// Cycles samples per pixel (Blender).
    #[arg(long, default_value_t = 32)]
    pub samples: u32,
    /// Render as smoke (Blender: the volume; POV-Ray: the pov-smoke frames).
    #[arg(long)]
    pub smoke: bool,
    /// Output folder for frame_NNNN.png (default: DIR/render).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Blender executable or a Python with bpy (default: WISP_BLENDER, PATH, then the bpy venvs of scripts/blender/install.sh).
    #[arg(long)]
    pub blender: Option<PathBuf>,
}

/// `wisp render DIR`.
pub fn run(opts: &RenderArgs) -> Result<(), CliError> {
    let dir = &opts.dir;
    let manifest = wisp_export::read_manifest(dir)?;
    let (first, last) = opts
        .frames
        .unwrap_or((manifest.frame_start, manifest.frame_end));
    if first < manifest.frame_start || last > manifest.frame_end {
        return Err(CliError::user(format!(
            "--frames {first}..{last}: the cache {} holds frames {}..{}",
            dir.display(),
            manifest.frame_start,
            manifest.frame_end
        )));
    }
    let out = opts.out.clone().unwrap_or_else(|| dir.join("render"));
    std::fs::create_dir_all(&out).map_err(|e| CliError::user(format!("{}: {e}", out.display())))?;
    match opts.engine {
        Engine::Povray => povray(dir, &manifest, first, last, &out, opts),
        Engine::Blender => blender(dir, first, last, &out, opts),
    }?;
    say!("wisp: rendered frames {first}..{last} to {}", out.display());
    Ok(())
}

fn povray(
    dir: &Path,
    manifest: &wisp_export::Manifest,
    first: u32,
    last: u32,
    out: &Path,
    opts: &RenderArgs,
) -> Result<(), CliError> {
    let wanted: &[&str] = if opts.smoke {
        &["pov-smoke"]
    } else {
        &["pov", "pov-blob", "pov-smoke"]
    };
    let Some(format) = wanted.iter().find(|f| manifest.formats.contains_key(**f)) else {
        return Err(CliError::user(format!(
            "{}: the cache has no POV-Ray frames; run the scene with --format {}",
            dir.display(),
            wanted[0]
        )));
    };
    let povray = find_on_path("povray").ok_or_else(|| {
        CliError::user("povray not found on PATH: install it (Debian: apt-get install povray)")
    })?;
    let out = std::fs::canonicalize(out)
        .map_err(|e| CliError::user(format!("{}: {e}", out.display())))?;
    for frame in first..=last {
        let scene = manifest
            .frame_path(Path::new(""), format, frame)
            .ok_or_else(|| {
                CliError::user(format!(
                    "{}: no {format} file for frame {frame}",
                    dir.display()
                ))
            })?;
        // POV-Ray only writes under the current folder, $HOME and /tmp (Debian's
        // povray.conf): render beside the scene, then move the picture.
        let tmp_name = format!(".wisp_render_{frame:04}.png");
        let status = Command::new(&povray)
            .current_dir(dir)
            .arg(format!("+I{}", scene.display()))
            .arg(format!("+O{tmp_name}"))
            .arg(format!("+W{}", opts.size.0))
            .arg(format!("+H{}", opts.size.1))
            .args(["-D", "+FN", "+A0.3", "-V", "-GA"])
            .output()
            .map_err(|e| CliError::internal(format!("running povray: {e}")))?;
        let produced = dir.join(&tmp_name);
        if !status.status.success() || !produced.exists() {
            let _ = std::fs::remove_file(&produced);
            let err = String::from_utf8_lossy(&status.stderr);
            let last_line = err
                .lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("no output");
            return Err(CliError::internal(format!(
                "povray failed on {} frame {frame}: {last_line}",
                dir.display()
            )));
        }
        move_into_place(&produced, &out.join(format!("frame_{frame:04}.png")))?;
    }
    Ok(())
}

/// Moves a finished picture from the hidden name it was rendered under to
/// `to`: a rename, or across file systems a write-then-rename of its bytes,
/// so `to` never holds half a picture.
fn move_into_place(from: &Path, to: &Path) -> Result<(), CliError> {
    if std::fs::rename(from, to).is_ok() {
        return Ok(());
    }
    let fail = |e: String| CliError::user(format!("{}: {e}", to.display()));
    let bytes = std::fs::read(from).map_err(|e| fail(e.to_string()))?;
    wisp_io::write_atomic(to, &bytes, wisp_io::Durability::Rename)
        .map_err(|e| fail(crate::tools::os_reason(&e)))?;
    std::fs::remove_file(from).map_err(|e| fail(e.to_string()))
}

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

fn blender(
    dir: &Path,
    first: u32,
    last: u32,
    out: &Path,
    opts: &RenderArgs,
) -> Result<(), CliError> {
    let runner = find_blender(opts.blender.as_deref()).ok_or_else(|| {
        CliError::user(
            "Blender not found: install it (Debian: apt-get install blender, or pip install bpy==4.5.4 \
             in a virtual environment) and put it on PATH, set WISP_BLENDER, or pass --blender",
        )
    })?;
    let addon_parent = tempfile_dir()?;
    let package = addon_parent.join("wisp_blender");
    std::fs::create_dir_all(&package)
        .map_err(|e| CliError::internal(format!("{}: {e}", package.display())))?;
    for (name, text) in ADDON {
        std::fs::write(package.join(name), text)
            .map_err(|e| CliError::internal(format!("{}: {e}", package.display())))?;
    }
    let script = package.join("render.py");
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
    ];
    if opts.smoke {
        args.push("--smoke".into());
    }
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
    let output = cmd
        .args(&args)
        .output()
        .map_err(|e| CliError::user(format!("running Blender: {e}")));
    let _ = std::fs::remove_dir_all(&addon_parent);
    let output = output?;
    if !output.status.success() {
        let err = String::from_utf8_lossy(&output.stderr);
        let stdout = String::from_utf8_lossy(&output.stdout);
        let last_line = err
            .lines()
            .chain(stdout.lines())
            .rev()
            .find(|l| l.contains("render.py") || l.contains("Error"))
            .unwrap_or("no message");
        let msg = format!("Blender render of {} failed: {last_line}", dir.display());
        return Err(if output.status.code() == Some(2) {
            CliError::user(msg)
        } else {
            CliError::internal(msg)
        });
    }
    Ok(())
}

/// A fresh private folder for the embedded addon.
fn tempfile_dir() -> Result<PathBuf, CliError> {
    let base = std::env::temp_dir().join(format!(
        "wisp-addon-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    ));
    std::fs::create_dir_all(&base)
        .map_err(|e| CliError::internal(format!("{}: {e}", base.display())))?;
    Ok(base)
}

#[cfg(test)]
mod tests {
    /// `wisp render --engine blender` writes the embedded addon out: a file the
    /// addon gains must be embedded too, or the render fails on its import.
    #[test]
    fn every_addon_file_is_embedded() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../blender_addon/wisp_blender");
        let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
            .expect("the addon folder")
            .map(|e| {
                e.expect("an entry")
                    .file_name()
                    .to_string_lossy()
                    .into_owned()
            })
            .filter(|n| n.ends_with(".py") || n.ends_with(".toml"))
            .collect();
        on_disk.sort();
        let mut embedded: Vec<String> = super::ADDON.iter().map(|(n, _)| n.to_string()).collect();
        embedded.sort();
        assert_eq!(embedded, on_disk);
    }
}
