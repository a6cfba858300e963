//! How far and how fast the scene's fields can carry particles in the run,
//! against the largest single-precision number: a scene whose emission,
//! initial velocities, wind and accelerations (gravity 1e38, a velocity of
//! 3.4e38, turbulence 3e38) carry particles past it would end in infinite
//! positions; it is refused at the field that carries them farthest. When a
//! run overflows anyway, that same field is the one its error names.

use crate::error::SceneError;
use crate::types::{Force, Scene};
use wisp_core::Timing;

/// The typical magnitude of the turbulence field per unit of `amplitude`:
/// the curl's RMS (wisp-core's noise is scaled so).
const TURBULENCE_RMS: f64 = 1.72;

/// What one field contributes to the reach of the run.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Term {
    /// The field's JSON path.
    pub(crate) path: String,
    /// The field as said in a message: "an acceleration of 1e38 m/s²".
    pub(crate) what: String,
    /// Distance it carries particles over the run, m.
    pub(crate) metres: f64,
    /// Speed it gives them by the run's end, m/s.
    pub(crate) speed: f64,
}

/// `x` as the scene wrote it (an `f32`): `1e38`, not `9.999999680285692e37`.
fn num(x: f64) -> String {
    format!("{:e}", x as f32)
}

fn len(v: [f32; 3]) -> f64 {
    v.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>().sqrt()
}

/// The largest magnitude of any number inside `v` (an emission shape's
/// centre, size, corners), m.
fn extent(v: &serde_json::Value) -> f64 {
    match v {
        serde_json::Value::Number(n) => n.as_f64().unwrap_or(0.0).abs(),
        serde_json::Value::Array(a) => a.iter().map(extent).fold(0.0, f64::max),
        serde_json::Value::Object(m) => m.values().map(extent).fold(0.0, f64::max),
        _ => 0.0,
    }
}

/// A constant-magnitude acceleration `a` (m/s²) over `t` seconds.
fn accelerating(path: String, what: String, a: f64, t: f64) -> Term {
    Term {
        path,
        what,
        metres: 0.5 * a * t * t,
        speed: a * t,
    }
}

/// Every field's contribution over the run's `t` seconds.
fn terms(scene: &Scene, t: f64) -> Vec<Term> {
    let mut out = Vec::new();
    for (i, g) in scene.groups.iter().enumerate() {
        let emit = serde_json::to_value(&g.emit).unwrap_or_default();
        let p = format!("groups[{i}]");
        out.push(Term {
            path: format!("{p}.emit"),
            what: format!("an emission reaching {} m", num(extent(&emit))),
            metres: extent(&emit),
            speed: 0.0,
        });
        let v = len(g.velocity) + f64::from(g.velocity_jitter);
        out.push(Term {
            path: format!("{p}.velocity"),
            what: format!("a speed of {} m/s", num(v)),
            metres: v * t,
            speed: v,
        });
    }
    for (i, f) in scene.forces.iter().enumerate() {
        let p = format!("forces[{i}].{}", f.kind());
        let term = match f {
            Force::Gravity(g) => accelerating(
                format!("{p}.acceleration"),
                format!("an acceleration of {} m/s²", num(len(g.acceleration))),
                len(g.acceleration),
                t,
            ),
            Force::Buoyancy(b) => accelerating(
                format!("{p}.acceleration"),
                format!("an acceleration of {} m/s²", num(len(b.acceleration))),
                len(b.acceleration),
                t,
            ),
            Force::Turbulence(b) => accelerating(
                format!("{p}.amplitude"),
                format!("an amplitude of {} m/s²", num(f64::from(b.amplitude))),
                f64::from(b.amplitude).abs() * TURBULENCE_RMS,
                t,
            ),
            Force::Vortex(v) => accelerating(
                format!("{p}.strength"),
                format!("a strength of {} m/s²", num(f64::from(v.strength))),
                f64::from(v.strength).abs(),
                t,
            ),
            Force::Attractor(a) => accelerating(
                format!("{p}.strength"),
                format!("a strength of {} m/s²", num(f64::from(a.strength))),
                f64::from(a.strength).abs(),
                t,
            ),
            // Wind pulls velocities toward its own: at most its speed.
            Force::Wind(w) => Term {
                path: format!("{p}.velocity"),
                what: format!("a wind of {} m/s", num(len(w.velocity))),
                metres: len(w.velocity) * t,
                speed: len(w.velocity),
            },
            Force::Drag(_) | Force::AngularDrag(_) => continue,
        };
        out.push(term);
    }
    out
}

/// The run's length, s.
fn duration(timing: Timing) -> f64 {
    f64::from(timing.frames.saturating_sub(1)) / f64::from(timing.fps)
}

/// The field that carries particles farthest in the run, if any does at all.
pub(crate) fn farthest(scene: &Scene, timing: Timing) -> Option<Term> {
    terms(scene, duration(timing))
        .into_iter()
        .filter(|t| t.metres > 0.0 || t.speed > 0.0)
        .max_by(|a, b| a.metres.total_cmp(&b.metres))
}

/// Refuses a scene whose fields together carry particles (or their speed)
/// past the largest `f32`, at the field that carries them farthest.
pub(crate) fn check(scene: &Scene, timing: Timing) -> Result<(), SceneError> {
    let t = duration(timing);
    let all = terms(scene, t);
    let metres: f64 = all.iter().map(|x| x.metres).sum();
    let speed: f64 = all.iter().map(|x| x.speed).sum();
    let max = f64::from(f32::MAX);
    if metres <= max && speed <= max {
        return Ok(());
    }
    let Some(worst) = farthest(scene, timing) else {
        return Ok(());
    };
    Err(SceneError::invalid(
        worst.path,
        format!(
            "{} carries particles about {:.1e} m in the run's {t:.4} s (all fields together: \
             {metres:.1e} m, {speed:.1e} m/s), past the largest single-precision number \
             ({max:.1e}), so positions would become infinite; lower it or shorten the run",
            worst.what, worst.metres
        ),
    ))
}

/// The error of a run whose frame held a non-finite value (`detail`, the
/// writer's words): exit 2 at the field that carries particles farthest,
/// which is the likeliest cause; at the scene as a whole without one.
pub(crate) fn overflow_error(scene: &Scene, timing: Timing, detail: &str) -> SceneError {
    match farthest(scene, timing) {
        Some(worst) => SceneError::invalid(
            worst.path,
            format!(
                "the run overflowed single precision ({detail}); {} carries particles \
                 farthest (about {:.1e} m in the run): lower it",
                worst.what, worst.metres
            ),
        ),
        None => SceneError::invalid(
            "",
            format!("the run overflowed single precision ({detail})"),
        ),
    }
}
