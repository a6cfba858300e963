//! What a run records for renders to frame it by (manifest `target_bounds`,
//! `floor`): computed from the solver's input, so a shard and the whole run
//! record the same, and no frame has to be read back.

use wisp_core::colliders::ColliderShape;
use wisp_core::{SimSpec, Targets};
use wisp_export::manifest::Bounds;

/// Points drawn from a density keyframe's target region to bound it.
const REGION_SAMPLES: usize = 256;

/// The manifest's framing fields of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Framing {
    /// Box around every steering keyframe's destinations.
    pub target_bounds: Option<Bounds>,
    /// Height of the highest upward-facing plane collider.
    pub floor: Option<f32>,
}

impl Framing {
    /// The framing of `spec`: position and boundary keyframes contribute
    /// their destination points (or, returning home, the members' starting
    /// positions), density keyframes their target regions (sampled).
    pub fn of(spec: &SimSpec) -> Self {
        let mut boxes: Vec<Bounds> = Vec::new();
        for k in &spec.position_keyframes {
            let b = match &k.targets {
                Targets::Points { points, .. } => Bounds::of(points),
                Targets::Initial => {
                    let start: Vec<_> = k
                        .members
                        .iter()
                        .filter_map(|&m| spec.particles.position.get(m as usize).copied())
                        .collect();
                    Bounds::of(&start)
                }
            };
            boxes.extend(b);
        }
        for k in &spec.density_keyframes {
            for t in &k.targets {
                boxes.extend(Bounds::of(&t.region.sample(REGION_SAMPLES, spec.seed)));
            }
        }
        let floor = spec
            .colliders
            .iter()
            .filter_map(|c| match c.shape {
                ColliderShape::Plane { point, normal } if normal.normalize_or_zero().y > 0.99 => {
                    Some(point.y)
                }
                _ => None,
            })
            .reduce(f32::max);
        Self {
            target_bounds: boxes.into_iter().reduce(Bounds::union),
            floor,
        }
    }
}
