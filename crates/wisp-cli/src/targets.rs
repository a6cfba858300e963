//! `wisp boundary` and `wisp text`: save a reusable boundary target as a
//! `.glb` triangle mesh that `{ "file": "x.glb" }` in a scene reads back
//! (the format is `wisp_scene::target`).

use crate::error::CliError;
use std::path::{Path, PathBuf};
use wisp_scene::target::{load_mesh, Target};
use wisp_shapes::{Fill, Font, Shape, TextOptions, Vec3};

/// How `wisp boundary` fills a mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FillArg {
    /// The enclosed solid (the mesh must be closed).
    Volume,
    /// The surface, area-weighted (open meshes are fine).
    Surface,
}

/// Parse `x,y,z`.
pub fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y, z] = parts.as_slice() else {
        return Err(format!("expected x,y,z (three numbers), got {s:?}"));
    };
    let n = |t: &str| {
        t.parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{t:?} is not a finite number"))
    };
    Ok([n(x)?, n(y)?, n(z)?])
}

fn positive(name: &str, v: f32) -> Result<(), CliError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(CliError::user(format!(
            "{name} must be greater than 0, got {v}"
        )))
    }
}

/// Write `bytes` to `out` through a temporary sibling, so a failed write
/// leaves no half-written target.
fn write_atomically(out: &Path, bytes: &[u8]) -> Result<(), CliError> {
    let name = out
        .file_name()
        .ok_or_else(|| CliError::user(format!("{}: not a file name", out.display())))?;
    let tmp = out.with_file_name(format!(
        ".{}.partial-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, out))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            CliError::user(format!("cannot write {}: {e}", out.display()))
        })
}

/// The one-line summary of a written target.
fn summary(out: &Path, target: &Target, shape: &dyn Shape) -> String {
    let (lo, hi) = shape.bounds();
    let measure = match shape.dimension() {
        3 => format!("volume {:.6} m³", shape.measure()),
        _ => format!("area {:.6} m²", shape.measure()),
    };
    let v = |p: Vec3| format!("[{:.4}, {:.4}, {:.4}]", p.x, p.y, p.z);
    format!(
        "{}: {} triangles, {measure}, bounds {}..{}, fill {}",
        out.display(),
        target.mesh.triangles.len(),
        v(lo),
        v(hi),
        target.fill.as_str()
    )
}

fn save(out: &Path, target: &Target) -> Result<(), CliError> {
    // Read back what a scene would get, so the summary describes it.
    let shape = target
        .shape()
        .map_err(|e| CliError::internal(format!("the target does not rebuild: {e}")))?;
    let glb = target
        .to_glb()
        .map_err(|e| CliError::user(format!("{}: {e}", out.display())))?;
    write_atomically(out, &glb)?;
    out!("{}", summary(out, target, shape.as_ref()));
    Ok(())
}

/// `wisp boundary MESH`.
pub fn boundary(
    mesh: &Path,
    fill: FillArg,
    scale: f32,
    translate: Option<[f32; 3]>,
    out: Option<PathBuf>,
) -> Result<(), CliError> {
    positive("--scale", scale)?;
    let tri = load_mesh(mesh).map_err(|e| CliError::user(e.to_string()))?;
    let tri = tri.transformed(
        Vec3::splat(scale),
        Vec3::from_array(translate.unwrap_or([0.0; 3])),
    );
    let fill = match fill {
        FillArg::Volume => Fill::Volume,
        FillArg::Surface => Fill::Surface,
    };
    let target = Target::from_mesh(&tri, fill)
        .map_err(|e| CliError::user(format!("{}: {e}", mesh.display())))?;
    let out = out.unwrap_or_else(|| {
        let stem = mesh.file_stem().unwrap_or_default().to_string_lossy();
        mesh.with_file_name(format!("{stem}.target.glb"))
    });
    save(&out, &target)
}

/// Options of `wisp text`.
#[derive(Debug, Clone)]
pub struct TextArgs {
    /// The text (`\n` breaks lines).
    pub text: String,
    /// A TrueType/OpenType font; the embedded DejaVu Sans otherwise.
    pub font: Option<PathBuf>,
    /// Cap height, m.
    pub size: f32,
    /// Extrusion, m (0 = flat).
    pub depth: f32,
    /// Centre of the text block, m.
    pub center: [f32; 3],
    /// The target file.
    pub out: PathBuf,
}

/// `wisp text STR --out TARGET.glb`.
pub fn text(args: &TextArgs) -> Result<(), CliError> {
    positive("--size", args.size)?;
    if !(args.depth.is_finite() && args.depth >= 0.0) {
        return Err(CliError::user(format!(
            "--depth must not be negative, got {}",
            args.depth
        )));
    }
    let font = match &args.font {
        None => Font::embedded(),
        Some(path) => {
            let bytes = std::fs::read(path)
                .map_err(|e| CliError::user(format!("cannot read {}: {e}", path.display())))?;
            Font::from_bytes(bytes)
                .map_err(|e| CliError::user(format!("{}: {e}", path.display())))?
        }
    };
    let opts = TextOptions {
        size: args.size,
        depth: args.depth,
        center: Vec3::from_array(args.center),
        ..TextOptions::default()
    };
    let target = Target::from_text(&args.text, &font, &opts)
        .map_err(|e| CliError::user(format!("text {:?}: {e}", args.text)))?;
    save(&args.out, &target)
}
