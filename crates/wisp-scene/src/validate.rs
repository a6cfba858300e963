//! Checks on a parsed [`Scene`] that types cannot express: ranges, finiteness,
//! references between fields, and limits. The first problem in file order is
//! reported, at the JSON path of the offending value.

use crate::error::SceneError;
use crate::types::*;
use std::collections::BTreeMap;
use wisp_core::{Timing, TimingError, Window, WindowError};

/// Particles a scene may hold in total: ids are `u32` and the solver indexes
/// with `u32`, and past this the particle state alone needs well over 100 GB.
pub const MAX_PARTICLES: u64 = 1 << 31;

/// Bytes of particle state per particle in the solver, for the memory estimate.
pub(crate) const BYTES_PER_PARTICLE: u64 = wisp_core::Particles::STATE_BYTES as u64;

/// Groups a scene may hold: `Particles::group` is a `u16`.
pub const MAX_GROUPS: usize = u16::MAX as usize + 1;

/// Largest `substeps`.
pub const MAX_SUBSTEPS: u32 = 1000;

/// Largest `plausibility.attempts`: each attempt simulates every member's
/// path once more (the paper uses a handful; 1e9 was accepted and ran for hours).
pub const MAX_ATTEMPTS: u32 = 1000;

/// Largest `plausibility.lookahead`, steps: past the keyframe's length it
/// means the whole path, so larger values change nothing.
pub const MAX_LOOKAHEAD: u32 = 1_000_000;

type R = Result<(), SceneError>;

fn last_key(path: &str) -> &str {
    path.rsplit('.').next().unwrap_or(path)
}

fn finite(path: &str, v: f32) -> R {
    number(path, v, true, "")
}

/// `Ok` when `v` is finite and `ok`; else the error at `path` that says it
/// must be finite, or that it `must {what}`.
fn number(path: &str, v: f32, ok: bool, what: &str) -> R {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(bad_number(path, v, what))
    }
}

/// The error of a value at `path` that is not finite, or finite but not what
/// it `must {what}`.
fn bad_number(path: &str, v: f32, what: &str) -> SceneError {
    let key = last_key(path);
    let message = if v.is_finite() {
        format!("`{key}` must {what}, got {v:?}")
    } else {
        format!("`{key}` must be a finite number, got {v}")
    };
    SceneError::invalid(path, message)
}

const POSITIVE: &str = "be greater than 0";

fn positive(path: &str, v: f32) -> R {
    number(path, v, v > 0.0, POSITIVE)
}

const NOT_NEGATIVE: &str = "not be negative";

fn non_negative(path: &str, v: f32) -> R {
    number(path, v, v >= 0.0, NOT_NEGATIVE)
}

fn unit_range(path: &str, v: f32) -> R {
    number(path, v, (0.0..=1.0).contains(&v), "be between 0 and 1")
}

fn finite_vec(path: &str, v: &[f32]) -> R {
    for (i, x) in v.iter().enumerate() {
        finite(&format!("{path}[{i}]"), *x)?;
    }
    Ok(())
}

/// Four finite numbers, not all zero (normalised when used).
fn quaternion(path: &str, q: &[f32; 4]) -> R {
    for (i, x) in q.iter().enumerate() {
        finite(&format!("{path}[{i}]"), *x)?;
    }
    if q.iter().all(|x| *x == 0.0) {
        return Err(SceneError::invalid(
            path,
            "a quaternion must not be [0, 0, 0, 0]",
        ));
    }
    Ok(())
}

fn nonzero_vec(path: &str, v: &Vec3) -> R {
    finite_vec(path, v)?;
    if v.iter().any(|x| *x != 0.0) {
        Ok(())
    } else {
        Err(SceneError::invalid(
            path,
            format!("`{}` must not be the zero vector", last_key(path)),
        ))
    }
}

fn non_empty_path(path: &str, p: &std::path::Path) -> R {
    if p.as_os_str().is_empty() {
        Err(SceneError::invalid(path, "the file path is empty"))
    } else {
        Ok(())
    }
}

fn color(path: &str, c: &Color) -> R {
    for (i, x) in c.components().iter().enumerate() {
        let p = format!("{path}[{i}]");
        if i == 3 {
            unit_range(&p, *x)?;
        } else {
            non_negative(&p, *x)?;
        }
    }
    Ok(())
}

fn paint(path: &str, p: &Paint) -> R {
    match p {
        Paint::Constant(c) => color(path, c),
        Paint::Image { image } => image_shape(&format!("{path}.image"), image),
    }
}

fn image_shape(path: &str, s: &ImageShape) -> R {
    non_empty_path(&format!("{path}.path"), &s.path)?;
    positive(&format!("{path}.width"), s.width)?;
    finite_vec(&format!("{path}.center"), &s.center)?;
    unit_range(&format!("{path}.threshold"), s.threshold)?;
    non_negative(&format!("{path}.depth"), s.depth)
}

fn outline(path: &str, pts: &[Vec2]) -> R {
    if pts.len() < 3 {
        return Err(SceneError::invalid(
            path,
            format!("an outline needs at least 3 points, got {}", pts.len()),
        ));
    }
    for (i, p) in pts.iter().enumerate() {
        finite_vec(&format!("{path}[{i}]"), p)?;
    }
    Ok(())
}

fn box_shape(path: &str, b: &BoxShape) -> R {
    finite_vec(&format!("{path}.min"), &b.min)?;
    finite_vec(&format!("{path}.max"), &b.max)?;
    for axis in 0..3 {
        if b.max[axis] < b.min[axis] {
            return Err(SceneError::invalid(
                format!("{path}.max[{axis}]"),
                format!(
                    "max ({:?}) must not be below min ({:?}) on axis {}",
                    b.max[axis],
                    b.min[axis],
                    ["x", "y", "z"][axis]
                ),
            ));
        }
    }
    Ok(())
}

fn sphere_shape(path: &str, s: &SphereShape) -> R {
    finite_vec(&format!("{path}.center"), &s.center)?;
    positive(&format!("{path}.radius"), s.radius)
}

/// Check a shape at `path` (the path of the value holding `{ "kind": ... }`).
pub(crate) fn shape(path: &str, s: &Shape) -> R {
    let p = format!("{path}.{}", s.kind());
    match s {
        Shape::Sphere(s) => sphere_shape(&p, s),
        Shape::Box(b) => box_shape(&p, b),
        Shape::Polygon(poly) => {
            outline(&format!("{p}.points"), &poly.points)?;
            for (i, h) in poly.holes.iter().enumerate() {
                outline(&format!("{p}.holes[{i}]"), h)?;
            }
            finite_vec(&format!("{p}.center"), &poly.center)?;
            non_negative(&format!("{p}.depth"), poly.depth)
        }
        Shape::Text(t) => {
            if t.text.trim().is_empty() {
                return Err(SceneError::invalid(
                    format!("{p}.text"),
                    "the text is empty",
                ));
            }
            if let Some(font) = &t.font {
                non_empty_path(&format!("{p}.font"), font)?;
            }
            positive(&format!("{p}.size"), t.size)?;
            finite_vec(&format!("{p}.center"), &t.center)?;
            non_negative(&format!("{p}.depth"), t.depth)
        }
        Shape::Image(img) => image_shape(&p, img),
        Shape::Mesh(m) => {
            non_empty_path(&format!("{p}.path"), &m.path)?;
            positive(&format!("{p}.scale"), m.scale)?;
            finite_vec(&format!("{p}.translate"), &m.translate)
        }
        Shape::File(f) => non_empty_path(&p, f),
    }
}

/// Validate a parsed scene. Errors carry the JSON path of the offending value
/// but no file or line: [`SceneError::locate`] adds those (as [`crate::load`]
/// does).
pub fn validate(scene: &Scene) -> Result<(), SceneError> {
    checked_timing(scene).map(|_| ())
}

/// [`validate`], returning the scene's checked [`Timing`] (what
/// [`crate::build`] hands the solver).
pub(crate) fn checked_timing(scene: &Scene) -> Result<Timing, SceneError> {
    if scene.wisp != 1 {
        return Err(SceneError::invalid(
            "wisp",
            format!(
                "this wisp reads scene format version 1, the file says {}",
                scene.wisp
            ),
        ));
    }
    let timing = timing(scene)?;
    let counts = groups(scene)?;

    for (i, f) in scene.forces.iter().enumerate() {
        force(&format!("forces[{i}].{}", f.kind()), f)?;
    }
    for (i, c) in scene.colliders.iter().enumerate() {
        collider(&format!("colliders[{i}]"), c)?;
    }
    step_stability(scene, timing)?;
    crate::reach::check(scene, timing)?;
    for (i, k) in scene.keyframes.iter().enumerate() {
        keyframe(&format!("keyframes[{i}].{}", k.kind()), k, &counts, timing)?;
    }
    crate::life::check(scene, timing)?;
    arrivals_possible(scene, timing)?;
    output(&scene.output)?;
    crate::paths::check(scene)?;
    Ok(timing)
}

/// The scene's step grid, checked by the solver's own rule ([`Timing::new`]:
/// fps, then substeps, then frames) with the format's cap on substeps.
fn timing(scene: &Scene) -> Result<Timing, SceneError> {
    match Timing::new(scene.fps, scene.substeps, scene.frames) {
        Err(TimingError::Fps(fps)) => Err(bad_number("fps", fps, POSITIVE)),
        _ if !(1..=MAX_SUBSTEPS).contains(&scene.substeps) => Err(SceneError::invalid(
            "substeps",
            format!(
                "`substeps` must be between 1 and {MAX_SUBSTEPS}, got {}",
                scene.substeps
            ),
        )),
        // With fps and substeps fine, what is left is the frame count.
        Err(_) => Err(SceneError::invalid("frames", "`frames` must be at least 1")),
        Ok(t) => Ok(t),
    }
}

/// Integration steps per second (fps · substeps), in f64 as
/// [`Timing::step_at`] computes them.
fn steps_per_second(timing: Timing) -> f64 {
    timing.fps as f64 * timing.substeps as f64
}

/// The integrator is explicit: velocity-proportional forces must not remove
/// more than the whole velocity in one step, or the velocity flips sign and
/// grows every step until it overflows f32 (NaN positions). Linear drag and
/// wind add their rates; quadratic drag's rate is `quadratic · speed`, taken
/// at the larger of the terminal speed under the constant forces and the
/// fastest initial speed. The first force that takes the sum past `1 / dt`
/// is the error.
fn step_stability(scene: &Scene, timing: Timing) -> R {
    let rate = steps_per_second(timing);
    let dt = 1.0 / rate;
    let mut constant = [0f64; 3];
    for f in &scene.forces {
        // Wind pushes with `strength · velocity` when the particle is at rest.
        let (a, factor) = match f {
            Force::Gravity(g) => (g.acceleration, 1.0),
            Force::Buoyancy(b) => (b.acceleration, 1.0),
            Force::Wind(w) => (w.velocity, w.strength as f64),
            _ => continue,
        };
        for (c, x) in constant.iter_mut().zip(a) {
            *c += x as f64 * factor;
        }
    }
    let g = constant.iter().map(|c| c * c).sum::<f64>().sqrt();
    let v0 = scene
        .groups
        .iter()
        .map(|g| {
            g.velocity
                .iter()
                .map(|x| (*x as f64).powi(2))
                .sum::<f64>()
                .sqrt()
                + g.velocity_jitter as f64
        })
        .fold(0.0, f64::max);
    let quadratic: f64 = scene
        .forces
        .iter()
        .map(|f| match f {
            Force::Drag(d) => d.quadratic as f64,
            _ => 0.0,
        })
        .sum();
    let speed = if quadratic > 0.0 {
        (g / quadratic).sqrt().max(v0)
    } else {
        v0
    };
    let mut k = 0.0f64;
    for (i, f) in scene.forces.iter().enumerate() {
        let (field, add) = match f {
            Force::Drag(d) if d.linear > 0.0 || d.quadratic > 0.0 => {
                let field = if d.quadratic > 0.0 {
                    "quadratic"
                } else {
                    "linear"
                };
                (field, d.linear as f64 + d.quadratic as f64 * speed)
            }
            Force::Wind(w) if w.strength > 0.0 => ("strength", w.strength as f64),
            _ => continue,
        };
        k += add;
        if k * dt > 1.0 {
            return Err(SceneError::invalid(
                format!("forces[{i}].{}.{field}", f.kind()),
                format!(
                    "drag and wind slow particles at {k:.3e} /s{}, faster than the {rate} \
                     integration steps per second (fps · substeps) can follow: the velocity would \
                     flip and grow every step until it overflows; lower it, or raise fps or substeps",
                    if quadratic > 0.0 {
                        format!(" (quadratic drag taken at {speed:.3e} m/s)")
                    } else {
                        String::new()
                    }
                ),
            ));
        }
    }
    Ok(())
}

/// Exact arrival must be possible: a position or boundary keyframe on a whole
/// group cannot arrive while another one on the whole group that wins over it
/// (higher priority; ties: later start, then later in the file) is steering
/// the same particles at its last step. Keyframes with `select` may act on
/// other particles and are not compared.
fn arrivals_possible(scene: &Scene, timing: Timing) -> R {
    let step_at = |t| timing.step_at(t);
    let whole = |k: &Keyframe| {
        matches!(k, Keyframe::Position(_) | Keyframe::Boundary(_)) && k.common().select.is_none()
    };
    for (b, kb) in scene.keyframes.iter().enumerate() {
        if !whole(kb) {
            continue;
        }
        let cb = kb.common();
        let arrival = step_at(cb.end);
        for (a, ka) in scene.keyframes.iter().enumerate() {
            let ca = ka.common();
            if a == b || !whole(ka) || ca.group != cb.group {
                continue;
            }
            let (sa, sb) = (step_at(ca.start), step_at(cb.start));
            let wins = (ka.priority(), sa, a) > (kb.priority(), sb, b);
            if wins && sa < arrival && arrival <= step_at(ca.end) {
                return Err(SceneError::invalid(
                    format!("keyframes[{b}].{}.end", kb.kind()),
                    format!(
                        "cannot arrive at {:?} s: keyframes[{a}].{} (priority {}) steers the same \
                         particles from {:?} s to {:?} s and wins over this one (priority {}); \
                         {}",
                        cb.end,
                        ka.kind(),
                        ka.priority(),
                        ca.start,
                        ca.end,
                        kb.priority(),
                        if sb < sa {
                            format!(
                                "end this keyframe by {:?} s or give it a higher priority",
                                ca.start
                            )
                        } else {
                            "give it a higher priority or move it out of that window".to_string()
                        }
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Group checks; returns each group's count by name (`None`: one per pixel,
/// not known before the image is read).
fn groups(scene: &Scene) -> Result<GroupCounts<'_>, SceneError> {
    if scene.groups.is_empty() {
        return Err(SceneError::invalid(
            "groups",
            "a scene needs at least one group",
        ));
    }
    if scene.groups.len() > MAX_GROUPS {
        return Err(SceneError::invalid(
            "groups",
            format!("at most {MAX_GROUPS} groups, got {}", scene.groups.len()),
        ));
    }
    let mut by_name: BTreeMap<&str, (usize, Option<u64>)> = BTreeMap::new();
    let mut total: u64 = 0;
    for (i, g) in scene.groups.iter().enumerate() {
        let p = format!("groups[{i}]");
        if g.name.trim().is_empty() {
            return Err(SceneError::invalid(
                format!("{p}.name"),
                "the group name is empty",
            ));
        }
        if let Some((first, _)) = by_name.get(g.name.as_str()) {
            return Err(SceneError::invalid(
                format!("{p}.name"),
                format!("duplicate group name \"{}\" (also groups[{first}])", g.name),
            ));
        }
        emission_and_lifetime(&p, g)?;
        match crate::life::group_count(g) {
            Some(0) => return Err(SceneError::invalid(format!("{p}.count"), "`count` must be at least 1")),
            Some(n) => {
                total = total.saturating_add(n);
                if total > MAX_PARTICLES {
                    let gb = total.saturating_mul(BYTES_PER_PARTICLE) as f64 / 1e9;
                    return Err(SceneError::invalid(
                        format!("{p}.count"),
                        format!(
                            "{total} particles in total is more than the limit of {MAX_PARTICLES} \
                             (the particle state alone would need about {gb:.0} GB)"
                        ),
                    ));
                }
            }
            None if !matches!(g.emit.shape, Shape::Image(_)) => {
                return Err(SceneError::invalid(
                    format!("{p}.count"),
                    "`count` is required (or an `emission.rate`; only an image emitter may leave it out: one particle per pixel)",
                ))
            }
            None => {}
        }
        shape(&format!("{p}.emit"), &g.emit)?;
        motion(&format!("{p}.emit"), g.emit.motion.as_ref())?;
        non_negative(&format!("{p}.inherit_velocity"), g.inherit_velocity)?;
        finite_vec(&format!("{p}.velocity"), &g.velocity)?;
        non_negative(&format!("{p}.velocity_jitter"), g.velocity_jitter)?;
        paint(&format!("{p}.color"), &g.color)?;
        positive(&format!("{p}.radius"), g.radius)?;
        if let Some(sp) = &g.spin {
            non_negative(&format!("{p}.spin.speed"), sp.speed)?;
            non_negative(&format!("{p}.spin.jitter"), sp.jitter)?;
        }
        if let Some(InitialOrientation::Quat(q)) = &g.orientation {
            quaternion(&format!("{p}.orientation"), q)?;
        }
        by_name.insert(&g.name, (i, crate::life::group_count(g)));
    }
    Ok(by_name)
}

/// A shape's `motion` (at `p`): at least one key, times finite, ≥ 0 and
/// increasing, finite offsets, rotations and pivot, positive scales.
fn motion(p: &str, m: Option<&Motion>) -> R {
    let Some(m) = m else {
        return Ok(());
    };
    if m.motion.is_empty() {
        return Err(SceneError::invalid(
            format!("{p}.motion"),
            "a `motion` needs at least one key",
        ));
    }
    finite_vec(&format!("{p}.pivot"), &m.pivot)?;
    for (i, k) in m.motion.iter().enumerate() {
        let at = |f: &str| format!("{p}.motion[{i}].{f}");
        non_negative(&at("t"), k.t)?;
        if i > 0 && k.t <= m.motion[i - 1].t {
            return Err(SceneError::invalid(
                at("t"),
                format!(
                    "motion keys go forward in time: {} s after {} s",
                    k.t,
                    m.motion[i - 1].t
                ),
            ));
        }
        finite_vec(&at("translate"), &k.translate)?;
        finite_vec(&at("rotate"), &k.rotate)?;
        positive(&at("scale"), k.scale)?;
    }
    Ok(())
}

/// A boundary keyframe's moving `shape`: its motion, and none of what does
/// not follow it yet (a morph's in-between shapes, staggered holds).
fn moving_target(p: &str, b: &BoundaryKeyframe) -> R {
    let sp = format!("{p}.shape");
    motion(&sp, b.shape.motion.as_ref())?;
    if b.shape.motion.is_none() {
        return Ok(());
    }
    let refuse = |what: &str| {
        Err(SceneError::invalid(
            format!("{sp}.motion"),
            format!("a moving boundary shape cannot have {what} (not supported yet)"),
        ))
    };
    if b.morph_from.is_some() {
        return refuse("a `morph_from`");
    }
    if b.stagger.is_some() {
        return refuse("a `stagger`");
    }
    Ok(())
}

/// A group's `emission` and `lifetime`: times in order, positive rates and
/// lifetimes, and a `count` that agrees with the rate when both are given.
fn emission_and_lifetime(p: &str, g: &Group) -> R {
    if let Some(e) = &g.emission {
        non_negative(&format!("{p}.emission.start"), e.start)?;
        non_negative(&format!("{p}.emission.end"), e.end)?;
        if e.end < e.start {
            return Err(SceneError::invalid(
                format!("{p}.emission.end"),
                format!("`end` ({}) is before `start` ({})", e.end, e.start),
            ));
        }
        if let Some(rate) = e.rate {
            positive(&format!("{p}.emission.rate"), rate)?;
            let n = crate::life::rate_count(e).unwrap_or(0);
            if n == 0 {
                return Err(SceneError::invalid(
                    format!("{p}.emission.rate"),
                    format!(
                        "{rate} per second over [{}, {}] s gives no particle",
                        e.start, e.end
                    ),
                ));
            }
            if let Some(count) = g.count.filter(|&c| c != n) {
                return Err(SceneError::invalid(
                    format!("{p}.count"),
                    format!(
                        "`count` {count} disagrees with `emission.rate` ({rate} per second over \
                         {} s is {n}); leave one out",
                        e.end - e.start
                    ),
                ));
            }
        }
    }
    match &g.lifetime {
        None => Ok(()),
        Some(Lifetime::Seconds(s)) => positive(&format!("{p}.lifetime"), *s),
        Some(Lifetime::Random(r)) => {
            positive(&format!("{p}.lifetime.mean"), r.mean)?;
            non_negative(&format!("{p}.lifetime.jitter"), r.jitter)?;
            if r.jitter >= r.mean {
                return Err(SceneError::invalid(
                    format!("{p}.lifetime.jitter"),
                    format!(
                        "`jitter` ({}) must be below `mean` ({}): lifetimes would reach 0",
                        r.jitter, r.mean
                    ),
                ));
            }
            Ok(())
        }
    }
}

fn force(p: &str, f: &Force) -> R {
    let at = |k: &str| format!("{p}.{k}");
    match f {
        Force::Gravity(g) => finite_vec(&at("acceleration"), &g.acceleration),
        Force::Buoyancy(b) => finite_vec(&at("acceleration"), &b.acceleration),
        Force::Drag(d) => {
            non_negative(&at("linear"), d.linear)?;
            non_negative(&at("quadratic"), d.quadratic)
        }
        Force::Wind(w) => {
            finite_vec(&at("velocity"), &w.velocity)?;
            non_negative(&at("strength"), w.strength)
        }
        Force::Turbulence(t) => {
            finite(&at("amplitude"), t.amplitude)?;
            positive(&at("frequency"), t.frequency)?;
            if let Some(torque) = t.torque {
                finite(&at("torque"), torque)?;
            }
            non_negative(&at("evolution"), t.evolution)
        }
        Force::AngularDrag(d) => non_negative(&at("linear"), d.linear),
        Force::Vortex(v) => {
            finite_vec(&at("center"), &v.center)?;
            nonzero_vec(&at("axis"), &v.axis)?;
            finite(&at("strength"), v.strength)?;
            non_negative(&at("falloff"), v.falloff)
        }
        Force::Attractor(a) => {
            finite_vec(&at("center"), &a.center)?;
            finite(&at("strength"), a.strength)?;
            non_negative(&at("falloff"), a.falloff)
        }
    }
}

fn collider(p: &str, c: &Collider) -> R {
    motion(p, c.motion.as_ref())?;
    let g = format!("{p}.{}", c.shape.kind());
    match &c.shape {
        ColliderShape::Plane(pl) => {
            finite_vec(&format!("{g}.point"), &pl.point)?;
            nonzero_vec(&format!("{g}.normal"), &pl.normal)?;
        }
        ColliderShape::Sphere(s) => sphere_shape(&g, s)?,
        ColliderShape::Box(b) => box_shape(&g, b)?,
        ColliderShape::Mesh(m) => {
            non_empty_path(&format!("{g}.path"), &m.path)?;
            positive(&format!("{g}.scale"), m.scale)?;
            finite_vec(&format!("{g}.translate"), &m.translate)?;
        }
    }
    unit_range(&format!("{p}.bounce"), c.bounce)?;
    unit_range(&format!("{p}.friction"), c.friction)
}

/// Each group's index and count by name (`None`: one per pixel, not known
/// before the image is read).
type GroupCounts<'a> = BTreeMap<&'a str, (usize, Option<u64>)>;

fn keyframe(p: &str, k: &Keyframe, groups: &GroupCounts<'_>, timing: Timing) -> R {
    let c = k.common();
    let group_count = keyframe_group(p, &c, groups)?;
    window(p, &c, timing)?;
    hold(p, &c.hold)?;
    unit_range(&format!("{p}.randomness"), c.randomness)?;
    let members = selected(p, &c, group_count)?;
    steering_fields(p, k, &c)?;
    match k {
        Keyframe::Position(pk) => {
            stagger(p, &pk.stagger, &c)?;
            avoid(p, &pk.avoid_colliders)?;
            position(p, pk)
        }
        Keyframe::Boundary(b) => {
            shape(&format!("{p}.shape"), &b.shape)?;
            moving_target(p, b)?;
            if let Some(c) = b.confine {
                unit_range(&format!("{p}.confine"), c)?;
            }
            arrival(p, &b.arrival_velocity)?;
            stagger(p, &b.stagger, &c)?;
            avoid(p, &b.avoid_colliders)?;
            if b.stagger.is_some() && b.morph_from.is_some() {
                return Err(SceneError::invalid(
                    format!("{p}.stagger"),
                    "`stagger` does not combine with `morph_from` yet",
                ));
            }
            match &b.morph_from {
                Some(m) => shape(&format!("{p}.morph_from"), m),
                None => Ok(()),
            }
        }
        Keyframe::Density(d) => {
            arrival(p, &d.arrival_velocity)?;
            density(p, d, members)
        }
        Keyframe::Color(ck) => paint(&format!("{p}.to"), &ck.to),
        Keyframe::Alpha(a) => unit_range(&format!("{p}.to"), a.to),
        Keyframe::Radius(r) => positive(&format!("{p}.to"), r.to),
        Keyframe::Velocity(v) => finite_vec(&format!("{p}.to"), &v.to),
        Keyframe::Orientation(o) => orientation(p, o),
    }
}

/// The count of the keyframe's group; an unknown group is an error listing
/// the scene's groups.
fn keyframe_group(
    p: &str,
    c: &KeyframeCommon<'_>,
    groups: &GroupCounts<'_>,
) -> Result<Option<u64>, SceneError> {
    match groups.get(c.group) {
        Some((_, n)) => Ok(*n),
        None => {
            let names: Vec<String> = groups.keys().map(|n| format!("\"{n}\"")).collect();
            Err(SceneError::invalid(
                format!("{p}.group"),
                format!(
                    "unknown group \"{}\" (the scene's groups: {})",
                    c.group,
                    names.join(", ")
                ),
            ))
        }
    }
}

/// The keyframe's `start` and `end`, checked by the solver's own rule
/// ([`Window::steps`]: `start` finite and not negative, `end` finite and at
/// least one integration step after `start`); an `end` before `start` is
/// said as such. A keyframe that starts at or after the run's last frame
/// would never act: an error, not silently nothing.
fn window(p: &str, c: &KeyframeCommon<'_>, timing: Timing) -> R {
    let (start, end) = (c.start, c.end);
    match Window::span(start, end).steps(timing) {
        Ok(_) => after_the_end(p, start, timing),
        Err(WindowError::Start(v)) => Err(bad_number(&format!("{p}.start"), v, NOT_NEGATIVE)),
        // Only a non-finite `end` is refused before the steps are compared.
        Err(WindowError::End(v)) => Err(bad_number(&format!("{p}.end"), v, "be finite")),
        Err(_) if end < start => Err(SceneError::invalid(
            format!("{p}.end"),
            format!("end ({end:?} s) must be after start ({start:?} s)"),
        )),
        // Times are f32: `0.5` and `0.500000001` are the same number.
        Err(_) if end == start => Err(SceneError::invalid(
            format!("{p}.end"),
            format!(
                "end must be after start: both are {end:?} s as wisp reads times (single \
                 precision, about 7 significant digits)"
            ),
        )),
        Err(_) => Err(SceneError::invalid(
            format!("{p}.end"),
            format!(
                "end ({end:?} s) must be at least one integration step ({:.4} s = \
                 1/(fps·substeps)) after start ({start:?} s)",
                1.0 / steps_per_second(timing),
            ),
        )),
    }
}

/// A keyframe starting at or after the run's last frame is an error at its
/// `start`.
fn after_the_end(p: &str, start: f32, timing: Timing) -> R {
    if timing.step_at(start) < timing.total_steps() {
        return Ok(());
    }
    let last = f64::from(timing.frames - 1) / f64::from(timing.fps);
    Err(SceneError::invalid(
        format!("{p}.start"),
        format!(
            "the keyframe starts at {start:?} s, not before the run's last frame ({last:.4} s: \
             frame {} at {} fps), so it would never act; raise `frames` or start it earlier",
            timing.frames, timing.fps
        ),
    ))
}

/// A hold: seconds not negative, or a spring with a positive stiffness.
fn hold(p: &str, h: &Hold) -> R {
    match h {
        Hold::Seconds(s) => non_negative(&format!("{p}.hold"), *s),
        Hold::Spring(s) => {
            non_negative(&format!("{p}.hold.duration"), s.duration)?;
            positive(&format!("{p}.hold.spring"), s.spring)?;
            match s.damping {
                Some(d) => non_negative(&format!("{p}.hold.damping"), d),
                None => Ok(()),
            }
        }
    }
}

/// The `select` checks; returns how many particles the keyframe acts on,
/// when known.
fn selected(
    p: &str,
    c: &KeyframeCommon<'_>,
    group_count: Option<u64>,
) -> Result<Option<u64>, SceneError> {
    match c.select {
        None => Ok(group_count),
        Some(Select::Fraction(f)) => {
            let sp = format!("{p}.select.fraction");
            finite(&sp, f)?;
            if !(f > 0.0 && f <= 1.0) {
                return Err(SceneError::invalid(
                    sp,
                    format!("`fraction` must be in (0, 1], got {f:?}"),
                ));
            }
            Ok(group_count.map(|n| ((n as f64 * f as f64).round() as u64).clamp(1, n)))
        }
        Some(Select::Count(n)) => {
            let sp = format!("{p}.select.count");
            if n == 0 {
                return Err(SceneError::invalid(sp, "`count` must be at least 1"));
            }
            if let Some(total) = group_count {
                if n > total {
                    return Err(SceneError::invalid(
                        sp,
                        format!(
                            "selects {n} particles but group \"{}\" has {total}",
                            c.group
                        ),
                    ));
                }
            }
            Ok(Some(n))
        }
    }
}

/// `plausibility` on keyframes that move particles; on attribute keyframes
/// the fields that steer paths (`hold`, `plausibility`, `priority`) would
/// silently do nothing, so they are refused.
fn steering_fields(p: &str, k: &Keyframe, c: &KeyframeCommon<'_>) -> R {
    if k.moves_particles() {
        return match c.plausibility {
            Some(pl) => plausibility(&format!("{p}.plausibility"), pl),
            None => Ok(()),
        };
    }
    let kind = k.kind();
    // An orientation keyframe holds its target (pinned, `orientation`).
    if c.hold != Hold::default() && !matches!(k, Keyframe::Orientation(_)) {
        return Err(SceneError::invalid(
            format!("{p}.hold"),
            format!("`hold` does not apply to {kind} keyframes"),
        ));
    }
    if c.plausibility.is_some() {
        return Err(SceneError::invalid(
            format!("{p}.plausibility"),
            format!("`plausibility` does not apply to {kind} keyframes"),
        ));
    }
    if c.priority.is_some() {
        return Err(SceneError::invalid(
            format!("{p}.priority"),
            format!("`priority` does not apply to {kind} keyframes (later ones apply over earlier ones)"),
        ));
    }
    Ok(())
}

fn position(p: &str, pk: &PositionKeyframe) -> R {
    match &pk.target {
        PositionTarget::Initial => {}
        PositionTarget::Image(img) => image_shape(&format!("{p}.target.image"), img)?,
        PositionTarget::Points(f) => non_empty_path(&format!("{p}.target.points"), f)?,
    }
    arrival(p, &pk.arrival_velocity)
}

/// An orientation keyframe: a pinned hold (a spring has no meaning for a
/// rotation here), a valid target.
fn orientation(p: &str, o: &OrientationKeyframe) -> R {
    if !matches!(o.hold, Hold::Seconds(_)) {
        return Err(SceneError::invalid(
            format!("{p}.hold"),
            "an orientation keyframe holds its target: give `hold` in seconds",
        ));
    }
    match &o.to {
        OrientationTo::Quat(q) => quaternion(&format!("{p}.to"), q),
        OrientationTo::Initial => Ok(()),
        OrientationTo::Align(a) => nonzero_vec(&format!("{p}.to.up"), &a.up),
    }
}

/// Collider avoidance: a clearance > 0 m, a follow in [0, 1].
fn avoid(p: &str, a: &Option<AvoidColliders>) -> R {
    if let Some(AvoidColliders::On(a)) = a {
        positive(&format!("{p}.avoid_colliders.clearance"), a.clearance)?;
        unit_range(&format!("{p}.avoid_colliders.follow"), a.follow)?;
    }
    Ok(())
}

/// A stagger's spread: a number of seconds ≥ 0 that fits in the window.
fn stagger(p: &str, s: &Option<Stagger>, c: &KeyframeCommon<'_>) -> R {
    let Some(s) = s else { return Ok(()) };
    let at = format!("{p}.stagger.spread");
    non_negative(&at, s.spread)?;
    let window = c.end - c.start;
    if s.spread >= window {
        return Err(SceneError::invalid(
            at,
            format!(
                "`spread` ({} s) must be shorter than the keyframe's window ({window} s: start {} s to end {} s)",
                s.spread, c.start, c.end
            ),
        ));
    }
    Ok(())
}

fn arrival(p: &str, a: &Option<ArrivalVelocity>) -> R {
    match a {
        Some(ArrivalVelocity::Velocity(v)) => finite_vec(&format!("{p}.arrival_velocity"), v),
        _ => Ok(()),
    }
}

/// A density keyframe's source, targets and refinement; `members` is how
/// many particles it acts on, when known.
fn density(p: &str, d: &DensityKeyframe, members: Option<u64>) -> R {
    let at = |f: &str| format!("{p}.{f}");
    shape(&at("source"), &d.source)?;
    if d.targets.is_empty() {
        return Err(SceneError::invalid(
            at("targets"),
            "a density keyframe needs at least one target",
        ));
    }
    let mut sum: u64 = 0;
    for (i, t) in d.targets.iter().enumerate() {
        shape(&at(&format!("targets[{i}].region")), &t.region)?;
        if t.count == 0 {
            return Err(SceneError::invalid(
                at(&format!("targets[{i}].count")),
                "`count` must be at least 1",
            ));
        }
        sum = sum.saturating_add(t.count);
    }
    if let Some(n) = members {
        if sum > n {
            return Err(SceneError::invalid(
                at("targets"),
                format!("the targets ask for {sum} particles but the keyframe acts on {n}"),
            ));
        }
    }
    match d.refine {
        Refine::Tree(t) if t.leaf == 0 => Err(SceneError::invalid(
            at("refine.leaf"),
            "`leaf` must be at least 1",
        )),
        _ => Ok(()),
    }
}

fn plausibility(p: &str, pl: &Plausibility) -> R {
    count_in(&format!("{p}.attempts"), pl.attempts, MAX_ATTEMPTS)?;
    count_in(&format!("{p}.lookahead"), pl.lookahead, MAX_LOOKAHEAD)?;
    positive(&format!("{p}.accept"), pl.accept)?;
    positive(&format!("{p}.sigma_d"), pl.sigma_d)?;
    // k = 0 or c = 0 switch a criterion off, which is meaningful; negative
    // values would reward what the criteria penalise.
    non_negative(&format!("{p}.k"), pl.k)?;
    non_negative(&format!("{p}.c"), pl.c)?;
    match pl.target {
        Some(t) => positive(&format!("{p}.target"), t),
        None => Ok(()),
    }
}

/// A count-like field must be 1 to `most`.
fn count_in(path: &str, n: u32, most: u32) -> R {
    if (1..=most).contains(&n) {
        return Ok(());
    }
    Err(SceneError::invalid(
        path,
        format!("`{}` must be 1 to {most}, got {n}", last_key(path)),
    ))
}

fn output(o: &Output) -> R {
    if o.formats.is_empty() {
        return Err(SceneError::invalid(
            "output.formats",
            "at least one format is needed",
        ));
    }
    for (i, f) in o.formats.iter().enumerate() {
        if o.formats[..i].contains(f) {
            return Err(SceneError::invalid(
                format!("output.formats[{i}]"),
                format!("format \"{}\" is listed twice", f.as_str()),
            ));
        }
    }
    for (i, a) in o.attributes.iter().enumerate() {
        if o.attributes[..i].contains(a) {
            return Err(SceneError::invalid(
                format!("output.attributes[{i}]"),
                format!("attribute \"{}\" is listed twice", a.as_str()),
            ));
        }
    }
    if let Some(d) = &o.dir {
        non_empty_path("output.dir", d)?;
    }
    if let Some(i) = &o.instance {
        non_empty_path("output.instance.mesh", &i.mesh)?;
        positive("output.instance.scale", i.scale)?;
        if !o.formats.contains(&Format::Glb) && !o.formats.contains(&Format::Usd) {
            return Err(SceneError::invalid(
                "output.instance",
                "instances are drawn in glb and usd caches: add \"glb\" or \"usd\" to output.formats",
            ));
        }
    }
    Ok(())
}
