//! Emission over time and lifetimes end to end: every frame holds the births
//! minus the deaths the scene's laws give (exactly for fixed lifetimes,
//! within a few per cent for random ones), ids are unique and never come
//! back, ages step by a frame, and the manifest's births and deaths add up.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{ok, run_args};
use std::collections::BTreeSet;
use std::path::Path;

const FPS: f64 = 24.0;
const SUBSTEPS: f64 = 2.0;

/// A stream of `rate` per second over [0, 1.5) s living `lifetime`.
fn scene(dir: &Path, rate: u32, lifetime: &str) -> std::path::PathBuf {
    let text = format!(
        r#"{{ "wisp": 1, "fps": 24, "substeps": 2, "frames": 73, "seed": 5,
  "groups": [ {{ "name": "s", "emit": {{ "sphere": {{ "center": [0, 0, 0], "radius": 0.1 }} }},
    "velocity": [0, 1, 0], "velocity_jitter": 0.2,
    "emission": {{ "rate": {rate}, "start": 0, "end": 1.5 }}, "lifetime": {lifetime} }} ],
  "forces": [ {{ "gravity": {{ "acceleration": [0, -1, 0] }} }} ],
  "output": {{ "formats": ["glb"], "attributes": ["id", "age"] }} }}"#
    );
    let path = dir.join("stream.json");
    std::fs::write(&path, text).unwrap();
    path
}

/// The step nearest to `t` (the solver's rounding of every time).
fn step(t: f64) -> u64 {
    (t * FPS * SUBSTEPS).round() as u64
}

struct Frame {
    ids: Vec<u32>,
    ages: Vec<f32>,
}

fn frames(out: &Path) -> Vec<Frame> {
    (1..=73)
        .map(|f| {
            let g = wisp_export::read_glb_frame(&out.join(format!("frame_{f:04}.glb"))).unwrap();
            Frame {
                ids: g.ids.unwrap_or_default(),
                ages: g.ages.unwrap_or_default(),
            }
        })
        .collect()
}

fn manifest(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap()
}

/// Ids unique and ascending in every frame, never back once gone, ages up
/// by 1/fps from one frame to the next; manifest counts, births and deaths
/// equal the frames'.
fn check_frames(frames: &[Frame], m: &serde_json::Value) {
    let mut gone = BTreeSet::<u32>::new();
    for (f, fr) in frames.iter().enumerate() {
        assert!(fr.ids.windows(2).all(|w| w[0] < w[1]), "frame {}", f + 1);
        assert!(
            fr.ids.iter().all(|i| !gone.contains(i)),
            "an id came back in frame {}",
            f + 1
        );
        let e = &m["frames"][f];
        assert_eq!(e["count"], fr.ids.len(), "frame {}", f + 1);
        if f > 0 {
            let prev = &frames[f - 1];
            let before: BTreeSet<u32> = prev.ids.iter().copied().collect();
            let now: BTreeSet<u32> = fr.ids.iter().copied().collect();
            assert_eq!(
                e["births"],
                now.difference(&before).count(),
                "frame {}",
                f + 1
            );
            assert_eq!(
                e["deaths"],
                before.difference(&now).count(),
                "frame {}",
                f + 1
            );
            gone.extend(before.difference(&now));
            for (id, age) in fr.ids.iter().zip(&fr.ages) {
                if let Ok(j) = prev.ids.binary_search(id) {
                    let d = (age - prev.ages[j]) as f64;
                    assert!(
                        (d - 1.0 / FPS).abs() < 1e-4,
                        "id {id} aged {d} in frame {}",
                        f + 1
                    );
                }
            }
        } else {
            assert_eq!(e["births"], fr.ids.len());
        }
    }
}

#[test]
fn fixed_lifetimes_give_exactly_the_births_minus_the_deaths() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scene(tmp.path(), 400, "0.5");
    let out = tmp.path().join("out");
    ok(&run_args(&scene, &out, &["-q"]));
    let frames = frames(&out);
    check_frames(&frames, &manifest(&out));
    // Particle k is born at k/400 s and dies 0.5 s later, on the step grid.
    for (f, fr) in frames.iter().enumerate() {
        let s = f as u64 * SUBSTEPS as u64;
        let want = (0..600u64)
            .filter(|&k| {
                let b = k as f64 / 400.0;
                step(b) <= s && s < step(b + 0.5)
            })
            .count();
        assert_eq!(fr.ids.len(), want, "frame {}", f + 1);
    }
    // The stream's plateau: 400/s living 0.5 s.
    assert!(
        (195..=205).contains(&frames[24].ids.len()),
        "{}",
        frames[24].ids.len()
    );
    assert!(frames[72].ids.is_empty(), "all dead by 2.5 s");
}

#[test]
fn random_lifetimes_follow_the_law_within_a_few_per_cent() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scene(tmp.path(), 2000, r#"{ "mean": 0.6, "jitter": 0.3 }"#);
    let out = tmp.path().join("out");
    ok(&run_args(&scene, &out, &["-q"]));
    let frames = frames(&out);
    check_frames(&frames, &manifest(&out));
    // Expected alive at step s: each of the 3000 births b (on the step grid)
    // survives while its death rounds past s, i.e. with probability
    // P(life ≥ (s + ½)·dt − b), life uniform in [0.3, 0.9].
    let survive = |x: f64| ((0.9 - x) / 0.6).clamp(0.0, 1.0);
    let dt = 1.0 / (FPS * SUBSTEPS);
    for f in [6usize, 12, 24, 36, 42, 48] {
        let s = f as u64 * SUBSTEPS as u64;
        let want: f64 = (0..3000u64)
            .map(|k| k as f64 / 2000.0)
            .filter(|&b| step(b) <= s)
            .map(|b| survive((s as f64 + 0.5) * dt - b))
            .sum();
        let got = frames[f].ids.len() as f64;
        assert!(
            (got - want).abs() <= 0.03 * want + 3.0,
            "frame {}: {got} alive, law {want:.1}",
            f + 1
        );
    }
}
