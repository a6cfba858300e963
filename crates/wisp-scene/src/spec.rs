//! A loaded scene → [`wisp_core::SimSpec`]: initial particles, forces,
//! colliders and keyframes. This is the orchestration: emit the groups, read
//! what keyframes and colliders name (shapes, images, point files, meshes),
//! pick each keyframe's members, and assemble the spec; the mappings of scene
//! values onto the solver's are in `convert.rs`, the shapes behind the
//! solver's traits in `adapters.rs`.

use crate::adapters::{ShapeMorph, ShapeRegion, SolidMesh};
use crate::convert::{self, v3};
use crate::error::{ErrorKind, SceneError};
use crate::load::LoadedScene;
use crate::orientation;
use crate::shapes::{self, BuiltShape};
use crate::types::{self, Keyframe, Paint, PositionTarget, Select};
use glam::{Vec3, Vec4};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;
use wisp_core::rng::{self, Purpose, Stream};
use wisp_core::{
    Aabb, AttributeKeyframe, AttributeTarget, Ball, DensityTarget, Morph, Particles, RegionRef,
    SimSpec, Targets,
};
use wisp_shapes::{ImageShape, Shape as _};

/// Where a group's particles start.
#[derive(Clone)]
enum Emitter {
    /// Spheres and boxes are sampled here, from each particle's own stream
    /// (the emission of scenes written before `wisp-shapes` stays as it was).
    Sphere(Ball),
    /// A box, possibly flat (a sheet).
    Box(Aabb),
    /// Any other shape: `uniform_point(seed, id)`, a pure function of the id.
    Shape {
        shape: Arc<dyn wisp_shapes::Shape>,
        seed: u64,
    },
    /// An image with `count` left out: one particle on each qualifying
    /// pixel's centre, row by row from the top-left.
    Pixels(Vec<Vec3>),
}

impl Emitter {
    /// The position of particle `id` (the `k`-th of its group).
    #[inline]
    fn sample(&self, seed: u64, id: u32, k: usize) -> Vec3 {
        let s = || Stream::new(seed, id as u64, 0, rng::key(Purpose::EmitPosition, 0));
        match self {
            Emitter::Sphere(b) => b.center + b.radius * s().in_unit_ball(),
            Emitter::Box(b) => {
                let mut s = s();
                let u = Vec3::new(s.uniform(), s.uniform(), s.uniform());
                b.min + (b.max - b.min) * u
            }
            Emitter::Shape { shape, seed } => shape.uniform_point(*seed, id as u64),
            Emitter::Pixels(p) => p[k],
        }
    }
}

/// The emitter of group `gi` whose `emit` is at `path`, and its particle count.
fn emitter(
    loaded: &LoadedScene,
    gi: usize,
    path: &str,
    shape: &types::Shape,
    count: Option<u64>,
) -> Result<(Emitter, u64), SceneError> {
    let count_or = |n: u64| count.unwrap_or(n);
    Ok(match shape {
        types::Shape::Sphere(s) => (
            Emitter::Sphere(Ball {
                center: v3(s.center),
                radius: s.radius,
            }),
            count_or(0),
        ),
        // Flat boxes are valid emitters (a sheet), so boxes are not built as shapes.
        types::Shape::Box(b) => (
            Emitter::Box(Aabb {
                min: v3(b.min),
                max: v3(b.max),
            }),
            count_or(0),
        ),
        other => {
            let built = shapes::build_unlocated(loaded, path, other)?;
            match (&built.image, count) {
                (Some(img), None) => {
                    let pixels: Vec<Vec3> = img.pixel_points().iter().map(|p| p.position).collect();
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
    let timing = crate::validate::checked_timing(scene)?;
    let (mut particles, spans) = emit(loaded)?;
    if orientation::used(scene) {
        orientation::emit(scene, &mut particles);
    }
    let counts: Vec<u64> = spans.iter().map(|s| u64::from(s.count)).collect();
    let lifespans = crate::life::lifespans(scene, &counts);
    let life = lifespans.as_ref().map(|l| l.steps(timing));
    place_moving_emitters(scene, &spans, life.as_ref(), timing, &mut particles);
    let keyframes = keyframes(loaded, &particles, &spans, life.as_ref(), timing)?;
    let all_forces: Vec<Option<wisp_core::Force>> = scene
        .forces
        .iter()
        .enumerate()
        .map(|(i, f)| convert::force(scene.seed, i, f))
        .collect();
    let spin = orientation::spin(scene, &all_forces);
    let forces = all_forces.into_iter().flatten().collect();
    let colliders = scene
        .colliders
        .iter()
        .enumerate()
        .map(|(i, c)| {
            convert::collider(c, |m| {
                let at = format!("colliders[{i}].mesh.path");
                let solid = shapes::solid_mesh(loaded, &at, &m.path, m.scale, m.translate)?;
                Ok(wisp_core::ColliderShape::Solid(Arc::new(SolidMesh(solid))))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;

    Ok(SimSpec {
        seed: scene.seed,
        timing,
        particles,
        groups: scene.groups.iter().map(|g| g.name.clone()).collect(),
        forces,
        colliders,
        position_keyframes: keyframes.position,
        density_keyframes: keyframes.density,
        velocity_keyframes: keyframes.velocity,
        attribute_keyframes: keyframes.attribute,
        spin,
        orientation_keyframes: keyframes.orientation,
        lifespans,
    })
}

/// The solver's keyframes, by kind, each list in the scene's order.
#[derive(Default)]
struct Keyframes {
    position: Vec<wisp_core::PositionKeyframe>,
    density: Vec<wisp_core::DensityKeyframe>,
    velocity: Vec<wisp_core::keyframe::VelocityKeyframe>,
    attribute: Vec<AttributeKeyframe>,
    orientation: Vec<wisp_core::rotation::OrientationKeyframe>,
}

/// Every keyframe of the scene as the solver's: position and boundary
/// keyframes steer, density keyframes move counts, the rest are attributes.
fn keyframes(
    loaded: &LoadedScene,
    particles: &Particles,
    spans: &[Span],
    life: Option<&wisp_core::LifeSteps>,
    timing: wisp_core::Timing,
) -> Result<Keyframes, SceneError> {
    let scene = &loaded.scene;
    let by_name: BTreeMap<&str, Span> = scene
        .groups
        .iter()
        .zip(spans)
        .map(|(g, s)| (g.name.as_str(), *s))
        .collect();
    let mut out = Keyframes::default();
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
        let pool = match life {
            Some(steps) => {
                let alive = crate::life::alive_in_group(
                    steps,
                    span.first,
                    span.count,
                    timing.step_at(c.start),
                );
                crate::life::check_alive(&label, c.group, c.select, alive.len() as u64, c.start)?;
                alive
            }
            None => (span.first..span.first + span.count).collect(),
        };
        let m = members(scene.seed, index, c.select, pool);
        let attribute = |m, target| convert::attribute_keyframe(&label, &c, m, target);
        match kf {
            Keyframe::Position(pk) => out.position.push(position_keyframe(loaded, &label, pk, m)?),
            Keyframe::Boundary(b) => out
                .position
                .push(boundary_keyframe(loaded, &label, index, b, m, timing)?),
            Keyframe::Density(d) => out.density.push(density_keyframe(loaded, &label, d, m)?),
            Keyframe::Color(ck) => {
                let target = color_target(loaded, &label, &ck.to, particles, &m)?;
                out.attribute
                    .push(convert::attribute_keyframe(&label, &c, m, target));
            }
            Keyframe::Alpha(a) => out
                .attribute
                .push(attribute(m, AttributeTarget::Alpha(a.to))),
            Keyframe::Radius(r) => out
                .attribute
                .push(attribute(m, AttributeTarget::Radius(r.to))),
            Keyframe::Velocity(vk) => out
                .velocity
                .push(convert::velocity_keyframe(&label, &c, m, vk.to)),
            Keyframe::Orientation(o) => {
                let (window, _) = convert::window(&c);
                out.orientation
                    .push(wisp_core::rotation::OrientationKeyframe {
                        label: label.clone(),
                        members: m,
                        to: orientation::target(loaded, &label, index, o)?,
                        window,
                        scaling: c.scaling.into(),
                        randomness: c.randomness,
                    })
            }
        }
    }
    Ok(out)
}

/// A colour keyframe's target: a constant, or with an image, each member's
/// pixel under where it was emitted (projected along Z, clamped to the image):
/// fixed at build time, so it does not depend on where physics has taken the
/// particle by `start`.
fn color_target(
    loaded: &LoadedScene,
    label: &str,
    to: &Paint,
    particles: &Particles,
    members: &[u32],
) -> Result<AttributeTarget, SceneError> {
    Ok(match to {
        Paint::Constant(c) => (*c).into(),
        Paint::Image { image } => {
            let img = shapes::image(loaded, &format!("{label}.to.image"), image)?;
            let colors = members
                .iter()
                .map(|&i| pixel_color(&img, particles.initial_position[i as usize]))
                .collect();
            AttributeTarget::RgbaPerMember(colors)
        }
    })
}

/// The colour of the pixel of `img` under `p`, projected along Z onto the
/// image and clamped to its border.
fn pixel_color(img: &ImageShape, p: Vec3) -> Vec4 {
    img.color_at(p).unwrap_or(Vec4::ONE)
}

/// A group's emitter, colour and particle count, before any particle exists.
struct GroupPlan {
    emitter: Emitter,
    color: GroupColor,
    count: u32,
}

/// Emit every group, in order; particle ids are consecutive across groups.
fn emit(loaded: &LoadedScene) -> Result<(Particles, Vec<Span>), SceneError> {
    let scene = &loaded.scene;
    let plans = plan_groups(loaded)?;
    let n: usize = plans.iter().map(|p| p.count as usize).sum();
    let mut p = Particles::with_capacity(n);
    let mut spans = Vec::with_capacity(plans.len());
    for (gi, (g, plan)) in scene.groups.iter().zip(plans).enumerate() {
        spans.push(emit_group(&mut p, scene.seed, gi, g, plan));
    }
    p.initial_position = p.position.clone();
    Ok((p, spans))
}

/// Each group's emitter, colour and count, with the count checks emission
/// relies on.
fn plan_groups(loaded: &LoadedScene) -> Result<Vec<GroupPlan>, SceneError> {
    let scene = &loaded.scene;
    let mut plans = Vec::with_capacity(scene.groups.len());
    let mut total: u64 = 0;
    for (i, g) in scene.groups.iter().enumerate() {
        let path = format!("groups[{i}]");
        let count = crate::life::group_count(g);
        let (emitter, count) = emitter(loaded, i, &format!("{path}.emit"), &g.emit, count)?;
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
        plans.push(GroupPlan {
            emitter,
            color,
            count: count as u32,
        });
        total += count;
    }
    Ok(plans)
}

/// Append group `gi`'s particles to `p`; returns where they are.
fn emit_group(p: &mut Particles, seed: u64, gi: usize, g: &types::Group, plan: GroupPlan) -> Span {
    let GroupPlan {
        emitter,
        color,
        count,
    } = plan;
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
    Span { first, count }
}

/// A group's colour, resolved.
enum GroupColor {
    Constant(Vec4),
    Image(Arc<ImageShape>),
}

/// The particles a keyframe acts on: `pool` (its group's particles alive at
/// its start, ascending), or a deterministic random subset of it (keyed by
/// seed and keyframe index), in ascending order.
fn members(seed: u64, index: usize, select: Option<Select>, pool: Vec<u32>) -> Vec<u32> {
    let n = pool.len();
    let k = match select {
        None => n,
        Some(Select::Fraction(f)) => ((n as f64 * f as f64).round() as usize).clamp(1, n.max(1)),
        Some(Select::Count(c)) => (c as usize).min(n),
    };
    if k >= n {
        return pool;
    }
    let perm =
        wisp_core::assign::random_permutation(n, seed, rng::key(Purpose::Select, index as u32));
    let mut m: Vec<u32> = perm[..k].iter().map(|&j| pool[j as usize]).collect();
    m.sort_unstable();
    m
}

/// A position keyframe: its destinations are the initial positions, an
/// image's qualifying pixels (with their colours) or a point file's points.
fn position_keyframe(
    loaded: &LoadedScene,
    label: &str,
    pk: &types::PositionKeyframe,
    members: Vec<u32>,
) -> Result<wisp_core::PositionKeyframe, SceneError> {
    let assignment = pk.assignment.into();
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
                assignment,
            }
        }
        PositionTarget::Points(file) => Targets::Points {
            colors: None,
            points: read_points(loaded, label, file)?,
            assignment,
        },
    };
    let mut kf = convert::position_keyframe(
        label,
        &pk.common(),
        members,
        targets,
        convert::arrival(pk.arrival_velocity),
        types::POSITION_PRIORITY,
    );
    kf.stagger = convert::stagger(pk.stagger);
    kf.avoid = convert::avoid(pk.avoid_colliders);
    Ok(kf)
}

/// The points of a position keyframe's `target.points` file (not empty).
fn read_points(
    loaded: &LoadedScene,
    label: &str,
    file: &std::path::Path,
) -> Result<Vec<Vec3>, SceneError> {
    let path = loaded.readable(&format!("{label}.target.points"), file)?;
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
    Ok(points)
}

/// A boundary keyframe (paper §5) is a position keyframe whose destinations
/// are samples of its shape, one per member, drawn from
/// `(seed, keyframe index)`; image shapes give each destination its colour.
fn boundary_keyframe(
    loaded: &LoadedScene,
    label: &str,
    index: usize,
    b: &types::BoundaryKeyframe,
    members: Vec<u32>,
    timing: wisp_core::Timing,
) -> Result<wisp_core::PositionKeyframe, SceneError> {
    let shape: BuiltShape = shapes::build_unlocated(loaded, &format!("{label}.shape"), &b.shape)?;
    // The morph from `morph_from` (w = 0) to `shape` (w = 1): its members
    // follow temporary targets inside the in-between shapes.
    let morph = match &b.morph_from {
        Some(m) => Some(Morph::new(ShapeMorph {
            from: shapes::build_unlocated(loaded, &format!("{label}.morph_from"), m)?.shape,
            to: shape.shape.clone(),
        })),
        None => None,
    };
    let seed = loaded.scene.seed;
    let sample_seed = rng::hash(
        seed,
        index as u64,
        0,
        rng::key(Purpose::Sample, index as u32),
    );
    let samples = shape
        .shape
        .sample_with_colors(members.len(), sample_seed, b.sampling.into());
    let targets = Targets::Points {
        points: samples.points,
        colors: samples.colors,
        assignment: b
            .assignment
            .unwrap_or(match b.morph_from {
                Some(_) => types::Assignment::Nearest,
                None => types::Assignment::Random,
            })
            .into(),
    };
    let mut kf = convert::position_keyframe(
        label,
        &b.common(),
        members,
        targets,
        convert::arrival(b.arrival_velocity),
        types::BOUNDARY_PRIORITY,
    );
    if let Some(m) = &b.shape.motion {
        ride_with_shape(&mut kf, convert::pose_track(m), timing);
    }
    kf.morph = morph;
    kf.confine = b.confine.unwrap_or(1.0);
    kf.stagger = convert::stagger(b.stagger);
    kf.avoid = convert::avoid(b.avoid_colliders);
    Ok(kf)
}

/// A keyframe whose shape moves: its destinations (sampled on the shape at
/// rest) are where the shape is at `end`, they ride with it through the hold,
/// and a soft landing arrives with the shape's mean velocity there.
fn ride_with_shape(
    kf: &mut wisp_core::PositionKeyframe,
    track: wisp_core::motion::PoseTrack,
    timing: wisp_core::Timing,
) {
    let dt = timing.dt();
    let end = timing.step_at(kf.window.end) as f32 * dt;
    if let Targets::Points { points, .. } = &mut kf.targets {
        let pose = track.at(end);
        let (before, after) = (track.at(end - dt), track.at(end + dt));
        let mut mean = Vec3::ZERO;
        for q in points.iter_mut() {
            mean += (track.place(&after, *q) - track.place(&before, *q)) / (2.0 * dt);
            *q = track.place(&pose, *q);
        }
        if let Some(v) = kf.arrival_velocity.as_mut() {
            *v += mean / points.len().max(1) as f32;
        }
    }
    kf.motion = Some(Arc::new(track));
}

/// Particles of groups whose emitter moves are born where it is at their
/// birth step (at rest they were sampled on its rest pose), with
/// `inherit_velocity` of its velocity there added.
fn place_moving_emitters(
    scene: &types::Scene,
    spans: &[Span],
    life: Option<&wisp_core::LifeSteps>,
    timing: wisp_core::Timing,
    p: &mut Particles,
) {
    let dt = timing.dt();
    for (g, span) in scene.groups.iter().zip(spans) {
        let Some(m) = &g.emit.motion else {
            continue;
        };
        let track = convert::pose_track(m);
        for i in span.first as usize..(span.first + span.count) as usize {
            let t = life.map_or(0.0, |l| l.birth[i] as f32 * dt);
            let rest = p.position[i];
            let (here, next) = (track.apply(t, rest), track.apply(t + dt, rest));
            p.position[i] = here;
            p.initial_position[i] = here;
            p.velocity[i] += g.inherit_velocity * (next - here) / dt;
        }
    }
}

/// A density keyframe (paper §4): the solver takes the group's selected
/// particles that are inside `source` when the keyframe starts, splits them
/// at random over the targets, and sends each to a uniform sample of its
/// region.
fn density_keyframe(
    loaded: &LoadedScene,
    label: &str,
    d: &types::DensityKeyframe,
    candidates: Vec<u32>,
) -> Result<wisp_core::DensityKeyframe, SceneError> {
    let region = |path: String, shape: &types::Shape| -> Result<RegionRef, SceneError> {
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
    Ok(convert::density_keyframe(
        label, d, candidates, source, targets,
    ))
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
            wisp_core::Refine::Tree {
                schedule: wisp_core::RefineSchedule::Late,
                leaf: 2
            }
        );
        assert_eq!(d.priority, types::DENSITY_PRIORITY);
        assert_eq!(
            d.plausibility.map(|p| (p.attempts, p.lookahead, p.sigma_d)),
            Some((2, 5, 0.3))
        );
        assert_eq!(
            d.targets.iter().map(|t| t.count).collect::<Vec<_>>(),
            [100, 150]
        );
        // Regions answer as their shapes do, and sample inside themselves.
        assert!(d.targets[0].region.contains(Vec3::new(2.5, 0.5, 0.5)));
        assert!(!d.targets[0].region.contains(Vec3::new(1.5, 0.5, 0.5)));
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
        let corner = Vec3::new(0.4, 0.4, 0.0);
        assert_eq!(morph.distance_outside(corner, 0.0), 0.0);
        assert!(morph.distance_outside(corner, 1.0) > 0.1);
        // Off the plane both flat shapes are 0.2 m away.
        let above = Vec3::new(0.0, -0.4, 0.2);
        for w in [0.0, 0.3, 1.0] {
            assert!((morph.distance_outside(above, w) - 0.2).abs() < 1e-5);
        }
        // Between the ends it is the blend of the two distances.
        let p = Vec3::new(0.45, 0.45, 0.0);
        let d1 = morph.distance_outside(p, 1.0);
        assert!((morph.distance_outside(p, 0.5) - (0.5 * d1 + 0.5 * -0.05).max(0.0)).abs() < 1e-5);
    }
}
