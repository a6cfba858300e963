//! `wisp render --engine povray`: one scene per frame, written from the
//! cache's glb or ply frames into a private folder under the system's
//! temporary folder (which Debian's `povray.conf` lets POV-Ray read), then
//! rendered there; a cache with only POV-Ray frames is rendered from its
//! own `.inc` files, in the cache folder.

use std::path::{Path, PathBuf};
use std::process::Command;

use wisp_export::pov::shot::{self, Shot};
use wisp_export::{FrameData, Manifest};

use super::camera::View;
use super::{move_into_place, progress, Look, RenderArgs, ScratchDir};
use crate::error::CliError;
use crate::tools::find_on_path;

/// What POV-Ray reads particles from.
enum Source {
    /// A format whose frames read back as [`FrameData`] (`glb`, `ply`).
    Frames(&'static str),
    /// The cache's own POV-Ray includes of this format.
    Include(&'static str),
}

/// Picks the cache's frames for `look`.
fn source(dir: &Path, manifest: &Manifest, look: Look) -> Result<Source, CliError> {
    let has = |f: &str| manifest.formats.contains_key(f);
    if let Some(f) = ["glb", "ply"].into_iter().find(|f| has(f)) {
        return Ok(Source::Frames(f));
    }
    let includes: &[&'static str] = if look == Look::Smoke {
        &["pov-smoke"]
    } else {
        &["pov", "pov-blob"]
    };
    includes
        .iter()
        .find(|f| has(f))
        .map(|f| Source::Include(f))
        .ok_or_else(|| {
            CliError::user(format!(
                "{}: the cache has no glb, ply or {} frames to render; run the scene with --format glb",
                dir.display(),
                includes.join("/")
            ))
        })
}

/// The scene settings every frame of this call shares.
fn shot_for(manifest: &Manifest, view: &View, opts: &RenderArgs) -> Shot {
    let (lo, hi) = view.framed;
    let smoke_radius = shot::smoke_radius(manifest.particle_count, lo, hi);
    Shot {
        camera: view.camera,
        look: match opts.chosen_look() {
            Look::Points => shot::Look::Points,
            Look::Sand => shot::Look::Sand,
            Look::Smoke => shot::Look::Smoke,
            Look::Glow => shot::Look::Glow,
        },
        framed: view.framed,
        floor: manifest.floor,
        shutter: opts.motion_blur,
        fps: manifest.fps,
        default_radius: (smoke_radius / 3.0).max(1e-3),
        smoke_extinction: shot::smoke_extinction(manifest.particle_count, lo, hi, smoke_radius),
        smoke_radius,
        background: [0.02, 0.022, 0.03],
    }
}

/// Renders frames `first..=last` of the cache `dir` into `out`.
pub(super) fn render(
    dir: &Path,
    manifest: &Manifest,
    view: &View,
    (first, last): (u32, u32),
    out: &Path,
    opts: &RenderArgs,
) -> Result<(), CliError> {
    if opts.camera_from.is_some() {
        return Err(CliError::user(
            "--camera-from: only Blender reads cameras from .blend files; \
             give POV-Ray --eye X,Y,Z --look-at X,Y,Z [--fov DEG]",
        ));
    }
    let source = source(dir, manifest, opts.chosen_look())?;
    let povray = find_on_path("povray").ok_or_else(|| {
        CliError::user(
            "povray not found on PATH: install it with scripts/install-test-tools.sh \
             (Debian: apt-get install povray)",
        )
    })?;
    let shot = shot_for(manifest, view, opts);
    let out = std::fs::canonicalize(out)
        .map_err(|e| CliError::user(format!("{}: {e}", out.display())))?;
    let scratch = ScratchDir::new("povray")?;
    // POV-Ray runs inside the folder it reads from; the picture's path must hold there.
    let dir = &std::fs::canonicalize(dir)
        .map_err(|e| CliError::user(format!("{}: {e}", dir.display())))?;
    let bar = progress(u64::from(last - first + 1), "povray");
    for frame in first..=last {
        let (workdir, scene) = match source {
            Source::Frames(format) => {
                let data = read_frame(dir, manifest, format, frame)?;
                (
                    scratch.path().to_path_buf(),
                    write_scene(&scratch, &shot, &data, frame)?,
                )
            }
            Source::Include(format) => (
                dir.to_path_buf(),
                include_scene(dir, manifest, &shot, format, frame)?,
            ),
        };
        let result = run_povray(&povray, &workdir, &scene, frame, opts.size);
        if matches!(source, Source::Include(_)) {
            let _ = std::fs::remove_file(workdir.join(&scene));
        }
        let picture = result.map_err(|e| {
            CliError::internal(format!(
                "povray failed on {} frame {frame}: {e}",
                dir.display()
            ))
        })?;
        move_into_place(&picture, &out.join(format!("frame_{frame:04}.png")))?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(())
}

fn read_frame(
    dir: &Path,
    manifest: &Manifest,
    format: &str,
    frame: u32,
) -> Result<FrameData, CliError> {
    let path = manifest.frame_path(dir, format, frame).ok_or_else(|| {
        CliError::user(format!(
            "{}: no {format} file for frame {frame}",
            dir.display()
        ))
    })?;
    Ok(match format {
        "ply" => wisp_export::read_ply_frame(&path)?,
        _ => wisp_export::read_glb_frame(&path)?,
    })
}

/// Writes frame `frame`'s scene (and smoke density) into the scratch folder;
/// returns the scene's file name.
fn write_scene(
    scratch: &ScratchDir,
    shot: &Shot,
    data: &FrameData,
    frame: u32,
) -> Result<String, CliError> {
    let stem = format!("frame_{frame:04}");
    let files = shot
        .scene(data, &stem)
        .map_err(|e| CliError::user(format!("frame {frame}: {e}")))?;
    let write = |name: String, bytes: &[u8]| {
        let path = scratch.path().join(&name);
        std::fs::write(&path, bytes)
            .map_err(|e| CliError::internal(format!("{}: {e}", path.display())))
    };
    if let Some(df3) = &files.df3 {
        write(format!("{stem}.df3"), df3)?;
    }
    write(format!("{stem}.pov"), files.scene.as_bytes())?;
    Ok(format!("{stem}.pov"))
}

/// A hidden scene in the cache folder that includes the cache's own `.inc`.
fn include_scene(
    dir: &Path,
    manifest: &Manifest,
    shot: &Shot,
    format: &str,
    frame: u32,
) -> Result<String, CliError> {
    let inc = manifest
        .formats
        .get(format)
        .and_then(|f| f.extra.get("include"))
        .and_then(|p| p.as_str())
        .and_then(|p| wisp_export::manifest::expand_pattern(p, frame))
        .ok_or_else(|| {
            CliError::user(format!(
                "{}: no {format} include for frame {frame}",
                dir.display()
            ))
        })?;
    let name = format!(".wisp_render_{frame:04}.pov");
    let path = dir.join(&name);
    std::fs::write(&path, shot.include_scene(&inc))
        .map_err(|e| CliError::user(format!("{}: {e}", path.display())))?;
    Ok(name)
}

/// Runs POV-Ray on `scene` inside `workdir` (POV-Ray writes only below the
/// current folder, $HOME and /tmp); returns the picture, or the first error
/// line POV-Ray printed.
fn run_povray(
    povray: &Path,
    workdir: &Path,
    scene: &str,
    frame: u32,
    (w, h): (u32, u32),
) -> Result<PathBuf, String> {
    let picture = workdir.join(format!(".wisp_render_{frame:04}.png"));
    let output = Command::new(povray)
        .current_dir(workdir)
        .arg(format!("+I{scene}"))
        .arg(format!("+O{}", picture.display()))
        .arg(format!("+W{w}"))
        .arg(format!("+H{h}"))
        .args(["-D", "+FN", "+A0.3", "-V", "-GA", "+GF"])
        .output()
        .map_err(|e| format!("running povray: {e}"))?;
    if output.status.success() && picture.exists() {
        return Ok(picture);
    }
    let _ = std::fs::remove_file(&picture);
    let err = String::from_utf8_lossy(&output.stderr);
    let line = err
        .lines()
        .find(|l| l.contains("Error"))
        .or_else(|| err.lines().rev().find(|l| !l.trim().is_empty()))
        .unwrap_or("no output");
    Err(line.trim().to_string())
}
