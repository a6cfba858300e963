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
    ColliderShape as CoreColliderShape, DensityKeyframe as CoreDensityKeyframe, DensityTarget,
    Force as CoreForce, Morph, MorphField, Particles, Plausibility as CorePlausibility,
    PositionKeyframe as CorePositionKeyframe, Refine as CoreRefine, RefineSchedule as CoreSchedule,
    Region, RegionRef, SimSpec, Targets, Timing,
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

/// A shape as a density region: inside test and uniform samples.
struct ShapeRegion(Arc<dyn wisp_shapes::Shape>);

impl Region for ShapeRegion {
    fn contains(&self, p: V3) -> bool {
        self.0.contains(p)
    }

    fn sample(&self, n: usize, seed: u64) -> Vec<V3> {
        self.0.sample(n, seed, wisp_shapes::Sampling::Uniform)
    }
}

/// A boundary morph: the blended signed distance of two shapes (paper §5).
struct ShapeMorph {
    from: Arc<dyn wisp_shapes::Shape>,
    to: Arc<dyn wisp_shapes::Shape>,
}

impl MorphField for ShapeMorph {
    fn distance_outside(&self, p: V3, w: f32) -> f32 {
        let w = if w.is_nan() { 0.0 } else { w.clamp(0.0, 1.0) };
        // At the ends only one shape counts: skip the other's query.
        let d = if w == 0.0 {
            self.from.signed_distance(p)
        } else if w == 1.0 {
            self.to.signed_distance(p)
        } else {
            wisp_shapes::blend(self.from.signed_distance(p), self.to.signed_distance(p), w)
        };
        d.max(0.0)
    }
}

fn plausibility(p: Option<&types::Plausibility>) -> Option<CorePlausibility> {
    p.map(|p| CorePlausibility {
        attempts: p.attempts,
        lookahead: p.lookahead,
        accept: p.accept,
        sigma_d: p.sigma_d,
        k: p.k,
        c: p.c,
    })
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
    let mut density_keyframes = Vec::new();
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
                density_keyframes.push(density_keyframe(loaded, &label, index, d, span)?);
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
        density_keyframes,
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
            let points = wisp_io::read_points(&path).map_err(|e| {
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
    // The morph from `morph_from` (w = 0) to `shape` (w = 1) confines the
    // particles through plausibility's h_s and is measured in the statistics.
    let morph = match &b.morph_from {
        Some(m) => Some(Morph::new(ShapeMorph {
            from: shapes::build_unlocated(loaded, &format!("{label}.morph_from"), m)?.shape,
            to: shape.shape.clone(),
        })),
        None => None,
    };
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
    let mut kf = steering_keyframe(label, &c, members, targets, None, BOUNDARY_PRIORITY);
    kf.morph = morph;
    Ok(kf)
}

/// A density keyframe (paper §4): the solver takes the group's selected
/// particles that are inside `source` when the keyframe starts, splits them
/// at random over the targets, and sends each to a uniform sample of its
/// region.
fn density_keyframe(
    loaded: &LoadedScene,
    label: &str,
    index: usize,
    d: &types::DensityKeyframe,
    span: Span,
) -> Result<CoreDensityKeyframe, SceneError> {
    let c = d.common();
    let region = |path: String, shape: &Shape| -> Result<RegionRef, SceneError> {
        let built = shapes::build_unlocated(loaded, &path, shape)?;
        Ok(RegionRef::new(ShapeRegion(built.shape)))
    };
    let source = region(format!("{label}.source"), &d.source)?;
    let targets = d
        .targets
        .iter()
        .enumerate()
        .map(|(i, t)| {
            Ok(DensityTarget {
                region: region(format!("{label}.targets[{i}].region"), &t.region)?,
                // Validation bounds counts by the group's size (< u32::MAX).
                count: u32::try_from(t.count).map_err(|_| {
                    SceneError::invalid(format!("{label}.targets[{i}].count"), "too many particles")
                })?,
            })
        })
        .collect::<Result<Vec<_>, SceneError>>()?;
    let refine = match d.refine {
        Refine::None => CoreRefine::None,
        Refine::Random => CoreRefine::Random,
        Refine::Tree(t) => CoreRefine::Tree {
            schedule: match t.schedule {
                RefineSchedule::Linear => CoreSchedule::Linear,
                RefineSchedule::Late => CoreSchedule::Late,
            },
            leaf: t.leaf,
        },
    };
    let steer = steering_keyframe(
        label,
        &c,
        Vec::new(),
        Targets::Initial,
        None,
        DENSITY_PRIORITY,
    );
    Ok(CoreDensityKeyframe {
        label: label.to_string(),
        candidates: members(loaded.scene.seed, index, c.select, span),
        source,
        targets,
        refine,
        start: steer.start,
        end: steer.end,
        hold: steer.hold,
        hold_mode: steer.hold_mode,
        scaling: steer.scaling,
        randomness: steer.randomness,
        plausibility: steer.plausibility,
        priority: steer.priority,
    })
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
        plausibility: plausibility(c.plausibility),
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use wisp_core::sink::NullSink;

    fn build_text(text: &str) -> SimSpec {
        let loaded = match LoadedScene::from_bytes(text.as_bytes().to_vec(), Path::new("t.json")) {
            Ok(l) => l,
            Err(e) => panic!("{e}"),
        };
        match build(&loaded) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        }
    }

    const DENSITY: &str = r#"{ "wisp": 1, "seed": 3, "frames": 30,
      "groups": [ { "name": "g", "count": 300, "emit": { "sphere": { "radius": 0.5 } } },
                  { "name": "other", "count": 50, "emit": { "sphere": { "radius": 0.5 } } } ],
      "keyframes": [ { "density": { "group": "g", "start": 0.1, "end": 1.0,
        "source": { "sphere": { "radius": 2 } },
        "targets": [ { "region": { "box": { "min": [2, 0, 0], "max": [3, 1, 1] } }, "count": 100 },
                     { "region": { "sphere": { "center": [-2, 0, 0], "radius": 0.4 } }, "count": 150 } ],
        "refine": { "schedule": "late", "leaf": 2 },
        "plausibility": { "attempts": 2, "lookahead": 5 } } } ] }"#;

    #[test]
    fn density_keyframes_map_onto_the_solver_and_keep_their_counts() {
        let spec = build_text(DENSITY);
        let d = &spec.density_keyframes[0];
        assert_eq!(d.label, "keyframes[0].density");
        assert_eq!(d.candidates, (0..300).collect::<Vec<u32>>());
        assert_eq!(
            d.refine,
            CoreRefine::Tree {
                schedule: CoreSchedule::Late,
                leaf: 2
            }
        );
        assert_eq!(d.priority, DENSITY_PRIORITY);
        assert_eq!(
            d.plausibility.map(|p| (p.attempts, p.lookahead, p.sigma_d)),
            Some((2, 5, 0.3))
        );
        assert_eq!(
            d.targets.iter().map(|t| t.count).collect::<Vec<_>>(),
            [100, 150]
        );
        // Regions answer as their shapes do, and sample inside themselves.
        assert!(d.targets[0].region.contains(V3::new(2.5, 0.5, 0.5)));
        assert!(!d.targets[0].region.contains(V3::new(1.5, 0.5, 0.5)));
        let samples = d.targets[1].region.sample(64, 9);
        assert_eq!(samples.len(), 64);
        assert!(samples.iter().all(|p| d.targets[1].region.contains(*p)));

        let mut sim = wisp_core::Simulation::new(spec).expect("valid");
        sim.run(&mut NullSink, &mut |_, _| {}).expect("runs");
        let stats = sim.stats();
        let ds = stats[0].density.as_ref().expect("density stats");
        assert_eq!(ds.in_source, 300);
        assert_eq!(ds.region_counts, [100, 150]);
    }

    #[test]
    fn a_boundary_morph_is_its_source_at_zero_and_its_shape_at_one() {
        let spec = build_text(
            r#"{ "wisp": 1, "frames": 10,
              "groups": [ { "name": "g", "count": 20, "emit": { "sphere": { "radius": 0.5 } } } ],
              "keyframes": [ { "boundary": { "group": "g", "start": 0, "end": 0.3,
                "shape": { "polygon": { "points": [[-0.5, -0.5], [0.5, -0.5], [0, 0.5]] } },
                "morph_from": { "polygon": { "points": [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]] } } } } ] }"#,
        );
        let morph = spec.position_keyframes[0].morph.clone().expect("a morph");
        // (0.4, 0.4) is inside the square, outside the triangle.
        let corner = V3::new(0.4, 0.4, 0.0);
        assert_eq!(morph.distance_outside(corner, 0.0), 0.0);
        assert!(morph.distance_outside(corner, 1.0) > 0.1);
        // Off the plane both flat shapes are 0.2 m away.
        let above = V3::new(0.0, -0.4, 0.2);
        for w in [0.0, 0.3, 1.0] {
            assert!((morph.distance_outside(above, w) - 0.2).abs() < 1e-5);
        }
        // Between the ends it is the blend of the two distances.
        let p = V3::new(0.45, 0.45, 0.0);
        let d1 = morph.distance_outside(p, 1.0);
        assert!((morph.distance_outside(p, 0.5) - (0.5 * d1 + 0.5 * -0.05).max(0.0)).abs() < 1e-5);
    }
}
