//! Orientation from the scene ([`wisp_core::rotation`]): groups' initial
//! orientations and spins, the spin physics of the `forces` list, and
//! orientation keyframes, whose `align: "normal"` takes the surface normals
//! of the boundary keyframe they accompany.

use crate::shapes;
use crate::types::{self, AlignTo, InitialOrientation, Keyframe, OrientationTo};
use crate::{LoadedScene, SceneError};
use glam::{Quat, Vec3};
use std::sync::Arc;
use wisp_core::rng::{self, Purpose, Stream};
use wisp_core::rotation::{DirectionField, OrientationTarget, Spin, Torque};
use wisp_core::Particles;

/// Whether the scene uses orientation: a group's `spin` or `orientation`,
/// an orientation keyframe, or `orientation` among the output's attributes
/// (identity orientations, so that the cache has the attribute it asks for).
pub(crate) fn used(scene: &types::Scene) -> bool {
    scene
        .output
        .attributes
        .contains(&types::Attribute::Orientation)
        || scene
            .groups
            .iter()
            .any(|g| g.spin.is_some() || g.orientation.is_some())
        || scene
            .keyframes
            .iter()
            .any(|k| matches!(k, Keyframe::Orientation(_)))
}

/// Every particle's initial orientation and spin, by its group: the
/// group's orientation (`"random"`: uniform over rotations) and a spin of
/// `speed ± jitter` about a random axis, each drawn from `(seed, id)`.
pub(crate) fn emit(scene: &types::Scene, particles: &mut Particles) {
    let seed = scene.seed;
    let (groups, ids) = (particles.group.clone(), particles.id.clone());
    particles.set_orientations(|i| {
        let g = &scene.groups[groups[i] as usize];
        let mut s = Stream::new(seed, ids[i] as u64, 0, rng::key(Purpose::Spin, u32::MAX));
        let q = match g.orientation {
            Some(InitialOrientation::Quat(q)) => Quat::from_array(q).normalize(),
            Some(InitialOrientation::Random) => {
                // Shoemake's uniform rotation from three draws.
                let (u1, u2, u3) = (s.uniform(), s.uniform(), s.uniform());
                let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
                let tau = std::f32::consts::TAU;
                Quat::from_xyzw(
                    a * (tau * u2).sin(),
                    a * (tau * u2).cos(),
                    b * (tau * u3).sin(),
                    b * (tau * u3).cos(),
                )
                .normalize()
            }
            None => Quat::IDENTITY,
        };
        let w = match g.spin {
            Some(sp) => {
                let axis = s.in_unit_ball().normalize_or(Vec3::Y);
                let speed = sp.speed + sp.jitter * (2.0 * s.uniform() - 1.0);
                axis * speed.max(0.0)
            }
            None => Vec3::ZERO,
        };
        (q, w)
    });
}

/// The spin physics of the scene's forces: the sum of `angular_drag`
/// entries, the torque of every turbulence with a `torque`.
pub(crate) fn spin(scene: &types::Scene, forces: &[Option<wisp_core::Force>]) -> Spin {
    let mut spin = Spin::default();
    for (f, core) in scene.forces.iter().zip(forces) {
        match (f, core) {
            (types::Force::AngularDrag(d), _) => spin.angular_drag += d.linear,
            (
                types::Force::Turbulence(t),
                Some(wisp_core::Force::Turbulence {
                    amplitude,
                    frequency,
                    evolution,
                    seed,
                }),
            ) => {
                if let Some(factor) = t.torque.filter(|x| *x != 0.0) {
                    spin.torques.push(Torque {
                        amplitude: *amplitude,
                        frequency: *frequency,
                        evolution: *evolution,
                        seed: *seed,
                        factor,
                    });
                }
            }
            _ => {}
        }
    }
    spin
}

/// An orientation keyframe's target; `index` is its place in `keyframes`.
pub(crate) fn target(
    loaded: &LoadedScene,
    label: &str,
    index: usize,
    o: &types::OrientationKeyframe,
) -> Result<OrientationTarget, SceneError> {
    Ok(match o.to {
        OrientationTo::Quat(q) => OrientationTarget::Fixed(Quat::from_array(q).normalize()),
        OrientationTo::Initial => OrientationTarget::Initial,
        OrientationTo::Align(a) => {
            let up = Vec3::from(a.up);
            match a.align {
                AlignTo::Velocity => OrientationTarget::Velocity { up },
                AlignTo::Normal => OrientationTarget::Normal {
                    normal: normals(loaded, label, index, o)?,
                    up,
                },
            }
        }
    })
}

/// The surface normals of the boundary keyframe on the same group that is
/// steering or holding when this keyframe ends (the last such before it in
/// `keyframes`): +Z of a flat shape's plane, else the gradient of the
/// shape's signed distance (outward, toward the nearest surface).
fn normals(
    loaded: &LoadedScene,
    label: &str,
    index: usize,
    o: &types::OrientationKeyframe,
) -> Result<DirectionField, SceneError> {
    let boundary = loaded.scene.keyframes[..index]
        .iter()
        .enumerate()
        .rev()
        .find_map(|(i, k)| match k {
            Keyframe::Boundary(b)
                if b.group == o.group
                    && b.start < o.end
                    && o.end <= b.end + b.hold.duration() + 1e-6 =>
            {
                Some((i, b))
            }
            _ => None,
        });
    let Some((i, b)) = boundary else {
        return Err(SceneError::invalid(
            format!("{label}.to.align"),
            format!(
                "`\"normal\"` takes the normals of a boundary keyframe on group \"{}\" that \
                 steers or holds at this keyframe's end ({} s); none comes before it",
                o.group, o.end
            ),
        ));
    };
    let shape =
        shapes::build_unlocated(loaded, &format!("keyframes[{i}].boundary.shape"), &b.shape)?.shape;
    let (lo, hi) = shape.bounds();
    if shape.dimension() == 2 && lo.z == hi.z {
        return Ok(Arc::new(|_| Vec3::Z));
    }
    let h = 1e-3 * (hi - lo).length().max(1e-3);
    Ok(Arc::new(move |p: Vec3| {
        let d = |e: Vec3| shape.signed_distance(p + e) - shape.signed_distance(p - e);
        Vec3::new(d(Vec3::X * h), d(Vec3::Y * h), d(Vec3::Z * h)).normalize_or(Vec3::Z)
    }))
}
