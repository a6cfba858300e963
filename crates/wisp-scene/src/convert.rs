//! Scene types → the solver's (and `wisp-shapes`') types: every mapping of a
//! scene value onto a `wisp_core` value is here, as a `From` impl where the
//! value alone decides the result, or as a small function where it needs more
//! (the scene seed, a resolved member list). Scene types are written
//! `types::X`, the solver's `wisp_core::X`, so the names that both crates use
//! (`Force`, `Collider`, `Hold`, `Scaling`, `Plausibility`, ...) stay apart.
//!
//! Nothing here reads files: what a conversion needs from one (a mesh, an
//! image, a region's shape) is built by `spec.rs` and handed in.

use crate::error::SceneError;
use crate::types::{self, KeyframeCommon};
use glam::{Vec3, Vec4};
use wisp_core::rng::{self, Purpose};
use wisp_core::{AttributeKeyframe, AttributeTarget, Targets};

/// A scene vector (`[x, y, z]`) as a glam vector.
pub(crate) fn v3(a: types::Vec3) -> Vec3 {
    Vec3::from_array(a)
}

/// `From` a scene enum to the solver's (or `wisp-shapes'`) enum of the same
/// unit variants, variant by variant.
macro_rules! same_variants {
    ($scene:ty => $other:ty { $($variant:ident),+ $(,)? }) => {
        impl From<$scene> for $other {
            fn from(v: $scene) -> Self {
                type Scene = $scene;
                match v {
                    $(Scene::$variant => Self::$variant,)+
                }
            }
        }
    };
}

same_variants!(types::Scaling => wisp_core::Scaling { Linear, EaseIn, EaseOut, Smooth });
same_variants!(types::Assignment => wisp_core::Assignment { Random, Nearest, InOrder });
same_variants!(types::RefineSchedule => wisp_core::RefineSchedule { Linear, Late });
same_variants!(types::Sampling => wisp_shapes::Sampling { Uniform, BlueNoise });
same_variants!(types::MeshFill => wisp_shapes::Fill { Volume, Surface });

impl From<&types::Plausibility> for wisp_core::Plausibility {
    fn from(p: &types::Plausibility) -> Self {
        wisp_core::Plausibility {
            attempts: p.attempts,
            lookahead: p.lookahead,
            accept: p.accept,
            sigma_d: p.sigma_d,
            k: p.k,
            c: p.c,
            target: p.target,
        }
    }
}

impl From<types::Refine> for wisp_core::Refine {
    fn from(r: types::Refine) -> Self {
        match r {
            types::Refine::None => wisp_core::Refine::None,
            types::Refine::Random => wisp_core::Refine::Random,
            types::Refine::Tree(t) => wisp_core::Refine::Tree {
                schedule: t.schedule.into(),
                leaf: t.leaf,
            },
        }
    }
}

/// A constant colour as a colour keyframe's target: RGB leaves alpha alone.
impl From<types::Color> for AttributeTarget {
    fn from(c: types::Color) -> Self {
        match c {
            types::Color::Rgb(c) => AttributeTarget::Rgb(v3(c)),
            types::Color::Rgba(c) => AttributeTarget::Rgba(Vec4::from_array(c)),
        }
    }
}

/// The keyframe's window (its hold as seconds) and the solver's hold mode.
pub(crate) fn window(c: &KeyframeCommon<'_>) -> (wisp_core::Window, wisp_core::Hold) {
    let (hold, mode) = match c.hold {
        types::Hold::Seconds(s) => (s, wisp_core::Hold::Pin),
        types::Hold::Spring(s) => (
            s.duration,
            wisp_core::Hold::Spring {
                stiffness: s.spring,
                damping: s.damping(),
            },
        ),
    };
    let window = wisp_core::Window {
        start: c.start,
        end: c.end,
        hold,
    };
    (window, mode)
}

/// Force `index` of the scene; a turbulence without its own `seed` gets a
/// field of its own, drawn from the scene seed and the index. `None` for
/// spin-only entries (`angular_drag`, see `orientation::spin`).
pub(crate) fn force(seed: u64, index: usize, f: &types::Force) -> Option<wisp_core::Force> {
    Some(match f {
        types::Force::AngularDrag(_) => return None,
        types::Force::Gravity(g) => wisp_core::Force::Gravity {
            acceleration: v3(g.acceleration),
        },
        types::Force::Buoyancy(b) => wisp_core::Force::Buoyancy {
            acceleration: v3(b.acceleration),
        },
        types::Force::Drag(d) => wisp_core::Force::Drag {
            linear: d.linear,
            quadratic: d.quadratic,
        },
        types::Force::Wind(w) => wisp_core::Force::Wind {
            velocity: v3(w.velocity),
            strength: w.strength,
        },
        types::Force::Turbulence(t) => wisp_core::Force::Turbulence {
            amplitude: t.amplitude,
            frequency: t.frequency,
            evolution: t.evolution,
            // Each turbulence entry gets its own field unless the scene pins one.
            seed: t.seed.unwrap_or_else(|| {
                (rng::hash(seed, index as u64, 0, rng::key(Purpose::Noise, 0)) >> 32) as u32
            }),
        },
        types::Force::Vortex(v) => wisp_core::Force::Vortex {
            center: v3(v.center),
            axis: v3(v.axis),
            strength: v.strength,
            falloff: v.falloff,
        },
        types::Force::Attractor(a) => wisp_core::Force::Attractor {
            center: v3(a.center),
            strength: a.strength,
            falloff: a.falloff,
        },
    })
}

/// A collider; `mesh` builds the solid of a mesh collider (it reads the file).
pub(crate) fn collider(
    c: &types::Collider,
    mesh: impl FnOnce(&types::MeshCollider) -> Result<wisp_core::ColliderShape, SceneError>,
) -> Result<wisp_core::Collider, SceneError> {
    let shape = match &c.shape {
        types::ColliderShape::Plane(p) => wisp_core::ColliderShape::Plane {
            point: v3(p.point),
            normal: v3(p.normal),
        },
        types::ColliderShape::Sphere(s) => wisp_core::ColliderShape::Sphere {
            center: v3(s.center),
            radius: s.radius,
        },
        types::ColliderShape::Box(b) => wisp_core::ColliderShape::Box {
            min: v3(b.min),
            max: v3(b.max),
        },
        types::ColliderShape::Mesh(m) => mesh(m)?,
    };
    Ok(wisp_core::Collider {
        shape,
        bounce: c.bounce,
        friction: c.friction,
        motion: c
            .motion
            .as_ref()
            .map(|m| std::sync::Arc::new(pose_track(m))),
    })
}

/// A shape's motion as the solver's pose track.
pub(crate) fn pose_track(m: &types::Motion) -> wisp_core::motion::PoseTrack {
    wisp_core::motion::PoseTrack {
        keys: m
            .motion
            .iter()
            .map(|k| {
                let pose = wisp_core::motion::Pose {
                    translate: v3(k.translate),
                    rotate: wisp_core::motion::rotation_xyz_degrees(k.rotate),
                    scale: k.scale,
                };
                (k.t, pose)
            })
            .collect(),
        smooth: m.interpolation == types::Interpolation::Smooth,
        pivot: v3(m.pivot),
    }
}

/// The solver's position keyframe from the fields every steering keyframe
/// shares, with its resolved members and targets; `default_priority` applies
/// when the scene gives none.
pub(crate) fn position_keyframe(
    label: &str,
    c: &KeyframeCommon<'_>,
    members: Vec<u32>,
    targets: Targets,
    arrival_velocity: Option<Vec3>,
    default_priority: i32,
) -> wisp_core::PositionKeyframe {
    let (window, hold_mode) = window(c);
    wisp_core::PositionKeyframe {
        label: label.to_string(),
        members,
        targets,
        window,
        hold_mode,
        scaling: c.scaling.into(),
        randomness: c.randomness,
        arrival_velocity,
        priority: c.priority.unwrap_or(default_priority),
        plausibility: c.plausibility.map(Into::into),
        morph: None,
        stagger: None,
        confine: 1.0,
        avoid: None,
        motion: None,
    }
}

/// The solver's density keyframe from the scene's, with its resolved
/// candidates, source and targets.
pub(crate) fn density_keyframe(
    label: &str,
    d: &types::DensityKeyframe,
    candidates: Vec<u32>,
    source: wisp_core::RegionRef,
    targets: Vec<wisp_core::DensityTarget>,
) -> wisp_core::DensityKeyframe {
    let c = d.common();
    let (window, hold_mode) = window(&c);
    wisp_core::DensityKeyframe {
        label: label.to_string(),
        candidates,
        source,
        targets,
        refine: d.refine.into(),
        window,
        hold_mode,
        scaling: c.scaling.into(),
        randomness: c.randomness,
        plausibility: c.plausibility.map(Into::into),
        priority: c.priority.unwrap_or(types::DENSITY_PRIORITY),
        arrival_velocity: arrival(d.arrival_velocity),
    }
}

/// The solver's velocity keyframe: members, the velocity to reach, the
/// window (validation refuses a hold), scaling and randomness.
pub(crate) fn velocity_keyframe(
    label: &str,
    c: &KeyframeCommon<'_>,
    members: Vec<u32>,
    to: [f32; 3],
) -> wisp_core::keyframe::VelocityKeyframe {
    let (window, _) = window(c);
    wisp_core::keyframe::VelocityKeyframe {
        label: label.to_string(),
        members,
        to: Vec3::from(to),
        window,
        scaling: c.scaling.into(),
        randomness: c.randomness,
    }
}

/// Collider avoidance for the solver: on with the default settings when
/// the scene says nothing.
pub(crate) fn avoid(a: Option<types::AvoidColliders>) -> Option<wisp_core::Avoid> {
    match a.unwrap_or_default() {
        types::AvoidColliders::Off => None,
        types::AvoidColliders::On(s) => Some(wisp_core::Avoid {
            clearance: s.clearance,
            follow: s.follow,
        }),
    }
}

/// A stagger for the solver.
pub(crate) fn stagger(s: Option<types::Stagger>) -> Option<wisp_core::keyframe::Stagger> {
    use wisp_core::keyframe::StaggerBy;
    s.map(|s| wisp_core::keyframe::Stagger {
        by: match s.by {
            types::StaggerBy::X => StaggerBy::Axis(0),
            types::StaggerBy::Y => StaggerBy::Axis(1),
            types::StaggerBy::Z => StaggerBy::Axis(2),
            types::StaggerBy::Distance => StaggerBy::Distance,
            types::StaggerBy::Random => StaggerBy::Random,
        },
        spread: s.spread,
        reverse: s.reverse,
    })
}

/// A steering keyframe's arrival velocity for the solver: `"zero"` when the
/// scene says nothing, `None` for `"free"`.
pub(crate) fn arrival(a: Option<types::ArrivalVelocity>) -> Option<Vec3> {
    a.unwrap_or_default().vector().map(Vec3::from)
}

/// The solver's attribute keyframe with its resolved members and target.
pub(crate) fn attribute_keyframe(
    label: &str,
    c: &KeyframeCommon<'_>,
    members: Vec<u32>,
    target: AttributeTarget,
) -> AttributeKeyframe {
    AttributeKeyframe {
        label: label.to_string(),
        members,
        target,
        start: c.start,
        end: c.end,
        scaling: c.scaling.into(),
        randomness: c.randomness,
    }
}
