//! `--fraction F`: a smaller scene for a quicker look, made from the loaded
//! scene before it is built, so that every count stays consistent: each
//! group's `count` scaled by F rounding up (at least 1), each keyframe's
//! `select.count` likewise (at most its group's new count), each density
//! target's `count` rounding down (at least 1: the targets' sum stays within
//! the scaled source). The same scene and F give the same particles every
//! time. A group emitted from an image (one particle per pixel) keeps its
//! count.

use std::collections::BTreeMap;

use wisp_scene::types::{Keyframe, Scene, Select};

/// `--fraction`: a number in (0, 1].
pub fn parse(s: &str) -> Result<f64, String> {
    let f: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("\"{s}\" is not a number"))?;
    if f > 0.0 && f <= 1.0 {
        Ok(f)
    } else {
        Err(format!("{s} is not in (0, 1]"))
    }
}

/// `n` scaled by `f`, rounded up, at least 1.
fn up(n: u64, f: f64) -> u64 {
    ((n as f64 * f).ceil() as u64).clamp(1, n.max(1))
}

/// `n` scaled by `f`, rounded down, at least 1.
fn down(n: u64, f: f64) -> u64 {
    ((n as f64 * f).floor() as u64).clamp(1, n.max(1))
}

/// Scales `scene`'s counts by `f` (see the module's doc); 1 changes nothing.
pub fn apply(scene: &mut Scene, f: f64) {
    if f >= 1.0 {
        return;
    }
    let mut counts = BTreeMap::new();
    for g in &mut scene.groups {
        if let Some(n) = &mut g.count {
            *n = up(*n, f);
            counts.insert(g.name.clone(), *n);
        }
    }
    for k in &mut scene.keyframes {
        let group_count = counts.get(k.common().group).copied();
        if let Some(Select::Count(c)) = select(k) {
            *c = up(*c, f).min(group_count.unwrap_or(u64::MAX));
        }
        if let Keyframe::Density(d) = k {
            for t in &mut d.targets {
                t.count = down(t.count, f);
            }
        }
    }
}

/// The keyframe's `select`, whatever its kind.
fn select(k: &mut Keyframe) -> &mut Option<Select> {
    match k {
        Keyframe::Position(k) => &mut k.select,
        Keyframe::Boundary(k) => &mut k.select,
        Keyframe::Density(k) => &mut k.select,
        Keyframe::Color(k) => &mut k.select,
        Keyframe::Alpha(k) => &mut k.select,
        Keyframe::Radius(k) => &mut k.select,
        Keyframe::Velocity(k) => &mut k.select,
        Keyframe::Orientation(k) => &mut k.select,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractions_are_in_zero_to_one() {
        assert_eq!(parse("0.25"), Ok(0.25));
        assert_eq!(parse("1"), Ok(1.0));
        for bad in ["0", "-0.5", "1.5", "nan", "x", "inf", ""] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn counts_scale_consistently() {
        let text = r#"{"wisp": 1, "frames": 10,
          "groups": [{"name": "a", "count": 1001, "emit": {"sphere": {"center": [0, 0, 0], "radius": 1}}}],
          "keyframes": [
            {"position": {"group": "a", "start": 0, "end": 0.2, "target": "initial", "select": {"count": 1001}}},
            {"density": {"group": "a", "start": 0.2, "end": 0.3,
              "source": {"sphere": {"center": [0, 0, 0], "radius": 2}},
              "targets": [{"region": {"sphere": {"center": [0, 0, 0], "radius": 1}}, "count": 10},
                          {"region": {"sphere": {"center": [0, 0, 0], "radius": 1}}, "count": 3}]}}]}"#;
        let mut scene = wisp_scene::parse(text, std::path::Path::new("s.json")).unwrap();
        apply(&mut scene, 0.25);
        assert_eq!(scene.groups[0].count, Some(251));
        let Keyframe::Position(p) = &scene.keyframes[0] else {
            panic!("position")
        };
        assert_eq!(p.select, Some(Select::Count(251)));
        let Keyframe::Density(d) = &scene.keyframes[1] else {
            panic!("density")
        };
        let counts: Vec<u64> = d.targets.iter().map(|t| t.count).collect();
        assert_eq!(counts, [2, 1]);
    }
}
