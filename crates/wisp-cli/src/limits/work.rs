//! The work a run takes, counted before anything is built: every
//! particle's steps plus plausibility's candidate steps (each member of a
//! keyframe with plausibility simulates `attempts` candidates through the
//! keyframe's steps). A scene past [`WORK_LIMIT`] is refused naming the field
//! that makes it so, unless `--force`.

use crate::error::CliError;
use wisp_scene::{ErrorKind, LoadedScene, SceneError};

/// Particle-steps a run may take without `--force`: 1e13, hours of the
/// solver's 1e8–7e8 particle-steps a second on a 2-core machine, and
/// hundreds of times the largest sample scenes.
pub(crate) const WORK_LIMIT: u64 = 10_000_000_000_000;

/// The largest part of a run's work and the field that sets it.
struct Part {
    steps: u64,
    field: String,
    how: String,
}

/// Steps of the whole run: every frame's substeps.
fn run_steps(loaded: &LoadedScene) -> u64 {
    let s = &loaded.scene;
    u64::from(s.frames).saturating_mul(u64::from(s.substeps))
}

/// The parts of the work: the particles' own steps, then each keyframe's
/// plausibility candidates.
fn parts(loaded: &LoadedScene, by_group: &[(&str, u64)]) -> Vec<Part> {
    let scene = &loaded.scene;
    let particles: u64 = by_group.iter().map(|g| g.1).fold(0, u64::saturating_add);
    let steps = run_steps(loaded);
    let mut parts = vec![Part {
        steps: particles.saturating_mul(steps),
        field: "frames".into(),
        how: format!(
            "{particles} particles × {} frames × {} substeps",
            scene.frames, scene.substeps
        ),
    }];
    let per_second = f64::from(scene.fps) * f64::from(scene.substeps);
    for (i, k) in scene.keyframes.iter().enumerate() {
        let c = k.common();
        let (Some(pl), Some(g)) = (c.plausibility, by_group.iter().find(|g| g.0 == c.group)) else {
            continue;
        };
        // Saturating casts: a window past the run is clamped to the run.
        let window = ((f64::from(c.end) - f64::from(c.start)) * per_second).ceil();
        let window = (window.max(1.0) as u64).min(steps.max(1));
        parts.push(Part {
            steps: g
                .1
                .saturating_mul(window)
                .saturating_mul(u64::from(pl.attempts)),
            field: format!("keyframes[{i}].{}.plausibility.attempts", k.kind()),
            how: format!(
                "{} members × {window} steps × {} candidates",
                g.1, pl.attempts
            ),
        });
    }
    parts
}

/// Refuse (exit 2, located at the field of the largest part) a scene whose
/// work passes [`WORK_LIMIT`].
pub(super) fn check(loaded: &LoadedScene, by_group: &[(&str, u64)]) -> Result<(), CliError> {
    let parts = parts(loaded, by_group);
    let total = parts.iter().map(|p| p.steps).fold(0, u64::saturating_add);
    if total <= WORK_LIMIT {
        return Ok(());
    }
    let Some(big) = parts.iter().max_by_key(|p| p.steps) else {
        return Ok(());
    };
    let message = format!(
        "the run would take about {:.1e} particle-steps ({}; {:.1e} in all), more than the \
         {:.0e} wisp takes without --force; lower it, or pass --force to run anyway",
        big.steps as f64, big.how, total as f64, WORK_LIMIT as f64
    );
    Err(loaded
        .locate(SceneError::at(
            big.field.clone(),
            ErrorKind::Invalid,
            message,
        ))
        .into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn loaded(attempts: u32, count: u64) -> LoadedScene {
        let text = format!(
            r#"{{ "wisp": 1, "frames": 101, "substeps": 4, "groups": [ {{ "name": "a",
                 "count": {count}, "emit": {{ "sphere": {{ "radius": 1 }} }} }} ],
                 "keyframes": [ {{ "position": {{ "group": "a", "start": 0, "end": 1,
                 "target": "initial", "randomness": 0.5,
                 "plausibility": {{ "attempts": {attempts} }} }} }} ] }}"#
        );
        LoadedScene::from_bytes(text.into_bytes(), Path::new("t.json")).expect("scene")
    }

    #[test]
    fn candidates_count_over_the_keyframe_window() {
        let s = loaded(100, 20_000);
        let p = parts(&s, &[("a", 20_000)]);
        assert_eq!(p[0].steps, 20_000 * 101 * 4);
        // One second at 24 fps × 4 substeps.
        assert_eq!(p[1].steps, 20_000 * 96 * 100);
        assert!(check(&s, &[("a", 20_000)]).is_ok());
    }

    #[test]
    fn too_many_candidates_name_the_attempts() {
        let s = loaded(1000, 200_000_000);
        let e = check(&s, &[("a", 200_000_000)]).unwrap_err().to_string();
        assert!(
            e.starts_with("t.json: keyframes[0].position.plausibility.attempts (line"),
            "{e}"
        );
        assert!(
            e.contains("200000000 members × 96 steps × 1000 candidates"),
            "{e}"
        );
    }
}
