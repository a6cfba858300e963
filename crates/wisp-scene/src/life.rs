//! Births and deaths of a scene's particles: groups' `emission` and
//! `lifetime` as the solver's [`Lifespans`], and the checks that need them
//! before any simulation (a keyframe's `select` against the particles alive
//! at its start, formats that need a fixed count).
//!
//! Both laws are pure functions of the seed, the group's index and the
//! particle's index `k` in its group: the k-th of `count` is born at
//! `start + (end − start)·k/count` (evenly over [start, end); with a rate r,
//! one every 1/r seconds), and lives `lifetime`, or `mean + jitter·(2u − 1)`
//! with `u` from `Stream(seed, k, 0, Lifetime·group)`. So validation knows
//! every group's population at every time without simulating, and a shard
//! knows the births of the indices it owns.

use crate::error::SceneError;
use crate::types::{Emission, Format, Group, Lifetime, Scene, Select};
use wisp_core::rng::{self, Purpose, Stream};
use wisp_core::{LifeSteps, Lifespans, Timing};

/// Whether any group is born over time or dies.
pub(crate) fn used(scene: &Scene) -> bool {
    scene
        .groups
        .iter()
        .any(|g| g.emission.is_some() || g.lifetime.is_some())
}

/// A group's count: `count`, or the emission's `round(rate·(end − start))`.
pub(crate) fn group_count(g: &Group) -> Option<u64> {
    g.count.or_else(|| g.emission.as_ref().and_then(rate_count))
}

/// The particles an emission's `rate` makes, `round(rate·(end − start))`.
pub(crate) fn rate_count(e: &Emission) -> Option<u64> {
    let rate = e.rate?;
    Some(
        (rate as f64 * (e.end as f64 - e.start as f64))
            .round()
            .max(0.0) as u64,
    )
}

/// Birth time of the `k`-th of a group's `count` particles.
fn birth(g: &Group, k: u64, count: u64) -> f32 {
    match g.emission {
        None => 0.0,
        Some(e) => {
            let f = k as f64 / count.max(1) as f64;
            (e.start as f64 + (e.end as f64 - e.start as f64) * f) as f32
        }
    }
}

/// Lifetime of the `k`-th particle of group `gi` (infinite without one).
fn lifetime(seed: u64, gi: usize, g: &Group, k: u64) -> f32 {
    match g.lifetime {
        None => f32::INFINITY,
        Some(Lifetime::Seconds(s)) => s,
        Some(Lifetime::Random(r)) if r.jitter == 0.0 => r.mean,
        Some(Lifetime::Random(r)) => {
            let mut s = Stream::new(seed, k, 0, rng::key(Purpose::Lifetime, gi as u32));
            r.mean + r.jitter * (2.0 * s.uniform() - 1.0)
        }
    }
}

/// Birth and death times of group `gi`'s `count` particles, in index order.
fn group_lifespans(seed: u64, gi: usize, g: &Group, count: u64, out: &mut Lifespans) {
    for k in 0..count {
        let b = birth(g, k, count);
        out.birth.push(b);
        out.death.push(b + lifetime(seed, gi, g, k));
    }
}

/// Every particle's lifespan, for groups of `counts` particles (the counts
/// emission made), or `None` when no group is born over time or dies.
pub(crate) fn lifespans(scene: &Scene, counts: &[u64]) -> Option<Lifespans> {
    if !used(scene) {
        return None;
    }
    let mut out = Lifespans::default();
    for (gi, (g, &n)) in scene.groups.iter().zip(counts).enumerate() {
        group_lifespans(scene.seed, gi, g, n, &mut out);
    }
    Some(out)
}

/// Which of a group's particles (indices into the group) are alive at `step`.
pub(crate) fn alive_in_group(steps: &LifeSteps, first: u32, count: u32, step: u64) -> Vec<u32> {
    (first..first + count)
        .filter(|&i| steps.alive(i as usize, step))
        .collect()
}

/// The checks that need births and deaths: every keyframe on a group that
/// is born over time or dies selects no more particles than are alive at
/// its start and finds at least one, and no fixed-count format is asked of
/// a changing population. Groups whose count is known only from an image
/// are checked when the scene is built.
pub(crate) fn check(scene: &Scene, timing: Timing) -> Result<(), SceneError> {
    if !used(scene) {
        return Ok(());
    }
    if scene.output.formats.contains(&Format::Pc2) {
        let gi = (scene.groups.iter())
            .position(|g| g.emission.is_some() || g.lifetime.is_some())
            .unwrap_or(0);
        let field = if scene.groups[gi].emission.is_some() {
            "emission"
        } else {
            "lifetime"
        };
        return Err(SceneError::invalid(
            "output.formats",
            format!(
                "pc2 needs the same particles in every frame, but groups[{gi}].{field} makes \
                 the count change over time (use glb, ply, usd or vdb)"
            ),
        ));
    }
    // Each group's lifespans once, however many keyframes act on it.
    let mut by_group: std::collections::BTreeMap<usize, (u64, LifeSteps)> = Default::default();
    for (i, kf) in scene.keyframes.iter().enumerate() {
        let c = kf.common();
        let Some(gi) = scene.groups.iter().position(|g| g.name == c.group) else {
            continue;
        };
        let g = &scene.groups[gi];
        let Some(count) = group_count(g) else {
            continue;
        };
        if g.emission.is_none() && g.lifetime.is_none() {
            continue;
        }
        let (count, steps) = by_group.entry(gi).or_insert_with(|| {
            let mut l = Lifespans::default();
            group_lifespans(scene.seed, gi, g, count, &mut l);
            (count, l.steps(timing))
        });
        let (count, steps) = (*count, &*steps);
        let start = timing.step_at(c.start);
        let alive = alive_in_group(steps, 0, count as u32, start).len() as u64;
        let path = format!("keyframes[{i}].{}", kf.kind());
        check_alive(&path, c.group, c.select, alive, c.start)?;
    }
    Ok(())
}

/// A keyframe's members against the `alive` particles of its group at its
/// `start` (seconds).
pub(crate) fn check_alive(
    path: &str,
    group: &str,
    select: Option<Select>,
    alive: u64,
    start: f32,
) -> Result<(), SceneError> {
    if alive == 0 {
        return Err(SceneError::invalid(
            format!("{path}.start"),
            format!(
                "no particle of group \"{group}\" is alive at the keyframe's start ({start} s)"
            ),
        ));
    }
    if let Some(Select::Count(n)) = select {
        if n > alive {
            return Err(SceneError::invalid(
                format!("{path}.select.count"),
                format!(
                    "selects {n} particles but only {alive} of group \"{group}\" are alive at \
                     the keyframe's start ({start} s)"
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::{Emission, RandomLifetime};

    fn group(json: &str) -> Group {
        serde_json::from_str(json).unwrap()
    }

    /// Random lifetimes are uniform over [mean − jitter, mean + jitter]:
    /// mean and spread of 100 000 draws, and every tenth of the range holds
    /// a tenth of them.
    #[test]
    fn random_lifetimes_are_uniform_over_their_range() {
        let g = group(
            r#"{ "name": "a", "count": 1, "emit": { "sphere": { "radius": 1 } }, "lifetime": { "mean": 0.6, "jitter": 0.3 } }"#,
        );
        let n = 100_000u64;
        let draws: Vec<f32> = (0..n).map(|k| lifetime(7, 0, &g, k)).collect();
        let mean = draws.iter().map(|&x| x as f64).sum::<f64>() / n as f64;
        assert!((mean - 0.6).abs() < 0.003, "mean {mean}");
        let mut bins = [0u64; 10];
        for &x in &draws {
            assert!((0.3..=0.9).contains(&x), "{x}");
            bins[(((x - 0.3) / 0.06) as usize).min(9)] += 1;
        }
        for b in bins {
            assert!((b as f64 - 10_000.0).abs() < 500.0, "{bins:?}");
        }
        // Halves of the index range agree (no drift with the index).
        let half = |r: std::ops::Range<usize>| {
            draws[r.clone()].iter().map(|&x| x as f64).sum::<f64>() / r.len() as f64
        };
        assert!((half(0..50_000) - half(50_000..100_000)).abs() < 0.004);
    }

    /// Births spread evenly over [start, end): with a rate, one every 1/rate.
    #[test]
    fn births_are_even_over_the_emission_window() {
        let g = Group {
            emission: Some(Emission {
                rate: Some(10.0),
                start: 1.0,
                end: 2.0,
            }),
            lifetime: Some(Lifetime::Random(RandomLifetime {
                mean: 1.0,
                jitter: 0.0,
            })),
            ..group(r#"{ "name": "a", "emit": { "sphere": { "radius": 1 } } }"#)
        };
        assert_eq!(group_count(&g), Some(10));
        let mut l = Lifespans::default();
        group_lifespans(1, 0, &g, 10, &mut l);
        for (k, (&b, &d)) in l.birth.iter().zip(&l.death).enumerate() {
            assert!((b - (1.0 + k as f32 / 10.0)).abs() < 1e-6);
            assert!((d - b - 1.0).abs() < 1e-6);
        }
    }
}
