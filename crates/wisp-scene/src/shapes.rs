//! Scene shapes → `wisp-shapes` shapes. This is where the files shapes name
//! (fonts, images, meshes, saved targets) are read, relative to the scene's
//! folder; every error is at the field that names the file, or at the field
//! whose value makes no shape.

use crate::convert::v3;
use crate::error::{ErrorKind, SceneError};
use crate::load::LoadedScene;
use crate::target::{load_mesh, Target, TargetError};
use crate::types::{self, Shape};
use glam::{Vec2, Vec3};
use std::path::Path;
use std::sync::Arc;
use wisp_shapes::{
    Cuboid, Fill, Font, ImageOptions, ImageShape, MeshShape, PlanarShape, ShapeError, Sphere,
    TextOptions, TriMesh,
};

/// A shape built from a scene, ready for sampling, inside tests and distances.
#[derive(Clone)]
pub struct BuiltShape {
    /// The shape.
    pub shape: Arc<dyn wisp_shapes::Shape>,
    /// The same shape when it is an image: its pixels and colours (one
    /// particle per pixel, image colours).
    pub image: Option<Arc<ImageShape>>,
}

impl std::fmt::Debug for BuiltShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (lo, hi) = self.shape.bounds();
        write!(
            f,
            "BuiltShape(dimension {}, measure {}, bounds {lo}..{hi})",
            self.shape.dimension(),
            self.shape.measure()
        )
    }
}

/// An error about the file at `at`, naming it.
fn file_error(at: String, file: &Path, e: impl std::fmt::Display) -> SceneError {
    SceneError::at(at, ErrorKind::Reference, format!("{}: {e}", file.display()))
}

fn read(loaded: &LoadedScene, at: &str, file: &Path) -> Result<Vec<u8>, SceneError> {
    let path = loaded.readable(at, file)?;
    wisp_io::input::read_regular(&path, wisp_io::input::MAX_INPUT_BYTES).map_err(|e| {
        SceneError::at(
            at,
            ErrorKind::Reference,
            format!("cannot read {}: {e}", path.display()),
        )
    })
}

/// A geometry problem (not a file one) at `at`.
fn shape_error(at: String, e: ShapeError) -> SceneError {
    SceneError::at(at, ErrorKind::Invalid, e.to_string())
}

/// The error of a mesh or target file: unreadable files are references,
/// contents that make no shape are invalid; both name the file.
fn target_error(at: String, e: TargetError) -> SceneError {
    let kind = match &e {
        TargetError::Io { .. } | TargetError::Format { .. } => ErrorKind::Reference,
        TargetError::File {
            source: ShapeError::Mesh(_),
            ..
        } => ErrorKind::Reference,
        _ => ErrorKind::Invalid,
    };
    let message = match &e {
        TargetError::Io { path, source } => format!("cannot read {}: {source}", path.display()),
        other => other.to_string(),
    };
    SceneError::at(at, kind, message)
}

/// Read an image file and build its shape (errors at `{at}.path`).
pub(crate) fn image(
    loaded: &LoadedScene,
    at: &str,
    img: &types::ImageShape,
) -> Result<Arc<ImageShape>, SceneError> {
    let path_at = format!("{at}.path");
    let bytes = read(loaded, &path_at, &img.path)?;
    let opts = ImageOptions {
        width: img.width,
        center: v3(img.center),
        threshold: img.threshold,
        invert: img.invert,
        depth: img.depth,
    };
    let kind = |e: &ShapeError| match e {
        ShapeError::Image(_) => ErrorKind::Reference,
        _ => ErrorKind::Invalid,
    };
    ImageShape::from_bytes(&bytes, &opts)
        .map(Arc::new)
        .map_err(|e| {
            SceneError::at(
                path_at,
                kind(&e),
                format!("{}: {e}", loaded.resolve(&img.path).display()),
            )
        })
}

/// Read a mesh file, scaled then translated (errors at `at`, the `path` field).
pub(crate) fn mesh(
    loaded: &LoadedScene,
    at: &str,
    file: &Path,
    scale: f32,
    translate: types::Vec3,
) -> Result<TriMesh, SceneError> {
    let m = load_mesh(&loaded.readable(at, file)?).map_err(|e| target_error(at.to_string(), e))?;
    Ok(m.transformed(Vec3::splat(scale), v3(translate)))
}

/// A mesh file's shape filled as `fill`: errors at `at`, naming the file;
/// an ambiguous open volume becomes a warning ([`crate::build_warnings`]).
fn mesh_shape(
    loaded: &LoadedScene,
    at: &str,
    file: &Path,
    (scale, translate): (f32, types::Vec3),
    fill: Fill,
) -> Result<MeshShape, SceneError> {
    let m = mesh(loaded, at, file, scale, translate)?;
    let path = loaded.resolve(file);
    let shape = MeshShape::new(&m, fill)
        .map_err(|e| SceneError::at(at, ErrorKind::Invalid, format!("{}: {e}", path.display())))?;
    if let Some(w) = shape.ambiguity_warning() {
        loaded.note(format!(
            "{}: {at}: {}: {w}",
            loaded.file.display(),
            path.display()
        ));
    }
    Ok(shape)
}

/// A mesh as a solid (colliders), closed or not: errors at `at`, naming the file.
pub(crate) fn solid_mesh(
    loaded: &LoadedScene,
    at: &str,
    file: &Path,
    scale: f32,
    translate: types::Vec3,
) -> Result<MeshShape, SceneError> {
    mesh_shape(loaded, at, file, (scale, translate), Fill::Volume)
}

/// Build the shape of a scene at JSON path `path` (the value holding
/// `{ "kind": ... }`, e.g. `keyframes[0].boundary.shape`), reading the files
/// it names relative to the scene's folder. Errors are located in the scene
/// file, at the field naming the file or the one whose value makes no shape
/// (`….text.text` for a character the font lacks, `….polygon.points` for a
/// polygon with no area).
pub fn build_shape(
    loaded: &LoadedScene,
    path: &str,
    shape: &Shape,
) -> Result<BuiltShape, SceneError> {
    build_unlocated(loaded, path, shape).map_err(|e| loaded.locate(e))
}

pub(crate) fn build_unlocated(
    loaded: &LoadedScene,
    path: &str,
    shape: &Shape,
) -> Result<BuiltShape, SceneError> {
    let at = format!("{path}.{}", shape.kind());
    let plain = |s: Arc<dyn wisp_shapes::Shape>| BuiltShape {
        shape: s,
        image: None,
    };
    Ok(match shape {
        Shape::Sphere(s) => plain(Arc::new(
            Sphere::new(v3(s.center), s.radius)
                .map_err(|e| shape_error(format!("{at}.radius"), e))?,
        )),
        Shape::Box(b) => plain(Arc::new(
            Cuboid::new(v3(b.min), v3(b.max)).map_err(|e| shape_error(format!("{at}.max"), e))?,
        )),
        Shape::Polygon(p) => plain(Arc::new(polygon(&at, p)?)),
        Shape::Text(t) => plain(Arc::new(text(loaded, &at, t)?)),
        Shape::Image(img) => {
            let s = image(loaded, &at, img)?;
            BuiltShape {
                shape: s.clone(),
                image: Some(s),
            }
        }
        Shape::Mesh(m) => {
            let path_at = format!("{at}.path");
            let placed = (m.scale, m.translate);
            let s = mesh_shape(loaded, &path_at, &m.path, placed, m.fill.into())?;
            plain(Arc::new(s))
        }
        Shape::File(f) => {
            let resolved = loaded.readable(&at, f)?;
            let target = Target::read(&resolved).map_err(|e| target_error(at.clone(), e))?;
            let s = target
                .shape()
                .map_err(|e| file_error(at.clone(), &resolved, e))?;
            plain(s)
        }
    })
}

/// A polygon shape at `at` (errors at its `points` or the hole that makes no
/// outline).
fn polygon(at: &str, p: &types::PolygonShape) -> Result<PlanarShape, SceneError> {
    let outline: Vec<Vec2> = p.points.iter().map(|q| Vec2::from_array(*q)).collect();
    let holes: Vec<Vec<Vec2>> = p
        .holes
        .iter()
        .map(|h| h.iter().map(|q| Vec2::from_array(*q)).collect())
        .collect();
    PlanarShape::polygon(&outline, &holes, v3(p.center), p.depth).map_err(|e| {
        let field = match &e {
            ShapeError::TooFewPoints { ring, .. } if *ring > 0 => {
                format!("{at}.holes[{}]", ring - 1)
            }
            _ => format!("{at}.points"),
        };
        shape_error(field, e)
    })
}

/// A text shape at `at`, set in its font (the embedded one unless it names a
/// file): errors at `font` for the font file, at `text` for what it cannot set.
fn text(loaded: &LoadedScene, at: &str, t: &types::TextShape) -> Result<PlanarShape, SceneError> {
    let font = match &t.font {
        None => Font::embedded(),
        Some(f) => {
            let font_at = format!("{at}.font");
            let bytes = read(loaded, &font_at, f)?;
            Font::from_bytes(bytes).map_err(|e| file_error(font_at, &loaded.resolve(f), e))?
        }
    };
    let opts = TextOptions {
        size: t.size,
        center: v3(t.center),
        depth: t.depth,
        ..TextOptions::default()
    };
    PlanarShape::text(&t.text, &font, &opts).map_err(|e| match (&e, &t.font) {
        (ShapeError::Font(_), Some(f)) => file_error(format!("{at}.font"), &loaded.resolve(f), e),
        _ => shape_error(format!("{at}.text"), e),
    })
}
