//! `wisp render`: final frames of a cache with POV-Ray or Blender (Cycles, CPU).
//!
//! Both engines run as child processes and see every frame through one
//! camera chosen from the manifest and the flags ([`camera`]). POV-Ray
//! renders scenes written per frame from the cache's glb or ply frames
//! ([`wisp_export::pov::shot`]); Blender runs the addon's `render.py`
//! ([`addon`], embedded in the binary) in an environment no other Python
//! can leak into ([`blender`]).

mod addon;
mod blender;
pub mod camera;
mod povray;

use crate::args::{parse_frames, parse_render_size, parse_vec3};
use crate::error::CliError;
use camera::{parse_camera, CameraChoice};
use std::path::{Path, PathBuf};

/// Which renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// POV-Ray 3.7, from the cache's glb or ply frames (or its pov frames).
    Povray,
    /// Blender's Cycles on the CPU through the wisp addon.
    Blender,
}

/// How particles look (docs/render.md shows each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Look {
    /// Small spheres in the cache's colours.
    Points,
    /// Matte grains in the cache's colours.
    Sand,
    /// A volume, its density normalised by particle count and radius.
    Smoke,
    /// Emissive points.
    Glow,
}

impl Look {
    /// The name `render.py --look` takes.
    pub fn name(self) -> &'static str {
        match self {
            Look::Points => "points",
            Look::Sand => "sand",
            Look::Smoke => "smoke",
            Look::Glow => "glow",
        }
    }
}

/// Examples shown by `wisp render --help`.
pub const EXAMPLES: &str = "Examples:
  wisp render samples/howdy --engine blender --look smoke --frames 61
  wisp render samples/letter_s --look sand --frames 1..121 --size 1280x720
  wisp render samples/howdy --camera all --motion-blur 0.5
  wisp render samples/howdy --eye 0,1.5,4 --look-at 0,1.2,0 --fov 35
  wisp render samples/howdy --engine blender --camera-from shot.blend:Camera";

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
    /// How particles look: points, sand, smoke or glow.
    #[arg(long, value_enum, default_value = "points")]
    pub look: Look,
    /// The same as --look smoke.
    #[arg(long, hide = true)]
    pub smoke: bool,
    /// What the one camera frames so it fills about 70 % of the picture:
    /// `targets` (the keyframes' destinations; all frames when the run had
    /// none), `all` (every frame) or `frame:N`.
    #[arg(long, value_parser = parse_camera, default_value = "targets")]
    pub camera: CameraChoice,
    /// Camera position X,Y,Z (wisp space, +Y up), with --look-at.
    #[arg(long, value_parser = parse_vec3, requires = "look_at", allow_hyphen_values = true)]
    pub eye: Option<[f32; 3]>,
    /// The point at the picture's centre X,Y,Z, with --eye.
    #[arg(long = "look-at", value_parser = parse_vec3, requires = "eye", allow_hyphen_values = true)]
    pub look_at: Option<[f32; 3]>,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = wisp_export::pov::camera::DEFAULT_FOV)]
    pub fov: f64,
    /// Blender: render through a camera placed in FILE.blend (OBJECT, or its only camera).
    #[arg(
        long = "camera-from",
        value_name = "FILE.blend[:OBJECT]",
        conflicts_with = "eye"
    )]
    pub camera_from: Option<String>,
    /// Motion blur from the cache's velocities; the shutter is open SHUTTER frames (e.g. 0.5).
    #[arg(long = "motion-blur", value_name = "SHUTTER")]
    pub motion_blur: Option<f32>,
    /// Output folder for frame_NNNN.png (default: DIR.render beside the cache).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Blender executable or a Python with bpy (default: WISP_BLENDER, PATH, then the bpy venvs of scripts/blender/install.sh).
    #[arg(long)]
    pub blender: Option<PathBuf>,
}

impl RenderArgs {
    /// `--look`, with the older `--smoke` meaning `--look smoke`.
    pub fn chosen_look(&self) -> Look {
        if self.smoke {
            Look::Smoke
        } else {
            self.look
        }
    }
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
    if let Some(s) = opts.motion_blur.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(CliError::user(format!(
            "--motion-blur {s}: the shutter must be a positive number of frames"
        )));
    }
    let view = camera::choose(opts, &manifest)?;
    let out = match &opts.out {
        Some(out) => out.clone(),
        None => default_out(dir)?,
    };
    std::fs::create_dir_all(&out).map_err(|e| CliError::user(format!("{}: {e}", out.display())))?;
    match opts.engine {
        Engine::Povray => povray::render(dir, &manifest, &view, (first, last), &out, opts),
        Engine::Blender => blender::render(dir, &manifest, &view, (first, last), &out, opts),
    }?;
    say!("wisp: rendered frames {first}..{last} to {}", out.display());
    Ok(())
}

/// `DIR.render` beside the cache: inside it, the pictures would be files the
/// next `wisp run` into the cache refuses to delete.
fn default_out(dir: &Path) -> Result<PathBuf, CliError> {
    let real = dir
        .canonicalize()
        .map_err(|e| CliError::user(format!("{}: {e}", dir.display())))?;
    let Some(name) = real.file_name() else {
        return Err(CliError::user(format!(
            "{}: the cache is the root folder; give --out for the pictures",
            dir.display()
        )));
    };
    let mut name = name.to_os_string();
    name.push(".render");
    // Beside the path as given (a relative cache keeps a relative output).
    Ok(match dir.file_name() {
        Some(_) => dir.with_file_name(&name),
        None => real.with_file_name(&name),
    })
}

/// A progress bar with an ETA over `frames` frames; drawn only on a terminal.
fn progress(frames: u64, engine: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(frames);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{prefix} [{bar:30}] {pos}/{len} frames, {elapsed} elapsed, ETA {eta}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(format!("wisp render ({engine})"));
    bar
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

/// A private folder under the system's temporary folder, removed on drop.
struct ScratchDir(PathBuf);

impl ScratchDir {
    fn new(what: &str) -> Result<Self, CliError> {
        let base = std::env::temp_dir().join(format!(
            "wisp-{what}-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos())
                .unwrap_or(0)
        ));
        std::fs::create_dir_all(&base)
            .map_err(|e| CliError::internal(format!("{}: {e}", base.display())))?;
        Ok(Self(base))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
