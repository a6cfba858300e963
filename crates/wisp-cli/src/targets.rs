//! `wisp boundary` and `wisp text`: save a reusable boundary target as a
//! `.glb` triangle mesh that `{ "file": "x.glb" }` in a scene reads back
//! (the format is `wisp_scene::target`).

use crate::args::parse_vec3;
use crate::error::CliError;
use std::path::{Path, PathBuf};
use wisp_scene::target::{load_mesh, Target};
use wisp_shapes::{Fill, Font, Shape, TextOptions, Vec3};

/// How `wisp boundary` fills a mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FillArg {
    /// The enclosed solid (an open mesh's by its winding number).
    Volume,
    /// The surface, area-weighted (open meshes are fine).
    Surface,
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
    if out.file_name().is_none() {
        return Err(CliError::user(format!(
            "{}: not a file name",
            out.display()
        )));
    }
    wisp_io::write_atomic(out, bytes, wisp_io::Durability::Rename).map_err(|e| {
        CliError::user(format!(
            "cannot write {}: {}",
            out.display(),
            crate::tools::os_reason(&e)
        ))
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

/// Examples shown by `wisp boundary --help`.
pub const BOUNDARY_EXAMPLES: &str = "Examples:
  wisp boundary logo.glb                        writes logo.target.glb beside it
  wisp boundary rock.obj --fill surface --scale 0.5 --out rock_coat.glb
  wisp boundary scan.stl --scale 0.01          an open scan fills by its winding number
Use it in a scene as { \"file\": \"logo.target.glb\" }.";

/// Arguments of `wisp boundary`.
#[derive(Debug, Clone, clap::Args)]
pub struct BoundaryArgs {
    /// The mesh file: .obj, .gltf, .glb, .stl (binary or ASCII) or .ply.
    pub mesh: PathBuf,
    /// Fill the enclosed volume (open meshes by their winding number) or the surface.
    #[arg(long, value_enum, default_value = "volume")]
    pub fill: FillArg,
    /// Uniform scale applied before --translate.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f32,
    /// Offset x,y,z (m) applied after scaling.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub translate: Option<[f32; 3]>,
    /// The target file (default: MESH's name with .target.glb, beside it).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `wisp boundary MESH`.
pub fn boundary(args: &BoundaryArgs) -> Result<(), CliError> {
    let mesh = &args.mesh;
    positive("--scale", args.scale)?;
    let tri = load_mesh(mesh).map_err(|e| CliError::user(e.to_string()))?;
    let tri = tri.transformed(
        Vec3::splat(args.scale),
        Vec3::from_array(args.translate.unwrap_or([0.0; 3])),
    );
    let fill = match args.fill {
        FillArg::Volume => Fill::Volume,
        FillArg::Surface => Fill::Surface,
    };
    let (target, warning) = Target::from_mesh_warned(&tri, fill)
        .map_err(|e| CliError::user(format!("{}: {e}", mesh.display())))?;
    if let Some(w) = warning {
        say!("warning: {}: {w}", mesh.display());
    }
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = mesh.file_stem().unwrap_or_default().to_string_lossy();
        mesh.with_file_name(format!("{stem}.target.glb"))
    });
    save(&out, &target)
}

/// Examples shown by `wisp text --help`.
pub const TEXT_EXAMPLES: &str = "Examples:
  wisp text Howdy --out howdy.glb
  wisp text \"Hi there\" --font Some.ttf --size 0.3 --depth 0.05 --center 0,1.2,0 --out hi.glb";

/// Arguments of `wisp text`.
#[derive(Debug, Clone, clap::Args)]
pub struct TextArgs {
    /// The text (a \n in it breaks the line).
    pub text: String,
    /// A TrueType/OpenType font (default: the embedded DejaVu Sans).
    #[arg(long)]
    pub font: Option<PathBuf>,
    /// Cap height, m.
    #[arg(long, default_value_t = 0.5)]
    pub size: f32,
    /// Extrusion thickness, m (0 = flat).
    #[arg(long, default_value_t = 0.0)]
    pub depth: f32,
    /// Centre of the text block x,y,z, m.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, default_value = "0,0,0")]
    pub center: [f32; 3],
    /// The target file.
    #[arg(long)]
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
            let bytes = wisp_io::input::read_regular(path, wisp_io::input::MAX_INPUT_BYTES)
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
