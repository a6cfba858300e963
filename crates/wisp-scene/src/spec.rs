//! A loaded scene → [`wisp_core::SimSpec`]: initial particles, forces,
//! colliders and keyframes.

use crate::error::{ErrorKind, SceneError};
use crate::load::LoadedScene;
use crate::shapes::{self, BuiltShape};
use crate::types::{self, *};
use glam::{Vec3 as V3, Vec4};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;
use wisp_core::rng::{self, Purpose, Stream};
use wisp_core::{
    AttributeKeyframe, AttributeTarget, Collider as CoreCollider,
    ColliderShape as CoreColliderShape, Force as CoreForce, Particles,
    PositionKeyframe as CorePositionKeyframe, SimSpec, Targets, Timing,
};
use wisp_shapes::{ImageShape, Shape as _};

/// Where a group's particles start.
#[derive(Clone)]
enum Emitter {
    /// Spheres and boxes are sampled here, from each particle's own stream
    /// (the emission of scenes written before `wisp-shapes` stays as it was).
    Sphere {
        center: V3,
        radius: f32,
    },
    Box {
        min: V3,
        max: V3,
    },
    /// Any other shape: `uniform_point(seed, id)`, a pure function of the id.
    Shape {
        shape: Arc<dyn wisp_shapes::Shape>,
        seed: u64,
    },
    /// An image with `count` left out: one particle on each qualifying
    /// pixel's centre, row by row from the top-left.
    Pixels(Vec<V3>),
}

impl Emitter {
    /// The position of particle `id` (the `k`-th of its group).
    #[inline]
    fn sample(&self, seed: u64, id: u32, k: usize) -> V3 {
        let s = || Stream::new(seed, id as u64, 0, rng::key(Purpose::EmitPosition, 0));
        match self {
            Emitter::Sphere { center, radius } => *center + *radius * s().in_unit_ball(),
            Emitter::Box { min, max } => {
                let mut s = s();
                let u = V3::new(s.uniform(), s.uniform(), s.uniform());
                *min + (*max - *min) * u
            }
            Emitter::Shape { shape, seed } => shape.uniform_point(*seed, id as u64),
            Emitter::Pixels(p) => p[k],
        }
    }
}

fn v3(a: types::Vec3) -> V3 {
    V3::from_array(a)
}

fn not_available(path: String, what: &str) -> SceneError {
    SceneError::unavailable(path, format!("{what} are not available yet"))
}

/// The emitter of group `gi` whose `emit` is at `path`, and its particle count.
fn emitter(
    loaded: &LoadedScene,
    gi: usize,
    path: &str,
    shape: &Shape,
    count: Option<u64>,
) -> Result<(Emitter, u64), SceneError> {
    let count_or = |n: u64| count.unwrap_or(n);
    Ok(match shape {
        Shape::Sphere(s) => (
            Emitter::Sphere {
                center: v3(s.center),
                radius: s.radius,
            },
            count_or(0),
        ),
        // Flat boxes are valid emitters (a sheet), so boxes are not built as shapes.
        Shape::Box(b) => (
            Emitter::Box {
                min: v3(b.min),
                max: v3(b.max),
            },
            count_or(0),
        ),
        other => {
            let built = shapes::build_unlocated(loaded, path, other)?;
            match (&built.image, count) {
                (Some(img), None) => {
                    let pixels: Vec<V3> = img.pixel_points().iter().map(|p| p.position).collect();
                    let n = pixels.len() as u64;
                    (Emitter::Pixels(pixels), n)
                }
                _ => (
                    Emitter::Shape {
                        shape: built.shape,
                        seed: rng::hash(
                            loaded.scene.seed,
                            gi as u64,
                            0,
                            rng::key(Purpose::EmitPosition, 1),
                        ),
                    },
                    count_or(0),
                ),
            }
        }
    })
}

/// The particles of one group: where they are in `Particles`.
#[derive(Debug, Clone, Copy)]
struct Span {
    first: u32,
    count: u32,
}

/// Build the simulation of a loaded scene: emit every group's particles, and
/// translate forces, colliders and keyframes into the solver's types.
/// Keyframe labels are their JSON paths (`keyframes[2].position`) so that
/// solver errors map back with [`LoadedScene::locate_sim_error`].
///
/// Emission is deterministic and independent of the thread count: particle
/// `i` draws its position from `Stream(seed, i, 0, EmitPosition)` and its
/// velocity jitter from `Stream(seed, i, 0, EmitVelocity)`.
pub fn build(loaded: &LoadedScene) -> Result<SimSpec, SceneError> {
    build_spec(loaded).map_err(|e| loaded.locate(e))
}

fn build_spec(loaded: &LoadedScene) -> Result<SimSpec, SceneError> {
    let scene = &loaded.scene;
    // `LoadedScene`'s fields are public; re-check what emission relies on.
    crate::validate(scene)?;
    let timing = Timing {
        fps: scene.fps,
        substeps: scene.substeps,
        frames: scene.frames,
    };
    let (particles, spans) = emit(loaded)?;
    let by_name: BTreeMap<&str, Span> = scene
        .groups
        .iter()
        .zip(&spans)
        .map(|(g, s)| (g.name.as_str(), *s))
        .collect();

    let mut position_keyframes = Vec::new();
    let mut attribute_keyframes = Vec::new();
    for (index, kf) in scene.keyframes.iter().enumerate() {
        let label = format!("keyframes[{index}].{}", kf.kind());
        let c = kf.common();
        // Validation guarantees the group exists.
        let span = by_name.get(c.group).copied().ok_or_else(|| {
            SceneError::invalid(
                format!("{label}.group"),
                format!("unknown group \"{}\"", c.group),
            )
        })?;
        match kf {
            Keyframe::Position(pk) => {
                position_keyframes.push(position_keyframe(loaded, &label, index, pk, span)?);
            }
            Keyframe::Boundary(b) => {
                position_keyframes.push(boundary_keyframe(loaded, &label, index, b, span)?);
            }
            Keyframe::Density(d) => {
                // The regions are built (so their files and geometry are
                // checked); the keyframe itself needs the density solver.
                shapes::build_unlocated(loaded, &format!("{label}.source"), &d.source)?;
                for (i, t) in d.targets.iter().enumerate() {
                    shapes::build_unlocated(
                        loaded,
                        &format!("{label}.targets[{i}].region"),
                        &t.region,
                    )?;
                }
                return Err(not_available(label, "density keyframes"));
            }
            Keyframe::Color(ck) => {
                let target = match &ck.to {
                    Paint::Constant(Color::Rgb(c)) => AttributeTarget::Rgb(v3(*c)),
                    Paint::Constant(Color::Rgba(c)) => AttributeTarget::Rgba(Vec4::from_array(*c)),
                    Paint::Image { image } => {
                        let img = shapes::image(loaded, &format!("{label}.to.image"), image)?;
                        let m = members(scene.seed, index, c.select, span);
                        // Each member takes the pixel under where it was
                        // emitted (projected along Z, clamped to the image):
                        // fixed at build time, so it does not depend on where
                        // physics has taken the particle by `start`.
                        let colors = m
                            .iter()
                            .map(|&i| pixel_color(&img, particles.initial_position[i as usize]))
                            .collect();
                        attribute_keyframes.push(AttributeKeyframe {
                            label: label.clone(),
                            members: m,
                            target: AttributeTarget::RgbaPerMember(colors),
                            start: c.start,
                            end: c.end,
                            scaling: scaling(c.scaling),
                            randomness: c.randomness,
                        });
                        continue;
                    }
                };
                attribute_keyframes.push(attribute_keyframe(
                    scene.seed, &label, index, &c, span, target,
                ));
            }
            Keyframe::Alpha(a) => {
                let target = AttributeTarget::Alpha(a.to);
                attribute_keyframes.push(attribute_keyframe(
                    scene.seed, &label, index, &c, span, target,
                ));
            }
            Keyframe::Radius(r) => {
                let target = AttributeTarget::Radius(r.to);
                attribute_keyframes.push(attribute_keyframe(
                    scene.seed, &label, index, &c, span, target,
                ));
            }
            Keyframe::Velocity(_) => {
                return Err(SceneError::unavailable(
                    label,
                    "velocity keyframes are not available yet (a position keyframe's \
                     `arrival_velocity` sets the velocity particles arrive with)",
                ));
            }
        }
    }

    let forces = scene
        .forces
        .iter()
        .enumerate()
        .map(|(i, f)| force(scene.seed, i, f))
        .collect();
    let colliders = scene
        .colliders
        .iter()
        .enumerate()
        .map(|(i, c)| collider(loaded, i, c))
        .collect::<Result<Vec<_>, _>>()?;

    Ok(SimSpec {
        seed: scene.seed,
        timing,
        particles,
        groups: scene.groups.iter().map(|g| g.name.clone()).collect(),
        forces,
        colliders,
        position_keyframes,
        density_keyframes: Vec::new(),
        attribute_keyframes,
    })
}

/// The colour of the pixel of `img` under `p`, projected along Z onto the
/// image and clamped to its border.
fn pixel_color(img: &ImageShape, p: V3) -> Vec4 {
    img.color_at(p).unwrap_or(Vec4::ONE)
}

/// Emit every group, in order; particle ids are consecutive across groups.
fn emit(loaded: &LoadedScene) -> Result<(Particles, Vec<Span>), SceneError> {
    let scene = &loaded.scene;
    let mut plan = Vec::with_capacity(scene.groups.len());
    let mut total: u64 = 0;
    for (i, g) in scene.groups.iter().enumerate() {
        let path = format!("groups[{i}]");
        let (emitter, count) = emitter(loaded, i, &format!("{path}.emit"), &g.emit, g.count)?;
        let color = match &g.color {
            Paint::Constant(c) => GroupColor::Constant(Vec4::from_array(c.rgba())),
            Paint::Image { image } => GroupColor::Image(shapes::image(
                loaded,
                &format!("{path}.color.image"),
                image,
            )?),
        };
        // Validation requires a count for every emitter but images, and an
        // image without one gave its pixel count.
        if count == 0 {
            return Err(SceneError::invalid(
                format!("{path}.count"),
                "`count` must be at least 1",
            ));
        }
        if total + count > crate::validate::MAX_PARTICLES {
            return Err(SceneError::invalid(
                format!("{path}.count"),
                "too many particles",
            ));
        }
        plan.push((emitter, color, count as u32));
        total += count;
    }

    let n = total as usize;
    let mut p = Particles::with_capacity(n);
    let mut spans = Vec::with_capacity(plan.len());
    let seed = scene.seed;
    for (gi, (g, (emitter, color, count))) in scene.groups.iter().zip(plan).enumerate() {
        let first = p.len() as u32;
        let ids = first..first + count;
        let jitter = g.velocity_jitter;
        let base_velocity = v3(g.velocity);
        // Each particle's draws depend only on (seed, id): rayon's split of
        // the range cannot change any value, and collect keeps the order.
        p.position.par_extend(
            ids.clone()
                .into_par_iter()
                .map(|id| emitter.sample(seed, id, (id - first) as usize)),
        );
        p.velocity.par_extend(ids.clone().into_par_iter().map(|id| {
            if jitter > 0.0 {
                let mut s = Stream::new(seed, id as u64, 0, rng::key(Purpose::EmitVelocity, 0));
                base_velocity + jitter * s.in_unit_ball()
            } else {
                base_velocity
            }
        }));
        match color {
            GroupColor::Constant(c) => p.color.resize(p.position.len(), c),
            GroupColor::Image(img) => {
                let start = p.color.len();
                let colors: Vec<Vec4> = p.position[start..]
                    .par_iter()
                    .map(|q| pixel_color(&img, *q))
                    .collect();
                p.color.extend(colors);
            }
        }
        p.radius.resize(p.position.len(), g.radius);
        p.id.extend(ids);
        p.age.resize(p.position.len(), 0.0);
        p.group.resize(p.position.len(), gi as u16);
        spans.push(Span { first, count });
    }
    p.initial_position = p.position.clone();
    Ok((p, spans))
}

/// A group's colour, resolved.
enum GroupColor {
    Constant(Vec4),
    Image(Arc<ImageShape>),
}

/// The particles a keyframe acts on: the group, or a deterministic random
/// subset of it (keyed by seed and keyframe index), in ascending order.
fn members(seed: u64, index: usize, select: Option<Select>, span: Span) -> Vec<u32> {
    let n = span.count as usize;
    let k = match select {
        None => n,
        Some(Select::Fraction(f)) => ((n as f64 * f as f64).round() as usize).clamp(1, n.max(1)),
        Some(Select::Count(c)) => (c as usize).min(n),
    };
    if k >= n {
        return (span.first..span.first + span.count).collect();
    }
    let perm =
        wisp_core::assign::random_permutation(n, seed, rng::key(Purpose::Select, index as u32));
    let mut m: Vec<u32> = perm[..k].iter().map(|&j| span.first + j).collect();
    m.sort_unstable();
    m
}

fn scaling(s: Scaling) -> wisp_core::Scaling {
    match s {
        Scaling::Linear => wisp_core::Scaling::Linear,
        Scaling::EaseIn => wisp_core::Scaling::EaseIn,
        Scaling::EaseOut => wisp_core::Scaling::EaseOut,
        Scaling::Smooth => wisp_core::Scaling::Smooth,
    }
}

fn assignment(a: Assignment) -> wisp_core::Assignment {
    match a {
        Assignment::Random => wisp_core::Assignment::Random,
        Assignment::Nearest => wisp_core::Assignment::Nearest,
        Assignment::InOrder => wisp_core::Assignment::InOrder,
    }
}

fn position_keyframe(
    loaded: &LoadedScene,
    label: &str,
    index: usize,
    pk: &types::PositionKeyframe,
    span: Span,
) -> Result<CorePositionKeyframe, SceneError> {
    let c = pk.common();
    if c.plausibility.is_some() {
        return Err(not_available(
            format!("{label}.plausibility"),
            "plausibility tests",
        ));
    }
    let targets = match &pk.target {
        PositionTarget::Initial => Targets::Initial,
        PositionTarget::Image(img) => {
            // One destination per qualifying pixel, with its colour.
            let img = shapes::image(loaded, &format!("{label}.target.image"), img)?;
            let (points, colors) = img
                .pixel_points()
                .iter()
                .map(|p| (p.position, p.color))
                .unzip();
            Targets::Points {
                points,
                colors: Some(colors),
                assignment: assignment(pk.assignment),
            }
        }
        PositionTarget::Points(file) => {
            let path = loaded.resolve(file);
            let points = wisp_export::points::read_points(&path).map_err(|e| {
                SceneError::at(
                    format!("{label}.target.points"),
                    ErrorKind::Reference,
                    format!("cannot read the points: {e}"),
                )
            })?;
            if points.is_empty() {
                return Err(SceneError::at(
                    format!("{label}.target.points"),
                    ErrorKind::Reference,
                    format!("{}: the file holds no points", path.display()),
                ));
            }
            Targets::Points {
                colors: None,
                points,
                assignment: assignment(pk.assignment),
            }
        }
    };
    let seed = loaded.scene.seed;
    Ok(steering_keyframe(
        label,
        &c,
        members(seed, index, c.select, span),
        targets,
        pk.arrival_velocity.map(|a| v3(a.vector())),
        POSITION_PRIORITY,
    ))
}

/// A boundary keyframe (paper §5) is a position keyframe whose destinations
/// are samples of its shape, one per member, drawn from
/// `(seed, keyframe index)`; image shapes give each destination its colour.
fn boundary_keyframe(
    loaded: &LoadedScene,
    label: &str,
    index: usize,
    b: &types::BoundaryKeyframe,
    span: Span,
) -> Result<CorePositionKeyframe, SceneError> {
    let c = b.common();
    let shape: BuiltShape = shapes::build_unlocated(loaded, &format!("{label}.shape"), &b.shape)?;
    if let Some(m) = &b.morph_from {
        // Built so its files and geometry are checked; confining particles
        // to the morph needs plausibility testing.
        shapes::build_unlocated(loaded, &format!("{label}.morph_from"), m)?;
    }
    if c.plausibility.is_some() {
        return Err(not_available(
            format!("{label}.plausibility"),
            "plausibility tests",
        ));
    }
    if b.morph_from.is_some() {
        return Err(SceneError::unavailable(
            format!("{label}.morph_from"),
            "morph confinement is not available yet (it is scored by plausibility tests)",
        ));
    }
    let seed = loaded.scene.seed;
    let members = members(seed, index, c.select, span);
    let sampling = match b.sampling {
        types::Sampling::Uniform => wisp_shapes::Sampling::Uniform,
        types::Sampling::BlueNoise => wisp_shapes::Sampling::BlueNoise,
    };
    let sample_seed = rng::hash(
        seed,
        index as u64,
        0,
        rng::key(Purpose::Sample, index as u32),
    );
    let samples = shape
        .shape
        .sample_with_colors(members.len(), sample_seed, sampling);
    let targets = Targets::Points {
        points: samples.points,
        colors: samples.colors,
        assignment: assignment(b.assignment),
    };
    Ok(steering_keyframe(
        label,
        &c,
        members,
        targets,
        None,
        BOUNDARY_PRIORITY,
    ))
}

/// The solver keyframe with the fields every steering keyframe shares.
fn steering_keyframe(
    label: &str,
    c: &KeyframeCommon<'_>,
    members: Vec<u32>,
    targets: Targets,
    arrival_velocity: Option<V3>,
    default_priority: i32,
) -> CorePositionKeyframe {
    let (hold, hold_mode) = match c.hold {
        Hold::Seconds(s) => (s, wisp_core::Hold::Pin),
        Hold::Spring(s) => (
            s.duration,
            wisp_core::Hold::Spring {
                stiffness: s.spring,
                damping: s.damping(),
            },
        ),
    };
    CorePositionKeyframe {
        label: label.to_string(),
        members,
        targets,
        start: c.start,
        end: c.end,
        hold,
        hold_mode,
        scaling: scaling(c.scaling),
        randomness: c.randomness,
        arrival_velocity,
        priority: c.priority.unwrap_or(default_priority),
        plausibility: None,
        morph: None,
    }
}

fn attribute_keyframe(
    seed: u64,
    label: &str,
    index: usize,
    c: &KeyframeCommon<'_>,
    span: Span,
    target: AttributeTarget,
) -> AttributeKeyframe {
    AttributeKeyframe {
        label: label.to_string(),
        members: members(seed, index, c.select, span),
        target,
        start: c.start,
        end: c.end,
        scaling: scaling(c.scaling),
        randomness: c.randomness,
    }
}

fn force(seed: u64, index: usize, f: &Force) -> CoreForce {
    match f {
        Force::Gravity(g) => CoreForce::Gravity {
            acceleration: v3(g.acceleration),
        },
        Force::Buoyancy(b) => CoreForce::Buoyancy {
            acceleration: v3(b.acceleration),
        },
        Force::Drag(d) => CoreForce::Drag {
            linear: d.linear,
            quadratic: d.quadratic,
        },
        Force::Wind(w) => CoreForce::Wind {
            velocity: v3(w.velocity),
            strength: w.strength,
        },
        Force::Turbulence(t) => CoreForce::Turbulence {
            amplitude: t.amplitude,
            frequency: t.frequency,
            evolution: t.evolution,
            // Each turbulence entry gets its own field unless the scene pins one.
            seed: t.seed.unwrap_or_else(|| {
                (rng::hash(seed, index as u64, 0, rng::key(Purpose::Noise, 0)) >> 32) as u32
            }),
        },
        Force::Vortex(v) => CoreForce::Vortex {
            center: v3(v.center),
            axis: v3(v.axis),
            strength: v.strength,
            falloff: v.falloff,
        },
        Force::Attractor(a) => CoreForce::Attractor {
            center: v3(a.center),
            strength: a.strength,
            falloff: a.falloff,
        },
    }
}

fn collider(loaded: &LoadedScene, index: usize, c: &Collider) -> Result<CoreCollider, SceneError> {
    let shape = match &c.shape {
        ColliderShape::Plane(p) => CoreColliderShape::Plane {
            point: v3(p.point),
            normal: v3(p.normal),
        },
        ColliderShape::Sphere(s) => CoreColliderShape::Sphere {
            center: v3(s.center),
            radius: s.radius,
        },
        ColliderShape::Box(b) => CoreColliderShape::Box {
            min: v3(b.min),
            max: v3(b.max),
        },
        ColliderShape::Mesh(m) => CoreColliderShape::Solid(Arc::new(shapes::solid_mesh(
            loaded,
            &format!("colliders[{index}].mesh.path"),
            &m.path,
            m.scale,
            m.translate,
        )?)),
    };
    Ok(CoreCollider {
        shape,
        bounce: c.bounce,
        friction: c.friction,
    })
}
