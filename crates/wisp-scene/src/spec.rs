//! A loaded scene → [`wisp_core::SimSpec`]: initial particles, forces,
//! colliders and keyframes.

use crate::error::{ErrorKind, SceneError};
use crate::load::LoadedScene;
use crate::types::{self, *};
use glam::{Vec3 as V3, Vec4};
use rayon::prelude::*;
use std::collections::BTreeMap;
use wisp_core::rng::{self, Purpose, Stream};
use wisp_core::{
    AttributeKeyframe, AttributeTarget, Collider as CoreCollider,
    ColliderShape as CoreColliderShape, Force as CoreForce, Particles,
    PositionKeyframe as CorePositionKeyframe, SimSpec, Targets, Timing,
};

/// Emitters this crate samples itself; the other shape kinds come from
/// `wisp-shapes`.
#[derive(Debug, Clone, Copy)]
enum Emitter {
    Sphere { center: V3, radius: f32 },
    Box { min: V3, max: V3 },
}

impl Emitter {
    /// A point uniform inside the emitter, from the particle's own stream.
    #[inline]
    fn sample(&self, s: &mut Stream) -> V3 {
        match *self {
            Emitter::Sphere { center, radius } => center + radius * s.in_unit_ball(),
            Emitter::Box { min, max } => {
                let u = V3::new(s.uniform(), s.uniform(), s.uniform());
                min + (max - min) * u
            }
        }
    }
}

fn v3(a: types::Vec3) -> V3 {
    V3::from_array(a)
}

fn not_available(path: String, what: &str) -> SceneError {
    SceneError::unavailable(path, format!("{what} are not available yet"))
}

/// The emitter for a shape at `path`, or the error for shapes that need `wisp-shapes`.
fn emitter(path: &str, shape: &Shape) -> Result<Emitter, SceneError> {
    match shape {
        Shape::Sphere(s) => Ok(Emitter::Sphere {
            center: v3(s.center),
            radius: s.radius,
        }),
        Shape::Box(b) => Ok(Emitter::Box {
            min: v3(b.min),
            max: v3(b.max),
        }),
        other => Err(not_available(
            format!("{path}.{}", other.kind()),
            &format!("{} shapes", other.kind()),
        )),
    }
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
    let (particles, spans) = emit(scene)?;
    let by_name: BTreeMap<&str, Span> = scene
        .groups
        .iter()
        .zip(&spans)
        .map(|(g, s)| (g.name.as_str(), *s))
        .collect();

    // Shapes and keyframes before forces and colliders: they are what a
    // scene is about, and what `wisp-shapes` will be wired into first.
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
                emitter(&format!("{label}.shape"), &b.shape)?;
                if let Some(m) = &b.morph_from {
                    emitter(&format!("{label}.morph_from"), m)?;
                }
                return Err(not_available(label, "boundary keyframes"));
            }
            Keyframe::Density(d) => {
                emitter(&format!("{label}.source"), &d.source)?;
                for (i, t) in d.targets.iter().enumerate() {
                    emitter(&format!("{label}.targets[{i}].region"), &t.region)?;
                }
                return Err(not_available(label, "density keyframes"));
            }
            Keyframe::Color(ck) => {
                let target = match &ck.to {
                    Paint::Constant(Color::Rgb(c)) => AttributeTarget::Rgb(v3(*c)),
                    Paint::Constant(Color::Rgba(c)) => AttributeTarget::Rgba(Vec4::from_array(*c)),
                    Paint::Image { .. } => {
                        return Err(not_available(format!("{label}.to.image"), "image colours"))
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
        .map(|(i, c)| collider(i, c))
        .collect::<Result<Vec<_>, _>>()?;

    Ok(SimSpec {
        seed: scene.seed,
        timing,
        particles,
        groups: scene.groups.iter().map(|g| g.name.clone()).collect(),
        forces,
        colliders,
        position_keyframes,
        attribute_keyframes,
    })
}

/// Emit every group, in order; particle ids are consecutive across groups.
fn emit(scene: &Scene) -> Result<(Particles, Vec<Span>), SceneError> {
    let mut plan = Vec::with_capacity(scene.groups.len());
    let mut total: u64 = 0;
    for (i, g) in scene.groups.iter().enumerate() {
        let path = format!("groups[{i}]");
        let emitter = emitter(&format!("{path}.emit"), &g.emit)?;
        let color = match &g.color {
            Paint::Constant(c) => Vec4::from_array(c.rgba()),
            Paint::Image { .. } => {
                return Err(not_available(
                    format!("{path}.color.image"),
                    "image colours",
                ))
            }
        };
        // Validation requires a count for every emitter but images, and image
        // emitters were refused above.
        let count = g
            .count
            .ok_or_else(|| SceneError::invalid(format!("{path}.count"), "`count` is required"))?;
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
        p.position.par_extend(ids.clone().into_par_iter().map(|id| {
            emitter.sample(&mut Stream::new(
                seed,
                id as u64,
                0,
                rng::key(Purpose::EmitPosition, 0),
            ))
        }));
        p.velocity.par_extend(ids.clone().into_par_iter().map(|id| {
            if jitter > 0.0 {
                let mut s = Stream::new(seed, id as u64, 0, rng::key(Purpose::EmitVelocity, 0));
                base_velocity + jitter * s.in_unit_ball()
            } else {
                base_velocity
            }
        }));
        p.color.resize(p.position.len(), color);
        p.radius.resize(p.position.len(), g.radius);
        p.id.extend(ids);
        p.age.resize(p.position.len(), 0.0);
        p.group.resize(p.position.len(), gi as u16);
        spans.push(Span { first, count });
    }
    p.initial_position = p.position.clone();
    Ok((p, spans))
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
        PositionTarget::Image(_) => {
            return Err(not_available(
                format!("{label}.target.image"),
                "image targets",
            ))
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
    Ok(CorePositionKeyframe {
        label: label.to_string(),
        members: members(loaded.scene.seed, index, c.select, span),
        targets,
        start: c.start,
        end: c.end,
        hold,
        hold_mode,
        scaling: scaling(c.scaling),
        randomness: c.randomness,
        arrival_velocity: pk.arrival_velocity.map(|a| v3(a.vector())),
        priority: c.priority.unwrap_or(POSITION_PRIORITY),
    })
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

fn collider(index: usize, c: &Collider) -> Result<CoreCollider, SceneError> {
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
        ColliderShape::Mesh(_) => {
            return Err(not_available(
                format!("colliders[{index}].mesh"),
                "mesh colliders",
            ))
        }
    };
    Ok(CoreCollider {
        shape,
        bounce: c.bounce,
        friction: c.friction,
    })
}
