//! Helpers shared by the fuzz targets: after a loader accepts bytes, what it
//! built is exercised the way a run would use it, with invariant checks.

use std::path::PathBuf;
use wisp_shapes::{Fill, MeshShape, Sampling, Shape, TriMesh, Vec3};

/// Build both fills of an accepted mesh and query them: every sample must be
/// finite and inside its shape, distances must not be NaN.
pub fn exercise_mesh(mesh: &TriMesh) {
    for fill in [Fill::Surface, Fill::Volume] {
        if let Ok(shape) = MeshShape::new(mesh, fill) {
            exercise_shape(&shape);
        }
    }
}

/// Sample a shape and query it at its samples and around its bounds.
pub fn exercise_shape(shape: &dyn Shape) {
    let (lo, hi) = shape.bounds();
    assert!(lo.is_finite() && hi.is_finite(), "bounds {lo} {hi}");
    let m = shape.measure();
    assert!(m.is_finite() && m >= 0.0, "measure {m}");
    for p in shape.sample(16, 7, Sampling::Uniform) {
        assert!(p.is_finite(), "sample {p}");
        assert!(shape.contains(p), "sample {p} not inside");
    }
    for p in [lo, hi, (lo + hi) * 0.5, hi + Vec3::ONE] {
        let d = shape.signed_distance(p);
        assert!(!d.is_nan(), "signed distance NaN at {p}");
    }
}

/// A file under /dev/shm (or the temp folder) unique to this process, for the
/// readers that take a path: the fuzz input is written there first.
pub fn scratch(ext: &str) -> PathBuf {
    let base = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    base.join(format!("wisp-fuzz-{}/input.{ext}", std::process::id()))
}

/// Write `data` to [`scratch`]`(ext)` and return the path.
pub fn write_scratch(ext: &str, data: &[u8]) -> PathBuf {
    let path = scratch(ext);
    if let Some(dir) = path.parent() {
        let _ = std::fs::create_dir_all(dir);
    }
    std::fs::write(&path, data).expect("write the fuzz input to a scratch file");
    path
}
