//! `wisp preview`: a quick picture of a cache, a scene or a target, drawn by
//! `wisp-preview` without Blender.
//!
//! The input decides where frames come from: a cache directory (its glb or
//! ply frames), a scene (simulated in memory, keeping only the frames drawn,
//! and stopping after the last one) or a point file (one frame). The output's
//! extension decides what is drawn: `.png` one frame or a contact sheet,
//! `.gif` an animation encoded frame by frame. Output goes to a hidden
//! temporary file beside the target, renamed into place when complete.

use std::path::{Path, PathBuf};
use std::time::Instant;

use wisp_core::{Frame, FrameSink, SimError, SimSpec, Vec3, Vec4};
use wisp_export::Manifest;
use wisp_io::{AtomicFile, Durability};
use wisp_preview::{
    evenly_spaced, label_picture, render, write_png, Bounds, Camera, ContactSheet, GifWriter, Grid,
    Points, PreviewError, RenderOptions, RgbaImage, SheetLayout, View, DEFAULT_MARGIN,
};
use wisp_scene::LoadedScene;

use crate::args::{parse_open_frames, parse_preview_size};
use crate::error::CliError;

/// `--help` examples.
pub const EXAMPLES: &str = "Examples:
  wisp preview samples/drift_and_return.json --out drift.png
      contact sheet of 12 frames spread over the whole run (simulated in memory)
  wisp preview samples/drift_and_return.json --out drift.gif --size 480x270
      animated GIF of every frame, at the scene's frame rate
  wisp preview samples/drift_and_return --out f72.png --frame 72 --view persp
      one frame of a cache, in perspective
  wisp preview CACHE --out sheet.png --frames 30..90 --sheet 3x2 --point-size 2
      six frames of 30..90 on a 3x2 sheet, splats twice as big
  wisp preview logo.ply --out logo.png --view top --background 255,255,255
      the points of a target file, seen from above on white

--size is the size of one picture: the PNG, each cell of a sheet, or the GIF
(defaults 800x600, 320x240 per cell, 480x360). Frames are numbered from 1 as
in the cache; a..b is inclusive.";

/// Frames drawn on a contact sheet when `--sheet` does not say.
const DEFAULT_SHEET_FRAMES: u32 = 12;

/// Kept frames of a simulated scene may take this much memory; past it the
/// scene is simulated twice (once for the framing, once to draw) instead.
const KEEP_BUDGET_BYTES: u64 = 256 << 20;

/// `--sheet`: a cell count or a grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SheetArg {
    /// This many frames, laid out automatically.
    Count(u32),
    /// COLS x ROWS cells.
    Grid(u32, u32),
}

/// Arguments of `wisp preview`.
#[derive(Debug, clap::Args)]
pub struct PreviewArgs {
    /// A cache directory (with manifest.json), a scene (.json), a point file
    /// (.ply, .glb, .gltf) or a mesh or target (.glb, .gltf, .obj: sampled as it fills).
    pub input: PathBuf,
    /// The picture to write: .png (one frame or a contact sheet) or .gif (animation).
    #[arg(long)]
    pub out: PathBuf,
    /// Frames a..b (inclusive; a.. and ..b leave an end open); default: all.
    #[arg(long, value_parser = parse_open_frames, conflicts_with = "frame")]
    pub frames: Option<(Option<u32>, Option<u32>)>,
    /// One frame.
    #[arg(long)]
    pub frame: Option<u32>,
    /// Contact sheet (PNG): N frames, or COLSxROWS cells; default 12 frames
    /// spread evenly over the range.
    #[arg(long, value_parser = parse_sheet, conflicts_with = "frame")]
    pub sheet: Option<SheetArg>,
    /// Camera: front (from +Z), side (from +X), top (from +Y) or persp.
    #[arg(long, value_parser = parse_view, default_value = "front")]
    pub view: View,
    /// Size of one picture, WxH pixels (see below for defaults).
    #[arg(long, value_parser = parse_preview_size)]
    pub size: Option<(u32, u32)>,
    /// Scale on every particle's projected radius.
    #[arg(long, value_parser = parse_point_size, default_value = "1")]
    pub point_size: f32,
    /// Scale on every particle's alpha (0-1]: lower lets dense clouds show
    /// their inside, like smoke.
    #[arg(long, value_parser = parse_opacity, default_value = "1")]
    pub opacity: f32,
    /// Darken the farthest particles by this fraction (0-1), so a dense
    /// cloud shows its shape.
    #[arg(long, value_parser = parse_opacity_or_zero, default_value = "0.6")]
    pub depth_cue: f32,
    /// Background colour R,G,B (0-255 sRGB) or #rrggbb.
    #[arg(long, value_parser = parse_background, default_value = "14,16,22")]
    pub background: [u8; 3],
    /// No ground grid and axes behind the particles.
    #[arg(long)]
    pub no_grid: bool,
    /// Print nothing on success.
    #[arg(long, short)]
    pub quiet: bool,
    /// Preview a scene even when its estimated memory or work is past the
    /// limits `wisp run` applies without `--force`.
    #[arg(long)]
    pub force: bool,
}

/// `N` or `COLSxROWS`.
pub fn parse_sheet(s: &str) -> Result<SheetArg, String> {
    let positive = |t: &str| match t.trim().parse::<u32>() {
        Ok(n) if (1..=1000).contains(&n) => Ok(n),
        _ => Err(format!("\"{s}\": expected N or COLSxROWS, each 1..1000")),
    };
    let sheet = match s.split_once(['x', 'X']) {
        Some((c, r)) => SheetArg::Grid(positive(c)?, positive(r)?),
        None => SheetArg::Count(positive(s)?),
    };
    if let SheetArg::Grid(c, r) = sheet {
        if c * r > 1000 {
            return Err(format!("\"{s}\": at most 1000 cells"));
        }
    }
    Ok(sheet)
}

/// A positive finite scale.
pub fn parse_point_size(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v > 0.0 && v.is_finite() && v <= 1000.0 => Ok(v),
        _ => Err(format!(
            "\"{s}\": expected a number above 0 (1 = true size)"
        )),
    }
}

/// A number in (0, 1].
pub fn parse_opacity(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v > 0.0 && v <= 1.0 => Ok(v),
        _ => Err(format!("\"{s}\": expected a number above 0 and at most 1")),
    }
}

/// A number in [0, 1].
pub fn parse_opacity_or_zero(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err(format!("\"{s}\": expected a number from 0 to 1")),
    }
}

/// `R,G,B` (0-255) or `#rrggbb`.
pub fn parse_background(s: &str) -> Result<[u8; 3], String> {
    let bad = || format!("\"{s}\": expected R,G,B with each 0-255, or #rrggbb");
    let t = s.trim();
    if let Some(hex) = t.strip_prefix('#') {
        if hex.len() != 6 || !hex.is_ascii() {
            return Err(bad());
        }
        let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).map_err(|_| bad());
        return Ok([byte(0)?, byte(2)?, byte(4)?]);
    }
    let parts: Vec<&str> = t.split(',').collect();
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut rgb = [0u8; 3];
    for (c, p) in rgb.iter_mut().zip(parts) {
        *c = p.trim().parse().map_err(|_| bad())?;
    }
    Ok(rgb)
}

/// `front`, `side`, `top` or `persp`.
pub fn parse_view(s: &str) -> Result<View, String> {
    s.parse::<View>().map_err(|e| e.to_string())
}

/// What is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Output {
    /// One frame, one PNG.
    Single,
    /// Several frames on one PNG.
    Sheet(SheetLayout),
    /// Every selected frame, one GIF.
    Gif,
}

/// Where frames come from.
enum Source {
    Cache {
        dir: PathBuf,
        manifest: Box<Manifest>,
        /// `glb` or `ply`: the format frames are read from.
        format: &'static str,
    },
    Scene {
        loaded: Box<LoadedScene>,
        spec: Box<SimSpec>,
    },
    Points {
        points: Vec<Vec3>,
    },
}

impl Source {
    fn open(input: &Path, force: bool) -> Result<Self, CliError> {
        let shown = input.display();
        let meta = std::fs::metadata(input)
            .map_err(|e| CliError::user(format!("{shown}: {}", io_reason(&e))))?;
        let ext = input
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let is_manifest = input.file_name().is_some_and(|n| n == "manifest.json");
        if meta.is_dir() || is_manifest {
            let dir = if meta.is_dir() {
                input.to_path_buf()
            } else {
                input.parent().unwrap_or(Path::new(".")).to_path_buf()
            };
            if !dir.join(wisp_export::manifest::MANIFEST_FILE).is_file() {
                return Err(CliError::user(format!(
                    "{shown}: not a wisp cache (no manifest.json); expected a cache directory, a scene .json or a .glb/.gltf/.ply point file"
                )));
            }
            let manifest = wisp_export::read_manifest(&dir)?;
            let format = ["glb", "ply"]
                .into_iter()
                .find(|f| manifest.formats.contains_key(*f))
                .ok_or_else(|| {
                    let known: Vec<&str> = manifest.formats.keys().map(String::as_str).collect();
                    CliError::user(format!(
                        "{shown}: the cache has no glb or ply frames to preview (it holds {})",
                        known.join(", ")
                    ))
                })?;
            return Ok(Source::Cache {
                dir,
                manifest: Box::new(manifest),
                format,
            });
        }
        match ext.as_deref() {
            Some("json") => {
                let (loaded, spec) = crate::scene::load_and_build(input, force)?;
                Ok(Source::Scene {
                    loaded: Box::new(loaded),
                    spec: Box::new(spec),
                })
            }
            Some("ply") => Ok(Source::Points {
                points: wisp_export::read_points(input)?,
            }),
            Some("glb" | "gltf" | "obj" | "stl") => Ok(Source::Points {
                points: mesh_or_points(input)?,
            }),
            _ => Err(CliError::user(format!(
                "{shown}: expected a cache directory, a scene .json, or a .ply/.glb/.gltf/.obj/.stl point file or mesh"
            ))),
        }
    }

    /// First and last frame numbers.
    fn range(&self) -> (u32, u32) {
        match self {
            Source::Cache { manifest, .. } => (manifest.frame_start, manifest.frame_end),
            Source::Scene { spec, .. } => (1, spec.timing.frames),
            Source::Points { .. } => (1, 1),
        }
    }

    fn fps(&self) -> f32 {
        match self {
            Source::Cache { manifest, .. } => manifest.fps,
            Source::Scene { spec, .. } => spec.timing.fps,
            Source::Points { .. } => 24.0,
        }
    }

    /// Calls `f` with each frame of `frames` (ascending), in order.
    fn for_each_frame(
        &self,
        frames: &[u32],
        f: &mut dyn FnMut(u32, FrameRef<'_>) -> Result<(), CliError>,
    ) -> Result<(), CliError> {
        match self {
            Source::Cache {
                dir,
                manifest,
                format,
            } => {
                for &n in frames {
                    let path = manifest.frame_path(dir, format, n).ok_or_else(|| {
                        CliError::user(format!(
                            "{}: no {format} file name for frame {n}",
                            dir.display()
                        ))
                    })?;
                    let data = match *format {
                        "glb" => wisp_export::read_glb_frame(&path),
                        _ => wisp_export::read_ply_frame(&path),
                    }?;
                    let radii = data.radii.as_deref().unwrap_or(&[]);
                    f(
                        n,
                        FrameRef {
                            positions: &data.positions,
                            colors: &data.colors,
                            radii,
                        },
                    )?;
                }
                Ok(())
            }
            Source::Scene { loaded, spec } => simulate(loaded, spec, frames, f),
            Source::Points { points } => {
                if frames.contains(&1) {
                    f(
                        1,
                        FrameRef {
                            positions: points,
                            colors: &[],
                            radii: &[],
                        },
                    )?;
                }
                Ok(())
            }
        }
    }
}

/// Points drawn for a triangle mesh: enough that a surface reads as one.
const MESH_SAMPLES: usize = 20_000;

/// The points of a glTF, OBJ or STL file: a wisp target (`wisp boundary`,
/// `wisp text`) sampled as a scene fills it (volume, surface or area), any
/// other triangle mesh sampled on its surface, and anything else (a point
/// cloud, a cache frame) its vertices.
fn mesh_or_points(path: &Path) -> Result<Vec<Vec3>, CliError> {
    use wisp_scene::target::{load_mesh, Target, TargetError};
    use wisp_shapes::{Fill, MeshShape, Sampling, Shape};
    let user = |e: &dyn std::fmt::Display| CliError::user(format!("{}: {e}", path.display()));
    // OBJ and STL hold no targets and no point clouds: their errors are final.
    let is_obj = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj") || e.eq_ignore_ascii_case("stl"));
    if !is_obj {
        match Target::read(path) {
            Ok(target) => {
                let shape = target.shape().map_err(|e| user(&e))?;
                return Ok(shape.sample(MESH_SAMPLES, 1, Sampling::Uniform));
            }
            // Not a target: a plain mesh or points, tried below.
            Err(TargetError::Format { .. }) => {}
            Err(e) => return Err(CliError::user(e.to_string())),
        }
    }
    match load_mesh(path) {
        Ok(mesh) => {
            let shape = MeshShape::new(&mesh, Fill::Surface).map_err(|e| user(&e))?;
            Ok(shape.sample(MESH_SAMPLES, 1, Sampling::Uniform))
        }
        Err(e) if is_obj => Err(CliError::user(e.to_string())),
        // No triangles: the vertices are the points (read_points names the problem if any).
        Err(_) => wisp_export::read_points(path).map_err(CliError::from),
    }
}

/// One frame's arrays, borrowed; `colors` and `radii` may be empty.
#[derive(Clone, Copy)]
struct FrameRef<'a> {
    positions: &'a [Vec3],
    colors: &'a [Vec4],
    radii: &'a [f32],
}

/// An owned copy of a frame kept for drawing.
struct Kept {
    number: u32,
    positions: Vec<Vec3>,
    colors: Vec<Vec4>,
    radii: Vec<f32>,
}

/// Why the sink stopped the solver: the last wanted frame is done, or the
/// callback failed (its error is kept in the sink).
#[derive(Debug)]
struct Stop;

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("preview stopped the simulation")
    }
}

impl std::error::Error for Stop {}

/// Hands the wanted frames to a callback and stops the run after the last.
struct PickFrames<'a> {
    wanted: &'a [u32],
    f: &'a mut dyn FnMut(u32, FrameRef<'_>) -> Result<(), CliError>,
    error: Option<CliError>,
}

impl FrameSink for PickFrames<'_> {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), wisp_core::SinkError> {
        if self.wanted.binary_search(&frame.number).is_ok() {
            let r = (self.f)(
                frame.number,
                FrameRef {
                    positions: frame.position,
                    colors: frame.color,
                    radii: frame.radius,
                },
            );
            if let Err(e) = r {
                self.error = Some(e);
                return Err(Box::new(Stop));
            }
        }
        if self.wanted.last().is_none_or(|&last| frame.number >= last) {
            return Err(Box::new(Stop));
        }
        Ok(())
    }
}

/// Runs the scene, calling `f` on the wanted frames; frames are never kept here.
fn simulate(
    loaded: &LoadedScene,
    spec: &SimSpec,
    wanted: &[u32],
    f: &mut dyn FnMut(u32, FrameRef<'_>) -> Result<(), CliError>,
) -> Result<(), CliError> {
    let mut sim = crate::scene::new_simulation(loaded, spec.clone())?;
    let mut sink = PickFrames {
        wanted,
        f,
        error: None,
    };
    match sim.run(&mut sink, &mut |_, _| {}) {
        Ok(()) => Ok(()),
        Err(SimError::Sink { source, .. }) if source.is::<Stop>() => match sink.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        },
        Err(e) => Err(crate::cache::sim_error(loaded, e)),
    }
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file or directory".into(),
        _ => e.to_string(),
    }
}

fn preview_error(out: &Path, e: PreviewError) -> CliError {
    CliError::user(format!("{}: {e}", out.display()))
}

/// The frames to draw and how.
fn plan(
    args: &PreviewArgs,
    source: &Source,
    output_is_gif: bool,
) -> Result<(Vec<u32>, Output), CliError> {
    let (first, last) = source.range();
    let name = args.input.display();
    let check = |what: &str, n: u32| {
        if n < first || n > last {
            Err(CliError::user(format!(
                "{what}: {name} holds frames {first}..{last}"
            )))
        } else {
            Ok(())
        }
    };
    if let Source::Points { .. } = source {
        if args.frames.is_some() || args.frame.is_some() || args.sheet.is_some() {
            return Err(CliError::user(format!(
                "{name} is a point file, one picture: --frames, --frame and --sheet do not apply"
            )));
        }
        return Ok((
            vec![1],
            if output_is_gif {
                Output::Gif
            } else {
                Output::Single
            },
        ));
    }
    if output_is_gif && args.sheet.is_some() {
        return Err(CliError::user(
            "--sheet makes a PNG contact sheet: use --out with .png",
        ));
    }
    if let Some(n) = args.frame {
        check(&format!("--frame {n}"), n)?;
        return Ok((
            vec![n],
            if output_is_gif {
                Output::Gif
            } else {
                Output::Single
            },
        ));
    }
    let (a, b) = match args.frames {
        Some((a, b)) => {
            let a = a.unwrap_or(first);
            let b = b.unwrap_or(last);
            let shown = format!("--frames {a}..{b}");
            check(&shown, a)?;
            check(&shown, b)?;
            if a > b {
                return Err(CliError::user(format!(
                    "{shown}: the first frame is after the last"
                )));
            }
            (a, b)
        }
        None => (first, last),
    };
    if output_is_gif {
        return Ok(((a..=b).collect(), Output::Gif));
    }
    Ok(still_frames(args.sheet, a, b))
}

/// A PNG of frames `a..=b`: one frame, or a contact sheet of `sheet`'s
/// frames (default [`DEFAULT_SHEET_FRAMES`]) spread evenly over them.
fn still_frames(sheet: Option<SheetArg>, a: u32, b: u32) -> (Vec<u32>, Output) {
    let count = match sheet {
        Some(SheetArg::Count(n)) => n,
        Some(SheetArg::Grid(c, r)) => c * r,
        None => DEFAULT_SHEET_FRAMES,
    };
    let frames = evenly_spaced(a, b, count);
    let n = frames.len() as u32;
    if n == 1 && sheet.is_none() {
        return (frames, Output::Single);
    }
    let layout = match sheet {
        Some(SheetArg::Grid(cols, _)) => {
            let cols = cols.min(n);
            SheetLayout {
                cols,
                rows: n.div_ceil(cols),
            }
        }
        _ => SheetLayout::for_count(n),
    };
    (frames, Output::Sheet(layout))
}

/// A radius for particles that carry none: about a third of the mean
/// spacing of `count` points spread over the largest face of `bounds`.
fn auto_radius(bounds: Bounds, count: usize) -> f32 {
    let size = bounds.size().max_element();
    let r = 0.35 * size / (count.max(1) as f32).sqrt();
    if r > 0.0 && r.is_finite() {
        r
    } else {
        0.01
    }
}

/// The output file while it is written: a hidden sibling renamed into place
/// by [`commit`], removed if dropped before.
fn create_out(target: &Path) -> Result<AtomicFile, CliError> {
    if target.file_name().is_none() {
        return Err(CliError::user(format!(
            "--out {}: not a file name",
            target.display()
        )));
    }
    if target.is_dir() {
        return Err(CliError::user(format!(
            "--out {}: is a directory",
            target.display()
        )));
    }
    AtomicFile::create(target).map_err(|e| {
        let reason = match &e {
            wisp_io::IoError::Io { error, .. } => io_reason(error),
            other => other.to_string(),
        };
        CliError::user(format!("--out {}: {reason}", target.display()))
    })
}

/// Syncs the picture to disk and renames it into place.
fn commit(file: AtomicFile) -> Result<(), CliError> {
    let target = file.target().to_path_buf();
    file.commit(Durability::Fsync).map_err(|e| {
        CliError::user(format!(
            "{}: {}",
            target.display(),
            crate::tools::os_reason(&e)
        ))
    })
}

/// `wisp preview INPUT --out PICTURE`.
pub fn run(args: &PreviewArgs) -> Result<(), CliError> {
    let started = Instant::now();
    let is_gif = is_gif(&args.out)?;
    let source = Source::open(&args.input, args.force)?;
    let (frames, output) = plan(args, &source, is_gif)?;
    let (w, h) = args.size.unwrap_or(match output {
        Output::Single => (800, 600),
        Output::Sheet(_) => (320, 240),
        Output::Gif => (480, 360),
    });
    let labelled = !matches!(source, Source::Points { .. });
    let framing = Framing::of(&source, &frames)?;
    let painter = Painter::new(args, &framing, (w, h), labelled);
    let out = &args.out;
    let writer = create_out(out)?;
    let (writer, drawn) = match output {
        Output::Gif => write_gif(&painter, &source, &frames, &framing, writer)?,
        Output::Single | Output::Sheet(_) => {
            write_still(&painter, &source, &frames, &framing, output, writer)?
        }
    };
    if drawn != frames.len() {
        return Err(CliError::internal(format!(
            "drew {drawn} of {} frames",
            frames.len()
        )));
    }
    commit(writer)?;
    if !args.quiet {
        let count_hint = framing.count_hint;
        let what = match output {
            _ if !labelled => format!("{count_hint} points"),
            Output::Single => format!("frame {}", frames[0]),
            Output::Sheet(l) => format!("{} frames on a {}x{} sheet", frames.len(), l.cols, l.rows),
            Output::Gif => format!("{} frames at {} fps", frames.len(), source.fps()),
        };
        say!(
            "wisp: wrote {} ({what}, {w}x{h} each, {} view) in {:.2} s",
            out.display(),
            args.view,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Whether `--out` names a GIF (else a PNG); anything else is refused.
fn is_gif(out: &Path) -> Result<bool, CliError> {
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => Ok(false),
        Some("gif") => Ok(true),
        _ => Err(CliError::user(format!(
            "--out {}: expected a .png or .gif file name",
            out.display()
        ))),
    }
}

/// What framing needs before the first frame is drawn: the bounds of every
/// frame drawn, a particle count for the default radius and, for a scene
/// small enough, the frames themselves (simulated once, drawn from memory).
struct Framing {
    bounds: Bounds,
    count_hint: usize,
    kept: Option<Vec<Kept>>,
}

impl Framing {
    fn of(source: &Source, frames: &[u32]) -> Result<Self, CliError> {
        let mut kept: Option<Vec<Kept>> = None;
        let mut count_hint = 0usize;
        let bounds = match source {
            Source::Cache { manifest, .. } => {
                count_hint = manifest.particle_count as usize;
                manifest
                    .frames
                    .iter()
                    .filter(|e| frames.binary_search(&e.frame).is_ok())
                    .filter_map(|e| e.bounds)
                    .map(|b| Bounds {
                        min: Vec3::from(b.min),
                        max: Vec3::from(b.max),
                    })
                    .reduce(Bounds::union)
            }
            Source::Points { points } => {
                count_hint = points.len();
                Bounds::of(points)
            }
            Source::Scene { spec, .. } => {
                let n = spec.particles.len() as u64;
                let keep = n * frames.len() as u64 * 32 <= KEEP_BUDGET_BYTES;
                let mut bounds: Option<Bounds> = None;
                let mut store = Vec::new();
                source.for_each_frame(frames, &mut |number, f| {
                    count_hint = count_hint.max(f.positions.len());
                    if let Some(b) = Bounds::of(f.positions) {
                        bounds = Some(bounds.map_or(b, |a| a.union(b)));
                    }
                    if keep {
                        store.push(Kept {
                            number,
                            positions: f.positions.to_vec(),
                            colors: f.colors.to_vec(),
                            radii: f.radii.to_vec(),
                        });
                    }
                    Ok(())
                })?;
                if keep {
                    kept = Some(store);
                }
                bounds
            }
        };
        // Nothing anywhere: frame the origin.
        let bounds = bounds.unwrap_or(Bounds {
            min: Vec3::splat(-1.0),
            max: Vec3::splat(1.0),
        });
        Ok(Self {
            bounds,
            count_hint,
            kept,
        })
    }

    /// Calls `each` on every frame drawn: from memory when kept, else from
    /// the source.
    fn each_frame(
        &self,
        source: &Source,
        frames: &[u32],
        each: &mut dyn FnMut(u32, FrameRef<'_>) -> Result<(), CliError>,
    ) -> Result<(), CliError> {
        match &self.kept {
            Some(kept) => kept.iter().try_for_each(|k| each(k.number, k.as_ref())),
            None => source.for_each_frame(frames, each),
        }
    }
}

/// Draws one frame as the arguments ask.
struct Painter<'a> {
    camera: Camera,
    options: RenderOptions,
    size: (u32, u32),
    labelled: bool,
    background: [u8; 3],
    out: &'a Path,
}

impl<'a> Painter<'a> {
    fn new(args: &'a PreviewArgs, framing: &Framing, (w, h): (u32, u32), labelled: bool) -> Self {
        let bounds = framing.bounds;
        let camera = Camera::fit(args.view, bounds, w as f32 / h as f32, DEFAULT_MARGIN);
        let options = RenderOptions {
            width: w,
            height: h,
            background: args.background,
            point_size: args.point_size,
            default_radius: auto_radius(bounds, framing.count_hint),
            grid: (!args.no_grid).then(|| Grid::for_bounds(bounds)),
            opacity: args.opacity,
            depth_cue: args.depth_cue,
            ..RenderOptions::default()
        };
        Self {
            camera,
            options,
            size: (w, h),
            labelled,
            background: args.background,
            out: &args.out,
        }
    }

    fn error(&self, e: PreviewError) -> CliError {
        preview_error(self.out, e)
    }

    fn draw(&self, number: u32, f: FrameRef<'_>) -> Result<RgbaImage, CliError> {
        let points = Points::new(f.positions, f.colors, f.radii).map_err(|e| self.error(e))?;
        let mut img = render(&points, &self.camera, &self.options).map_err(|e| self.error(e))?;
        if self.labelled {
            label_picture(&mut img, (0, 0), self.size, &number.to_string());
        }
        Ok(img)
    }
}

/// Every frame into one GIF; returns the writer and the frames drawn.
fn write_gif(
    painter: &Painter<'_>,
    source: &Source,
    frames: &[u32],
    framing: &Framing,
    writer: AtomicFile,
) -> Result<(AtomicFile, usize), CliError> {
    let (w, h) = painter.size;
    let mut drawn = 0usize;
    let mut gif = GifWriter::new(writer, w, h, source.fps()).map_err(|e| painter.error(e))?;
    framing.each_frame(source, frames, &mut |number, f| {
        gif.push(&painter.draw(number, f)?)
            .map_err(|e| painter.error(e))?;
        drawn += 1;
        Ok(())
    })?;
    Ok((gif.finish().map_err(|e| painter.error(e))?, drawn))
}

/// One frame, or a contact sheet of them, into one PNG; returns the writer
/// and the frames drawn.
fn write_still(
    painter: &Painter<'_>,
    source: &Source,
    frames: &[u32],
    framing: &Framing,
    output: Output,
    mut writer: AtomicFile,
) -> Result<(AtomicFile, usize), CliError> {
    let (w, h) = painter.size;
    let mut drawn = 0usize;
    let mut picture: Option<RgbaImage> = None;
    let mut sheet = match output {
        Output::Sheet(layout) => Some(
            ContactSheet::new(layout, w, h, painter.background)
                .map_err(|e| CliError::user(format!("--sheet: {e}")))?,
        ),
        _ => None,
    };
    framing.each_frame(source, frames, &mut |number, f| {
        let img = painter.draw(number, f)?;
        match sheet.as_mut() {
            Some(s) => s
                .place(drawn as u32, &img, "")
                .map_err(|e| painter.error(e))?,
            None => picture = Some(img),
        }
        drawn += 1;
        Ok(())
    })?;
    let img = match sheet {
        Some(s) => s.into_image(),
        None => picture.ok_or_else(|| CliError::internal("no frame was drawn"))?,
    };
    write_png(&img, &mut writer).map_err(|e| painter.error(e))?;
    Ok((writer, drawn))
}

impl Kept {
    fn as_ref(&self) -> FrameRef<'_> {
        FrameRef {
            positions: &self.positions,
            colors: &self.colors,
            radii: &self.radii,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheets_and_colours_parse() {
        assert_eq!(parse_sheet("4x3"), Ok(SheetArg::Grid(4, 3)));
        assert_eq!(parse_sheet("12"), Ok(SheetArg::Count(12)));
        assert!(
            parse_sheet("0").is_err()
                && parse_sheet("4x0").is_err()
                && parse_sheet("40x40").is_err()
        );
        assert_eq!(parse_background("1, 2,3"), Ok([1, 2, 3]));
        assert_eq!(parse_background("#ff8000"), Ok([255, 128, 0]));
        assert!(parse_background("256,0,0").is_err() && parse_background("#ff80").is_err());
        assert!(parse_point_size("0").is_err() && parse_point_size("nan").is_err());
        assert_eq!(parse_point_size("2.5"), Ok(2.5));
        assert_eq!(parse_view("persp"), Ok(View::Perspective));
        assert!(parse_view("iso").is_err());
    }

    #[test]
    fn auto_radius_shrinks_with_count() {
        let b = Bounds {
            min: Vec3::ZERO,
            max: Vec3::new(1.0, 2.0, 0.5),
        };
        assert!((auto_radius(b, 10_000) - 0.007).abs() < 1e-6);
        assert!(auto_radius(b, 100) > auto_radius(b, 10_000));
        assert_eq!(auto_radius(Bounds::point(Vec3::ZERO), 5), 0.01);
    }
}
