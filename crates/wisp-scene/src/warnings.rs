//! Warnings: combinations a scene may hold that are valid but do nothing
//! useful. One line each, naming the file and the field; the CLI prints
//! them on stderr and carries on (they are never errors).

use crate::types::{AvoidColliders, Keyframe, Refine};
use crate::LoadedScene;
use wisp_core::KeyframeStats;

/// What the scene itself shows, before running: plausibility that can only
/// draw one path, `confine` without a morph, a stagger that cannot route
/// around the scene's colliders.
pub fn warnings(loaded: &LoadedScene) -> Vec<String> {
    let file = loaded.file.display();
    let mut out = Vec::new();
    for (i, k) in loaded.scene.keyframes.iter().enumerate() {
        let at = format!("keyframes[{i}].{}", k.kind());
        let c = k.common();
        if c.plausibility.is_some() && c.randomness == 0.0 {
            out.push(format!(
                "{file}: {at}.plausibility: with randomness 0 every candidate path is the \
                 same, so plausibility testing only costs time (set randomness above 0)"
            ));
        }
        if let Keyframe::Boundary(b) = k {
            if b.confine.is_some() && b.morph_from.is_none() {
                out.push(format!(
                    "{file}: {at}.confine: has no effect without morph_from"
                ));
            }
        }
        let (stagger, avoid) = match k {
            Keyframe::Position(p) => (p.stagger.is_some(), p.avoid_colliders),
            Keyframe::Boundary(b) => (b.stagger.is_some(), b.avoid_colliders),
            _ => (false, None),
        };
        let avoids = !matches!(avoid, Some(AvoidColliders::Off));
        if stagger && avoids && !loaded.scene.colliders.is_empty() {
            out.push(format!(
                "{file}: {at}.stagger: staggered paths are not routed around colliders yet \
                 (avoid_colliders has no effect on this keyframe)"
            ));
        }
    }
    out
}

/// What building the scene's shapes showed (call after [`crate::build`] or
/// [`crate::build_shape`]): volume-filled open meshes whose winding number
/// is ambiguous over more than a tenth of what they fill, naming the scene,
/// the field and the mesh file.
pub fn build_warnings(loaded: &LoadedScene) -> Vec<String> {
    loaded
        .notes
        .lock()
        .map(|n| n.clone())
        .unwrap_or_else(|e| e.into_inner().clone())
}

/// What a finished run shows: density keyframes with `refine: "none"` that
/// had to put over half their members on their destinations on the last
/// step. `stats` are the run's keyframe figures, labelled as the scene
/// builder labels them (`keyframes[i].kind`).
pub fn run_warnings(loaded: &LoadedScene, stats: &[KeyframeStats]) -> Vec<String> {
    let file = loaded.file.display();
    let mut out = Vec::new();
    for (i, k) in loaded.scene.keyframes.iter().enumerate() {
        let Keyframe::Density(d) = k else { continue };
        if !matches!(d.refine, Refine::None) {
            continue;
        }
        let at = format!("keyframes[{i}].{}", k.kind());
        let Some(s) = stats.iter().find(|s| s.label == at) else {
            continue;
        };
        let corrections = s.density.as_ref().map_or(0, |d| d.corrections);
        if s.finished && corrections * 2 > s.members {
            out.push(format!(
                "{file}: {at}.refine: \"none\" put {corrections} of {} members on their \
                 destination on the last step (one centre-of-mass path cannot land them); \
                 a tree refine lands each by its own path",
                s.members
            ));
        }
    }
    out
}
