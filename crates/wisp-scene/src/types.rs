//! The serde types of a scene file (format v1).
//!
//! The names here are the contract of `shared/scene-format.md`: users' files
//! and tests rely on them. Every struct refuses unknown fields, so a typo is an
//! error that names the fields it could have been. Doc comments become the
//! descriptions of [`crate::json_schema`]; each says the unit and the default.
//!
//! Vectors are plain `[f32; 3]` arrays (metres, metres per second, ...), +Y up.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A point or direction, `[x, y, z]`; +Y is up.
pub type Vec3 = [f32; 3];

/// A point in the plane of a 2D shape, `[x, y]`, metres.
pub type Vec2 = [f32; 2];

/// A scene file, format v1: particle groups, the physics acting on them, the
/// keyframes that direct them, and what to write.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene format version. Must be 1.
    #[schemars(range(min = 1, max = 1))]
    pub wisp: u32,
    /// Seed of every random draw (emission, selection, assignment, randomness,
    /// turbulence): the same scene and seed give bit-identical caches. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// Frames per second, > 0. Default 24.
    #[serde(default = "default_fps")]
    pub fps: f32,
    /// Integration steps per frame, 1 to 1000; the step is `1 / (fps · substeps)` seconds.
    /// Default 4.
    #[serde(default = "default_substeps")]
    #[schemars(range(min = 1, max = 1000))]
    pub substeps: u32,
    /// Number of frames written, ≥ 1. Frame 1 is the state at t = 0, so the scene
    /// lasts `(frames - 1) / fps` seconds. Required.
    #[schemars(range(min = 1))]
    pub frames: u32,
    /// Particle groups, emitted at t = 0 in this order (their particles get
    /// consecutive ids). At least one; names must be unique.
    #[schemars(length(min = 1))]
    pub groups: Vec<Group>,
    /// Forces acting on every particle (unit mass, so accelerations). Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub forces: Vec<Force>,
    /// Solid obstacles, resolved in order after every step. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub colliders: Vec<Collider>,
    /// Keyframes directing the particles. Default none (free physics).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub keyframes: Vec<Keyframe>,
    /// What to write. Default: glb frames with velocity, id and radius, into a
    /// folder named after the scene file beside it.
    #[serde(default)]
    pub output: Output,
    /// Let the scene's file paths leave its folder (absolute paths, `..` above
    /// the folder). Default false: a scene reads and writes only inside its folder.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub allow_outside_paths: bool,
}

fn default_fps() -> f32 {
    24.0
}
fn default_substeps() -> u32 {
    4
}

/// A group of particles emitted together, sharing defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Group {
    /// Unique name, used by keyframes (`"group": "smoke"`) and in the cache manifest.
    pub name: String,
    /// Number of particles, ≥ 1. May be omitted only when `emit` is an image
    /// (one particle per pixel over the threshold).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 1))]
    pub count: Option<u64>,
    /// The shape the particles start in, uniformly distributed inside it; with
    /// a `motion` beside its kind key, each particle is born where the shape is
    /// at its birth time.
    pub emit: Moving,
    /// Initial velocity of every particle, m/s. Default [0, 0, 0].
    #[serde(default)]
    pub velocity: Vec3,
    /// Random extra initial velocity, uniform in a ball of this radius, m/s. Default 0.
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub velocity_jitter: f32,
    /// Colour: an RGB or RGBA constant (linear, 0–1), or `{ "image": ... }` where
    /// each particle takes the colour of the pixel it started on. Default [1, 1, 1, 1].
    #[serde(default)]
    pub color: Paint,
    /// Particle radius, m, > 0. Default 0.01.
    #[serde(default = "default_radius")]
    pub radius: f32,
    /// Initial spin about a random axis per particle (seeded). Default: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spin: Option<SpinSettings>,
    /// Initial orientation: a unit quaternion `[x, y, z, w]` or `"random"`
    /// (uniform over rotations, seeded). Default `[0, 0, 0, 1]` once the scene
    /// uses orientation (a `spin`, an `orientation` keyframe or `orientation` here).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<InitialOrientation>,
    /// Births over time instead of all at t = 0: `{ "start": a, "end": b }`
    /// with `count` (born evenly over [a, b)), or `{ "rate": r, "start": a,
    /// "end": b }` (r per second; `count` is then round(r·(b − a)) and may be
    /// left out). Default: every particle exists from the first frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emission: Option<Emission>,
    /// How long each particle lives after its birth: seconds, or
    /// `{ "mean": s, "jitter": j }` (uniform in [s − j, s + j], seeded per
    /// particle). A keyframe's members live at least through its end and
    /// hold. Default: particles never die.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lifetime: Option<Lifetime>,
    /// How much of a moving emitter's velocity (where each particle is born)
    /// the particle starts with, added to `velocity`: 0 none, 1 all. Default 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub inherit_velocity: f32,
}

fn is_zero(x: &f32) -> bool {
    *x == 0.0
}

/// When a group's particles are born.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Emission {
    /// Particles per second, > 0. Default: the group's `count` over [start, end).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<f32>,
    /// First birth, seconds, ≥ 0. Required.
    pub start: f32,
    /// Births stop, seconds, ≥ `start` (> `start` with `rate`). Required.
    pub end: f32,
}

/// How long a group's particles live.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum Lifetime {
    /// Seconds, > 0, the same for every particle.
    Seconds(f32),
    /// Uniform in [mean − jitter, mean + jitter] per particle.
    Random(RandomLifetime),
}

/// A random lifetime.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RandomLifetime {
    /// Mean lifetime, seconds, > 0. Required.
    pub mean: f32,
    /// Half the spread, seconds, ≥ 0 and below `mean`. Default 0.
    #[serde(default)]
    pub jitter: f32,
}

/// Initial spin of a group's particles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SpinSettings {
    /// Angular speed, rad/s, ≥ 0. Required.
    pub speed: f32,
    /// Random extra speed, uniform in ±jitter, rad/s, ≥ 0. Default 0.
    #[serde(default)]
    pub jitter: f32,
}

/// A group's initial orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InitialOrientation {
    /// `[x, y, z, w]` (normalised).
    Quat([f32; 4]),
    /// `"random"`: uniform over rotations, seeded per particle.
    Random,
}

fn default_radius() -> f32 {
    0.01
}

/// A linear colour: `[r, g, b]` (alpha 1, or left alone by a colour keyframe)
/// or `[r, g, b, a]`. Components are usually 0–1; alpha is 0–1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum Color {
    /// `[r, g, b]`.
    Rgb([f32; 3]),
    /// `[r, g, b, a]`.
    Rgba([f32; 4]),
}

impl Color {
    /// The colour as RGBA, alpha 1 when it was given as RGB.
    pub fn rgba(self) -> [f32; 4] {
        match self {
            Color::Rgb([r, g, b]) => [r, g, b, 1.0],
            Color::Rgba(c) => c,
        }
    }

    /// The components as given (3 or 4).
    pub fn components(&self) -> &[f32] {
        match self {
            Color::Rgb(c) => c,
            Color::Rgba(c) => c,
        }
    }
}

impl Default for Color {
    fn default() -> Self {
        Color::Rgba([1.0, 1.0, 1.0, 1.0])
    }
}

/// A colour source: a constant, or the colours of an image.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
#[serde(untagged, deny_unknown_fields)]
pub enum Paint {
    /// An RGB or RGBA constant.
    Constant(Color),
    /// Colours of an image placed like an image shape: a particle takes the
    /// colour of the pixel under it (projected along Z).
    Image {
        /// The image and its placement.
        image: ImageShape,
    },
}

impl Default for Paint {
    fn default() -> Self {
        Paint::Constant(Color::default())
    }
}

/// A region of space: used by emitters, boundary keyframes, morphs and density
/// regions. 2D shapes (polygon, text, image) lie in the plane z = `center[2]`,
/// facing +Z, unless given a `depth`, in which case they are extruded
/// symmetrically to that thickness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// A solid ball.
    Sphere(SphereShape),
    /// A solid axis-aligned box.
    Box(BoxShape),
    /// A 2D polygon with optional holes.
    Polygon(PolygonShape),
    /// Text set in a font.
    Text(TextShape),
    /// The pixels of an image over a threshold.
    Image(ImageShape),
    /// A triangle mesh from a file.
    Mesh(MeshShape),
    /// A target saved by `wisp boundary` / `wisp text`: a `.glb` file (relative
    /// to the scene file's folder) whose `wisp_target` extras say how its
    /// triangles fill (`volume`, `surface` or flat `area`). Placed as saved.
    File(PathBuf),
}

impl Shape {
    /// The shape's key in the file (`"sphere"`, `"text"`, ...).
    pub fn kind(&self) -> &'static str {
        match self {
            Shape::Sphere(_) => "sphere",
            Shape::Box(_) => "box",
            Shape::Polygon(_) => "polygon",
            Shape::Text(_) => "text",
            Shape::Image(_) => "image",
            Shape::Mesh(_) => "mesh",
            Shape::File(_) => "file",
        }
    }
}

/// A shape that may move: its kind key (`"sphere"`, `"text"`, ...) and,
/// beside it, an optional `motion` (with `interpolation` and `pivot`).
/// Dereferences to the [`Shape`]. Deserialized by hand (`de.rs`).
#[derive(Debug, Clone, PartialEq)]
pub struct Moving {
    /// The shape at rest.
    pub shape: Shape,
    /// How it moves; `None`: it stands still.
    pub motion: Option<Motion>,
}

impl std::ops::Deref for Moving {
    type Target = Shape;
    fn deref(&self) -> &Shape {
        &self.shape
    }
}

impl From<Shape> for Moving {
    fn from(shape: Shape) -> Moving {
        Moving {
            shape,
            motion: None,
        }
    }
}

/// A shape's motion: poses keyed in time, applied to the shape at rest
/// (scale, then rotation, about `pivot`, then translation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Motion {
    /// Poses in increasing `t`; held before the first and after the last. At
    /// least one.
    pub motion: Vec<MotionKey>,
    /// Between keys: `linear` (the default) or `smooth` (ease in and out of
    /// every key).
    #[serde(default)]
    pub interpolation: Interpolation,
    /// The point rotation and scale turn about, m. Default [0, 0, 0].
    #[serde(default)]
    pub pivot: Vec3,
}

/// One pose of a [`Motion`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotionKey {
    /// Time, seconds. Required.
    pub t: f32,
    /// Offset, m. Default [0, 0, 0].
    #[serde(default)]
    pub translate: Vec3,
    /// Rotation, degrees about X, then Y, then Z. Default [0, 0, 0].
    #[serde(default)]
    pub rotate: Vec3,
    /// Uniform scale, > 0. Default 1.
    #[serde(default = "one")]
    pub scale: f32,
}

/// How poses are interpolated between keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Constant speed from key to key.
    #[default]
    Linear,
    /// Smoothstep between keys: at rest at every key.
    Smooth,
}

/// A solid ball.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SphereShape {
    /// Centre, m. Default [0, 0, 0].
    #[serde(default)]
    pub center: Vec3,
    /// Radius, m, > 0. Required.
    pub radius: f32,
}

/// A solid axis-aligned box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    /// Minimum corner, m. Required.
    pub min: Vec3,
    /// Maximum corner, m; not below `min` on any axis (equal gives a flat box). Required.
    pub max: Vec3,
}

/// A 2D polygon with holes, in the plane z = `center[2]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PolygonShape {
    /// Outline, at least 3 points `[x, y]`, m, relative to `center`. Required.
    #[schemars(length(min = 3))]
    pub points: Vec<Vec2>,
    /// Holes, each an outline of at least 3 points. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub holes: Vec<Vec<Vec2>>,
    /// Where the polygon's origin goes, m. Default [0, 0, 0].
    #[serde(default)]
    pub center: Vec3,
    /// Extrusion thickness, m, ≥ 0; 0 = flat. Default 0.
    #[serde(default)]
    pub depth: f32,
}

/// Text set in a font, as a filled 2D shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TextShape {
    /// The text, not empty. Required.
    pub text: String,
    /// A TrueType/OpenType font file, relative to the scene file's folder.
    /// Default: the font embedded in wisp.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub font: Option<PathBuf>,
    /// Cap height, m, > 0. Required.
    pub size: f32,
    /// Centre of the text block, m. Default [0, 0, 0].
    #[serde(default)]
    pub center: Vec3,
    /// Extrusion thickness, m, ≥ 0; 0 = flat. Default 0.
    #[serde(default)]
    pub depth: f32,
}

/// An image placed in space: its pixels over the threshold form the shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ImageShape {
    /// PNG, JPEG or GIF file, relative to the scene file's folder. Required.
    pub path: PathBuf,
    /// Width of the placed image, m, > 0 (height follows the aspect ratio). Required.
    pub width: f32,
    /// Centre of the placed image, m. Default [0, 0, 0].
    #[serde(default)]
    pub center: Vec3,
    /// A pixel belongs to the shape when alpha × luminance is above this, 0–1
    /// (0.5 splits at perceptual mid-grey). Default 0.5.
    #[serde(default = "default_threshold")]
    #[schemars(range(min = 0.0, max = 1.0))]
    pub threshold: f32,
    /// Use alpha × (1 − luminance) instead: dark pixels form the shape. Default false.
    #[serde(default)]
    pub invert: bool,
    /// Extrusion thickness, m, ≥ 0; 0 = flat. Default 0.
    #[serde(default)]
    pub depth: f32,
}

fn default_threshold() -> f32 {
    0.5
}

/// A triangle mesh (OBJ, glTF, GLB, STL or PLY), closed or not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MeshShape {
    /// `.obj`, `.gltf`, `.glb`, `.stl` or `.ply` file, relative to the scene file's folder. Required.
    pub path: PathBuf,
    /// Fill the inside (`volume`; an open mesh by its winding number) or the surface. Default `volume`.
    #[serde(default)]
    pub fill: MeshFill,
    /// Uniform scale applied before `translate`, > 0. Default 1.
    #[serde(default = "one")]
    pub scale: f32,
    /// Offset applied after scaling, m. Default [0, 0, 0].
    #[serde(default)]
    pub translate: Vec3,
}

fn one() -> f32 {
    1.0
}

/// Which part of a mesh a shape covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MeshFill {
    /// The enclosed volume (an open mesh's by its generalized winding number).
    #[default]
    Volume,
    /// The surface, area-weighted (open meshes are fine).
    Surface,
}

/// A force; particles have unit mass, so forces are accelerations (m/s²).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Force {
    /// Constant acceleration.
    Gravity(Gravity),
    /// Constant lift of hot smoke (a separate entry so it can be tuned apart from gravity).
    Buoyancy(Buoyancy),
    /// Air resistance `-linear·v - quadratic·|v|·v`.
    Drag(Drag),
    /// Pulls velocity toward the wind's: `strength·(velocity - v)`.
    Wind(Wind),
    /// Divergence-free curl-noise swirl.
    Turbulence(Turbulence),
    /// Swirl around an axis.
    Vortex(Vortex),
    /// Pull toward (negative strength: push away from) a point.
    Attractor(Attractor),
    /// Spin drag on particles that carry orientations: `α = −linear·ω`.
    AngularDrag(AngularDrag),
}

/// Spin drag.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AngularDrag {
    /// 1/s, ≥ 0. Required.
    pub linear: f32,
}

impl Force {
    /// The force's key in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            Force::Gravity(_) => "gravity",
            Force::Buoyancy(_) => "buoyancy",
            Force::Drag(_) => "drag",
            Force::Wind(_) => "wind",
            Force::Turbulence(_) => "turbulence",
            Force::Vortex(_) => "vortex",
            Force::Attractor(_) => "attractor",
            Force::AngularDrag(_) => "angular_drag",
        }
    }
}

/// Constant acceleration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gravity {
    /// m/s². Default [0, -9.81, 0].
    #[serde(default = "default_gravity")]
    pub acceleration: Vec3,
}

fn default_gravity() -> Vec3 {
    [0.0, -9.81, 0.0]
}

/// Constant lift.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Buoyancy {
    /// m/s². Required.
    pub acceleration: Vec3,
}

/// Air resistance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Drag {
    /// Linear coefficient, 1/s, ≥ 0. Default 0.
    #[serde(default)]
    pub linear: f32,
    /// Quadratic coefficient, 1/m, ≥ 0. Default 0.
    #[serde(default)]
    pub quadratic: f32,
}

/// Wind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Wind {
    /// Wind velocity, m/s. Required.
    pub velocity: Vec3,
    /// How fast particles pick up the wind's velocity, 1/s, ≥ 0. Default 1.
    #[serde(default = "one")]
    pub strength: f32,
}

/// Curl-noise turbulence: `amplitude·curl(N(frequency·p, evolution·t))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Turbulence {
    /// m/s². Required.
    pub amplitude: f32,
    /// Spatial frequency of the noise, 1/m, > 0. Default 1.
    #[serde(default = "one")]
    pub frequency: f32,
    /// How fast the field changes, 1/s, ≥ 0 (0 = frozen). Default 0.
    #[serde(default)]
    pub evolution: f32,
    /// Selects the noise field. Default: derived from the scene seed and the
    /// force's index in `forces`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u32>,
    /// Spin particles that carry orientations with the field's local rotation:
    /// angular acceleration `torque · ½ curl(a)`. Default 0 (none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque: Option<f32>,
}

/// Swirl around an axis: tangential acceleration `strength / (1 + d)^falloff`,
/// d the distance to the axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Vortex {
    /// A point on the axis, m. Default [0, 0, 0].
    #[serde(default)]
    pub center: Vec3,
    /// Axis direction (not zero; normalised); the swirl is right-handed. Default [0, 1, 0].
    #[serde(default = "default_axis")]
    pub axis: Vec3,
    /// m/s². Required.
    pub strength: f32,
    /// Exponent, ≥ 0; 0 = no falloff. Default 1.
    #[serde(default = "one")]
    pub falloff: f32,
}

fn default_axis() -> Vec3 {
    [0.0, 1.0, 0.0]
}

/// Pull toward a point: `strength / (1 + d)^falloff` along the direction to `center`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Attractor {
    /// m. Default [0, 0, 0].
    #[serde(default)]
    pub center: Vec3,
    /// m/s²; negative pushes away. Required.
    pub strength: f32,
    /// Exponent, ≥ 0; 0 = no falloff. Default 2.
    #[serde(default = "two")]
    pub falloff: f32,
}

fn two() -> f32 {
    2.0
}

/// A solid obstacle: one geometry key (`plane`, `sphere`, `box` or `mesh`)
/// beside its contact response, e.g.
/// `{ "plane": { "point": [0, 0, 0], "normal": [0, 1, 0] }, "bounce": 0.2 }`.
///
/// Deserialized by hand (see `de.rs`): serde cannot refuse unknown fields of a
/// struct with a flattened enum.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Collider {
    /// The geometry.
    #[serde(flatten)]
    pub shape: ColliderShape,
    /// How the collider moves (beside its geometry key). Default: it stands still.
    #[serde(flatten)]
    pub motion: Option<Motion>,
    /// Restitution of the normal velocity, 0 (none) to 1 (elastic). Default 0.2.
    pub bounce: f32,
    /// Fraction of the tangential velocity lost on contact, 0 to 1. Default 0.3.
    pub friction: f32,
}

/// Default restitution of a collider.
pub const DEFAULT_BOUNCE: f32 = 0.2;
/// Default friction of a collider.
pub const DEFAULT_FRICTION: f32 = 0.3;

/// The geometry of a collider.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ColliderShape {
    /// The solid half-space below a plane.
    Plane(PlaneCollider),
    /// A solid ball.
    Sphere(SphereShape),
    /// A solid axis-aligned box.
    Box(BoxShape),
    /// A closed triangle mesh.
    Mesh(MeshCollider),
}

impl ColliderShape {
    /// The geometry's key in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            ColliderShape::Plane(_) => "plane",
            ColliderShape::Sphere(_) => "sphere",
            ColliderShape::Box(_) => "box",
            ColliderShape::Mesh(_) => "mesh",
        }
    }
}

/// The solid half-space on the side opposite the normal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlaneCollider {
    /// A point on the plane, m. Default [0, 0, 0].
    #[serde(default)]
    pub point: Vec3,
    /// Normal pointing out of the solid (not zero; normalised). Default [0, 1, 0].
    #[serde(default = "default_axis")]
    pub normal: Vec3,
}

/// A closed triangle mesh collider.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MeshCollider {
    /// `.obj`, `.gltf`, `.glb`, `.stl` or `.ply` file, relative to the scene file's folder. Required.
    pub path: PathBuf,
    /// Uniform scale applied before `translate`, > 0. Default 1.
    #[serde(default = "one")]
    pub scale: f32,
    /// Offset applied after scaling, m. Default [0, 0, 0].
    #[serde(default)]
    pub translate: Vec3,
}

/// How long particles stay on target after a keyframe's `end`: a number of
/// seconds (pinned, at rest), or `{ "duration": s, "spring": k, "damping": d }`
/// (held by a damped spring, still under the scene's forces). Default 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum Hold {
    /// Seconds pinned on target, ≥ 0.
    Seconds(f32),
    /// Sprung hold.
    Spring(SpringHold),
}

impl Default for Hold {
    fn default() -> Self {
        Hold::Seconds(0.0)
    }
}

impl Hold {
    /// The hold's duration in seconds.
    pub fn duration(&self) -> f32 {
        match self {
            Hold::Seconds(s) => *s,
            Hold::Spring(s) => s.duration,
        }
    }
}

/// A sprung hold: particles are pulled toward their targets by a damped spring.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SpringHold {
    /// Seconds, ≥ 0. Required.
    pub duration: f32,
    /// Spring stiffness, 1/s², > 0. Required.
    pub spring: f32,
    /// Damping, 1/s, ≥ 0. Default: critical damping, 2·√spring.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f32>,
}

impl SpringHold {
    /// The damping in effect (critical damping when not given).
    pub fn damping(&self) -> f32 {
        self.damping.unwrap_or(2.0 * self.spring.max(0.0).sqrt())
    }
}

/// Which of a group's particles a keyframe acts on: a deterministic random
/// subset (from the scene seed and the keyframe's index). Default: all.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Select {
    /// This fraction of the group, in (0, 1]; rounded to the nearest count, at least 1.
    Fraction(f32),
    /// Exactly this many, 1 to the group's count.
    Count(u64),
}

/// The scaling function `s_i` that fades physics out over a keyframe (and eases
/// attribute keyframes). Default `linear`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Scaling {
    /// The paper's `s_i = Δt_i / (t_n - t_0)`.
    #[default]
    Linear,
    /// Physics keeps most of its say early.
    EaseIn,
    /// The keyframe takes over quickly, then settles.
    EaseOut,
    /// Smoothstep.
    Smooth,
}

/// Path plausibility testing (paper §6): up to `attempts` candidate paths are
/// simulated `lookahead` steps ahead and rated `g = g(d)·g(p)·g(v)`; a
/// candidate replaces the current path when `g(cand)/g(curr) > accept`.
/// Off when absent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Plausibility {
    /// Candidate paths per particle, 1 to 1000. Default 4.
    #[serde(default = "default_attempts")]
    #[schemars(range(min = 1, max = 1000))]
    pub attempts: u32,
    /// Steps simulated ahead, 1 to 1 000 000; longer than the keyframe means whole-path testing. Default 8.
    #[serde(default = "default_lookahead")]
    #[schemars(range(min = 1, max = 1000000))]
    pub lookahead: u32,
    /// Acceptance ratio `g(cand)/g(curr)` above which a candidate wins, > 0. Default 0.5.
    #[serde(default = "default_accept")]
    pub accept: f32,
    /// Width of the distance term `g(d)`, m, > 0. Default 0.3.
    #[serde(default = "default_sigma_d")]
    pub sigma_d: f32,
    /// Weight of the squared distance from the morph's temporary target in `h_s = exp(-k·d²)`, ≥ 0. Default 10.
    #[serde(default = "default_k")]
    pub k: f32,
    /// Weight of velocity changes in `g(v)`, ≥ 0. Default 1.
    #[serde(default = "one")]
    pub c: f32,
    /// Stop a particle's search once a candidate's rating `g` reaches this level, > 0. Default: try every attempt.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<f32>,
}

fn default_attempts() -> u32 {
    4
}
fn default_lookahead() -> u32 {
    8
}
fn default_accept() -> f32 {
    0.5
}
fn default_sigma_d() -> f32 {
    0.3
}
fn default_k() -> f32 {
    10.0
}

impl Default for Plausibility {
    fn default() -> Self {
        Plausibility {
            attempts: default_attempts(),
            lookahead: default_lookahead(),
            accept: default_accept(),
            sigma_d: default_sigma_d(),
            k: default_k(),
            c: 1.0,
            target: None,
        }
    }
}

/// How destinations are matched to particles. Default `random`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Assignment {
    /// A random permutation (the paper).
    #[default]
    Random,
    /// Near-optimal matching of positions at `start` to destinations: short,
    /// rarely crossing paths.
    Nearest,
    /// Destination j goes to the j-th selected particle (in id order).
    InOrder,
}

/// Staggered arrival (position and boundary keyframes): particle `i` lands at
/// `t_i = end - spread·(1 - q_i)`, `q_i ∈ [0, 1]` the rank of what `by` names,
/// then holds until `end + hold`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Stagger {
    /// What orders the arrivals: the destination's `x`, `y` or `z`, the
    /// particle's `distance` from its destination at `start`, or a seeded
    /// `random` draw. Required.
    pub by: StaggerBy,
    /// Seconds from the first arrival to the last (at `end`), ≥ 0 and shorter
    /// than the window. Required.
    pub spread: f32,
    /// The other way round: the largest value first. Default false.
    #[serde(default)]
    pub reverse: bool,
}

/// How a position or boundary keyframe's paths avoid the scene's colliders:
/// `true` (the default: members whose straight path runs into a collider
/// follow a route bent around it, then land exactly), `false` (straight
/// paths; colliders only bounce particles), or `{ "clearance", "follow" }`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AvoidColliders {
    /// `false`.
    Off,
    /// `true` (default settings) or the settings.
    On(AvoidSettings),
}

impl Default for AvoidColliders {
    fn default() -> Self {
        AvoidColliders::On(AvoidSettings::default())
    }
}

/// Settings of collider avoidance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AvoidSettings {
    /// Distance routes keep from every collider's surface, m (> 0). Default 0.05.
    #[serde(default = "default_clearance")]
    pub clearance: f32,
    /// How tightly routed particles follow their route, 0 (loosely: physics
    /// may push them back toward the collider) to 1. Default 1.
    #[serde(default = "one")]
    #[schemars(range(min = 0.0, max = 1.0))]
    pub follow: f32,
}

impl Default for AvoidSettings {
    fn default() -> Self {
        AvoidSettings {
            clearance: default_clearance(),
            follow: 1.0,
        }
    }
}

fn default_clearance() -> f32 {
    0.05
}

/// What orders a staggered arrival.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StaggerBy {
    /// The destination's x: left to right.
    X,
    /// The destination's y: bottom to top.
    Y,
    /// The destination's z: back to front.
    Z,
    /// Distance from the destination at `start`: the nearest first.
    Distance,
    /// A seeded draw per particle.
    Random,
}

/// How destinations are drawn inside a boundary shape. Default `uniform`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// Uniform random (the paper).
    #[default]
    Uniform,
    /// Poisson-disk sampling: evenly spaced, crisp edges.
    BlueNoise,
}

/// Where a position keyframe sends its particles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PositionTarget {
    /// `"initial"`: each particle back to where it was emitted.
    Initial,
    /// One destination per pixel of an image over its threshold (with colours).
    Image(ImageShape),
    /// Destinations read from a point file (`.ply` or `.glb`), relative to the
    /// scene file's folder.
    Points(PathBuf),
}

/// Velocity to arrive with (soft landing): `[x, y, z]` m/s, `"zero"` or
/// `"free"`. Default `"zero"`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ArrivalVelocity {
    /// `"zero"`: arrive at rest (the default).
    #[default]
    Zero,
    /// Arrive with this velocity, m/s.
    Velocity(Vec3),
    /// `"free"`: only the position is planned; particles arrive at whatever
    /// speed the plan gives them (the fastest at the end, from rest: wisp 0.1).
    Free,
}

impl ArrivalVelocity {
    /// The velocity, m/s; `None` for `"free"`.
    pub fn vector(&self) -> Option<Vec3> {
        match self {
            ArrivalVelocity::Zero => Some([0.0; 3]),
            ArrivalVelocity::Velocity(v) => Some(*v),
            ArrivalVelocity::Free => None,
        }
    }
}

/// One target region of a density keyframe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DensityTarget {
    /// The region.
    pub region: Shape,
    /// Particles that must end inside it, ≥ 1.
    pub count: u64,
}

/// Path refinement of a density keyframe: `{ "schedule", "leaf" }` (adaptive
/// kd-tree), `"none"` (centre of mass only) or `"random"` (each particle its own
/// random destination). Default `{ "schedule": "linear", "leaf": 1 }`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refine {
    /// `"none"`: one centre-of-mass path for all members.
    None,
    /// `"random"`: every member its own random destination, no centre-of-mass path.
    Random,
    /// Adaptive kd-tree refinement.
    Tree(RefineTree),
}

impl Default for Refine {
    fn default() -> Self {
        Refine::Tree(RefineTree::default())
    }
}

/// Adaptive kd-tree refinement: the number of leaves grows from 1 at `start`
/// to one per `leaf` particles at `end`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RefineTree {
    /// How the leaf count grows over the keyframe. Default `linear`.
    #[serde(default)]
    pub schedule: RefineSchedule,
    /// Particles per leaf at `end`, ≥ 1. Default 1.
    #[serde(default = "one_u32")]
    #[schemars(range(min = 1))]
    pub leaf: u32,
}

fn one_u32() -> u32 {
    1
}

impl Default for RefineTree {
    fn default() -> Self {
        RefineTree {
            schedule: RefineSchedule::Linear,
            leaf: 1,
        }
    }
}

/// Growth of the kd-tree leaf count over a density keyframe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RefineSchedule {
    /// Linear in time.
    #[default]
    Linear,
    /// Stays coarse for most of the keyframe, refines near `end`.
    Late,
}

/// Declares a keyframe struct with the fields every keyframe has (group,
/// start, end, hold, select, scaling, randomness, plausibility, priority)
/// followed by its own. Written as a macro because serde cannot refuse unknown
/// fields of a struct with a flattened part.
macro_rules! keyframe_struct {
    (
        $(#[$meta:meta])*
        $name:ident {
            $( $(#[$fmeta:meta])* $field:ident : $ty:ty, )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            /// Name of the group whose particles this keyframe acts on. Required.
            pub group: String,
            /// `t0`: when the keyframe takes over, seconds, ≥ 0. Required.
            pub start: f32,
            /// `tn`: when the particles must be there, seconds; at least one
            /// integration step after `start`. Required.
            pub end: f32,
            /// Seconds to stay on target after `end`, or a sprung hold. Default 0.
            #[serde(default, skip_serializing_if = "is_zero_hold")]
            pub hold: Hold,
            /// A random subset of the group. Default: the whole group.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub select: Option<Select>,
            /// Fade-out of physics (the paper's `s_i`). Default `linear`.
            #[serde(default)]
            pub scaling: Scaling,
            /// 0: every particle's `r_i` is 1; 1: `r_i` uniform in (0, 1]. Range 0–1. Default 0.
            #[serde(default)]
            #[schemars(range(min = 0.0, max = 1.0))]

            pub randomness: f32,
            /// Path plausibility testing. Default: off.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub plausibility: Option<Plausibility>,
            /// Which keyframe controls a particle when several overlap on it: the
            /// higher wins. Default by kind: position 3, boundary 2, density 1.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub priority: Option<i32>,
            $( $(#[$fmeta])* pub $field: $ty, )*
        }

        impl $name {
            /// The fields every keyframe has.
            pub fn common(&self) -> KeyframeCommon<'_> {
                KeyframeCommon {
                    group: &self.group,
                    start: self.start,
                    end: self.end,
                    hold: self.hold,
                    select: self.select,
                    scaling: self.scaling,
                    randomness: self.randomness,
                    plausibility: self.plausibility.as_ref(),
                    priority: self.priority,
                }
            }
        }
    };
}

fn is_zero_hold(h: &Hold) -> bool {
    *h == Hold::Seconds(0.0)
}

/// The fields every keyframe has, borrowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyframeCommon<'a> {
    /// Group name.
    pub group: &'a str,
    /// Seconds.
    pub start: f32,
    /// Seconds.
    pub end: f32,
    /// Hold after `end`.
    pub hold: Hold,
    /// Subset of the group.
    pub select: Option<Select>,
    /// Scaling function.
    pub scaling: Scaling,
    /// 0–1.
    pub randomness: f32,
    /// Plausibility testing, if on.
    pub plausibility: Option<&'a Plausibility>,
    /// Priority as written (`None`: the kind's default).
    pub priority: Option<i32>,
}

keyframe_struct! {
    /// Position keyframe (paper §3): every selected particle arrives exactly at
    /// its destination at `end`.
    PositionKeyframe {
        /// `"initial"`, `{ "image": ... }` or `{ "points": "file.ply" }`. Required.
        target: PositionTarget,
        /// How destinations are matched to particles (points and image targets). Default `random`.
        #[serde(default)]
        assignment: Assignment,
        /// Velocity to arrive with (a soft landing), `[x, y, z]` m/s, `"zero"` or `"free"`. Default `"zero"`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        arrival_velocity: Option<ArrivalVelocity>,
        /// Staggered arrival times. Default: every particle arrives at `end`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        stagger: Option<Stagger>,
        /// Route paths around the scene's colliders: `true`, `false` or
        /// `{ "clearance": m, "follow": 0..1 }`. Default `true`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        avoid_colliders: Option<AvoidColliders>,
    }
}

keyframe_struct! {
    /// Boundary keyframe (paper §5): the selected particles fill a shape at `end`.
    BoundaryKeyframe {
        /// The target shape. Required. With a `motion` beside its kind key the
        /// destinations ride with it: members land where it is at `end` and
        /// stay on it through the hold.
        shape: Moving,
        /// How destinations are drawn inside the shape. Default `uniform`.
        #[serde(default)]
        sampling: Sampling,
        /// How destinations are matched to particles. Default `random`, or
        /// `nearest` with `morph_from` (a morph carries each particle to a near point).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        assignment: Option<Assignment>,
        /// A source shape: the particles morph from it into `shape` through the
        /// in-between shapes of the signed-distance blend, staying inside them. Default: none.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        morph_from: Option<Shape>,
        /// Velocity to arrive with (a soft landing), `[x, y, z]` m/s, `"zero"` or `"free"`. Default `"zero"`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        arrival_velocity: Option<ArrivalVelocity>,
        /// Staggered arrival times. Default: every particle arrives at `end`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        stagger: Option<Stagger>,
        /// Route paths around the scene's colliders: `true`, `false` or
        /// `{ "clearance": m, "follow": 0..1 }`. Default `true`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        avoid_colliders: Option<AvoidColliders>,
        /// With `morph_from`: how tightly the particles follow the in-between shape,
        /// 0 (aim at the destination only: free swirl) to 1 (inside). Default 1.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        #[schemars(range(min = 0.0, max = 1.0))]
        confine: Option<f32>,
    }
}

keyframe_struct! {
    /// Density keyframe (paper §4): given numbers of particles move from a
    /// source region into target regions.
    DensityKeyframe {
        /// The source region; the group's particles inside it at `start` take part. Required.
        source: Shape,
        /// Target regions with counts; the counts sum to at most the source's particles. Required.
        targets: Vec<DensityTarget>,
        /// Path refinement. Default `{ "schedule": "linear", "leaf": 1 }`.
        #[serde(default)]
        refine: Refine,
        /// Velocity every leaf's centre of mass arrives with (a soft landing),
        /// `[x, y, z]` m/s, `"zero"` or `"free"`. Default `"zero"`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        arrival_velocity: Option<ArrivalVelocity>,
    }
}

keyframe_struct! {
    /// Orientation keyframe: each particle's orientation lands exactly on `to`
    /// at `end` with zero spin, then holds until `end + hold`.
    OrientationKeyframe {
        /// `[x, y, z, w]`, `"initial"` or `{ "align": "normal" | "velocity", "up": [x, y, z] }`. Required.
        to: OrientationTo,
    }
}

/// Where an orientation keyframe turns its particles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrientationTo {
    /// A unit quaternion `[x, y, z, w]` (normalised).
    Quat([f32; 4]),
    /// `"initial"`: each particle's orientation at emission.
    Initial,
    /// `{ "align": ..., "up": ... }`.
    Align(Align),
}

/// Alignment of each particle's +Z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Align {
    /// `"normal"`: along the surface normal of the boundary keyframe's shape
    /// (on the same group, ending when this one ends) at the particle;
    /// `"velocity"`: along its direction of motion. Required.
    pub align: AlignTo,
    /// The direction +Y leans toward (the twist about +Z). Default [0, 1, 0].
    #[serde(default = "default_up")]
    pub up: Vec3,
}

fn default_up() -> Vec3 {
    [0.0, 1.0, 0.0]
}

/// What +Z aligns with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AlignTo {
    /// The boundary shape's surface normal.
    Normal,
    /// The velocity.
    Velocity,
}

keyframe_struct! {
    /// Colour keyframe (paper §7): colours move to `to` over [start, end].
    ColorKeyframe {
        /// An RGB constant (alpha left alone), an RGBA constant, or `{ "image": ... }`. Required.
        to: Paint,
    }
}

keyframe_struct! {
    /// Alpha keyframe: opacity moves to `to` over [start, end].
    AlphaKeyframe {
        /// Target alpha, 0–1. Required.
        to: f32,
    }
}

keyframe_struct! {
    /// Radius keyframe: particle radius moves to `to` over [start, end].
    RadiusKeyframe {
        /// Target radius, m, > 0. Required.
        to: f32,
    }
}

keyframe_struct! {
    /// Velocity keyframe: velocity moves to `to` over [start, end].
    VelocityKeyframe {
        /// Target velocity, m/s. Required.
        to: Vec3,
    }
}

/// Default priority of position keyframes (the highest: explicit targets win).
pub const POSITION_PRIORITY: i32 = 3;
/// Default priority of boundary keyframes.
pub const BOUNDARY_PRIORITY: i32 = 2;
/// Default priority of density keyframes.
pub const DENSITY_PRIORITY: i32 = 1;

/// A keyframe, keyed by its kind: `{ "position": { ... } }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Keyframe {
    /// Position to position.
    Position(PositionKeyframe),
    /// Boundary to boundary.
    Boundary(BoundaryKeyframe),
    /// Density to density.
    Density(DensityKeyframe),
    /// Colour.
    Color(ColorKeyframe),
    /// Alpha.
    Alpha(AlphaKeyframe),
    /// Radius.
    Radius(RadiusKeyframe),
    /// Velocity.
    Velocity(VelocityKeyframe),
    /// Orientation.
    Orientation(OrientationKeyframe),
}

impl Keyframe {
    /// The keyframe's key in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            Keyframe::Position(_) => "position",
            Keyframe::Boundary(_) => "boundary",
            Keyframe::Density(_) => "density",
            Keyframe::Color(_) => "color",
            Keyframe::Alpha(_) => "alpha",
            Keyframe::Radius(_) => "radius",
            Keyframe::Velocity(_) => "velocity",
            Keyframe::Orientation(_) => "orientation",
        }
    }

    /// The fields every keyframe has.
    pub fn common(&self) -> KeyframeCommon<'_> {
        match self {
            Keyframe::Position(k) => k.common(),
            Keyframe::Boundary(k) => k.common(),
            Keyframe::Density(k) => k.common(),
            Keyframe::Color(k) => k.common(),
            Keyframe::Alpha(k) => k.common(),
            Keyframe::Radius(k) => k.common(),
            Keyframe::Velocity(k) => k.common(),
            Keyframe::Orientation(k) => k.common(),
        }
    }

    /// True for the kinds that move particles (position, boundary, density);
    /// false for attribute keyframes.
    pub fn moves_particles(&self) -> bool {
        matches!(
            self,
            Keyframe::Position(_) | Keyframe::Boundary(_) | Keyframe::Density(_)
        )
    }

    /// The priority in effect: as written, or by kind (position 3, boundary 2,
    /// density 1; attribute keyframes 0, where priority does not apply).
    pub fn priority(&self) -> i32 {
        self.common().priority.unwrap_or(match self {
            Keyframe::Position(_) => POSITION_PRIORITY,
            Keyframe::Boundary(_) => BOUNDARY_PRIORITY,
            Keyframe::Density(_) => DENSITY_PRIORITY,
            _ => 0,
        })
    }
}

/// What a run writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Cache formats, each written for every frame. Default `["glb"]`.
    #[serde(default = "default_formats")]
    #[schemars(length(min = 1))]
    pub formats: Vec<Format>,
    /// Cache folder, relative to the scene file's folder (`wisp run --out`
    /// overrides it). Default: the scene file's name without extension, beside it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dir: Option<PathBuf>,
    /// Attributes written beside position and colour. Default `["velocity", "id", "radius"]`.
    #[serde(default = "default_attributes")]
    pub attributes: Vec<Attribute>,
    /// A mesh drawn at every particle: glb frames become GPU instances of it
    /// (`EXT_mesh_gpu_instancing`), rotated by the particle's orientation and
    /// scaled by its radius. `"quad"` or `{ "mesh": "quad" | file, "scale": s }`.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::de::instance"
    )]
    #[schemars(schema_with = "crate::de::instance_schema")]
    pub instance: Option<Instance>,
}

/// The mesh of instanced glb frames (`output.instance`): `"quad"` (the
/// square [-1, 1]² facing +Z) or a mesh file (OBJ, glTF, STL, PLY, relative
/// to the scene's folder), modelled in units of the particle radius and
/// drawn at `radius × scale`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Instance {
    /// `"quad"` or a mesh file.
    pub mesh: PathBuf,
    /// Size of the instance per metre of radius (> 0). Default 1.
    #[serde(default = "one")]
    pub scale: f32,
}

impl Instance {
    /// Whether this is the built-in quad.
    pub fn is_quad(&self) -> bool {
        self.mesh.as_os_str() == "quad"
    }
}

fn default_formats() -> Vec<Format> {
    vec![Format::Glb]
}
fn default_attributes() -> Vec<Attribute> {
    vec![Attribute::Velocity, Attribute::Id, Attribute::Radius]
}

impl Default for Output {
    fn default() -> Self {
        Output {
            formats: default_formats(),
            dir: None,
            attributes: default_attributes(),
            instance: None,
        }
    }
}

/// A cache format.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// glTF binary, one POINTS primitive per frame.
    Glb,
    /// PLY point clouds.
    Ply,
    /// OpenVDB points and a density grid.
    Vdb,
    /// POV-Ray include files (+ df3 density).
    Pov,
    /// POV-Ray scenes drawing the particles as one blob object.
    #[serde(rename = "pov-blob")]
    PovBlob,
    /// POV-Ray scenes drawing the particles as smoke (df3 media).
    #[serde(rename = "pov-smoke")]
    PovSmoke,
    /// Blender's Point Cache 2 (one file for all frames; fixed particle count).
    Pc2,
    /// A USD stage of `UsdGeomPoints`, one per group, frames as value clips.
    Usd,
}

impl Format {
    /// The name used in scene files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Format::Glb => "glb",
            Format::Ply => "ply",
            Format::Vdb => "vdb",
            Format::Pov => "pov",
            Format::PovBlob => "pov-blob",
            Format::PovSmoke => "pov-smoke",
            Format::Pc2 => "pc2",
            Format::Usd => "usd",
        }
    }
}

/// A per-particle attribute written beside position and colour.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Attribute {
    /// m/s.
    Velocity,
    /// Stable particle id.
    Id,
    /// Seconds since emission.
    Age,
    /// m.
    Radius,
    /// Local particle density (vdb grid).
    Density,
    /// Unit quaternion `[x, y, z, w]` (glb `_ORIENTATION`, PLY/VDB `orient`,
    /// USD `orientations`); identity for particles of scenes without spin.
    Orientation,
}

impl Attribute {
    /// The name used in scene files and manifests.
    pub fn as_str(self) -> &'static str {
        match self {
            Attribute::Velocity => "velocity",
            Attribute::Id => "id",
            Attribute::Age => "age",
            Attribute::Radius => "radius",
            Attribute::Density => "density",
            Attribute::Orientation => "orientation",
        }
    }
}
