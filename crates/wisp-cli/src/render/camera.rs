//! The one camera of a `wisp render` call, chosen from the cache's manifest
//! and the flags alone: never from the frames being rendered, so a frame
//! looks the same whether it is rendered alone or in a range.

use wisp_core::Vec3;
use wisp_export::manifest::Bounds;
use wisp_export::pov::Camera;
use wisp_export::Manifest;

use super::RenderArgs;
use crate::error::CliError;

/// What `--camera` frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraChoice {
    /// The keyframes' destinations (manifest `target_bounds`), else `All`.
    Targets,
    /// Every frame (manifest `bounds`).
    All,
    /// One frame's particles.
    Frame(u32),
}

/// `--camera targets|all|frame:N`.
pub fn parse_camera(s: &str) -> Result<CameraChoice, String> {
    match s {
        "targets" => Ok(CameraChoice::Targets),
        "all" => Ok(CameraChoice::All),
        _ => s
            .strip_prefix("frame:")
            .and_then(|n| n.parse().ok())
            .map(CameraChoice::Frame)
            .ok_or_else(|| format!("expected targets, all or frame:N, got {s:?}")),
    }
}

/// The camera, and the box it frames (which places lights and sizes smoke).
#[derive(Debug, Clone, Copy)]
pub struct View {
    /// The camera.
    pub camera: Camera,
    /// The framed box, wisp space.
    pub framed: (Vec3, Vec3),
}

/// The camera of this call: `--eye`/`--look-at`/`--fov` when given, else
/// framing what `--camera` names.
pub fn choose(opts: &RenderArgs, manifest: &Manifest) -> Result<View, CliError> {
    let dir = opts.dir.display();
    let unit = Bounds {
        min: [-1.0; 3],
        max: [1.0; 3],
    };
    let all = manifest.bounds.unwrap_or(unit);
    let framed = match opts.camera {
        CameraChoice::Targets => manifest.target_bounds.unwrap_or(all),
        CameraChoice::All => all,
        CameraChoice::Frame(n) => manifest
            .frames
            .iter()
            .find(|f| f.frame == n)
            .ok_or_else(|| {
                CliError::user(format!(
                    "--camera frame:{n}: the cache {dir} holds frames {}..{}",
                    manifest.frame_start, manifest.frame_end
                ))
            })?
            .bounds
            .unwrap_or(all),
    };
    let framed = (Vec3::from(framed.min), Vec3::from(framed.max));
    let aspect = f64::from(opts.size.0) / f64::from(opts.size.1);
    let camera = match (opts.eye, opts.look_at) {
        (Some(eye), Some(at)) => Camera {
            eye: eye.into(),
            look_at: at.into(),
            fov_degrees: opts.fov,
        },
        _ => Camera::framing(framed.0, framed.1, opts.fov, aspect),
    };
    camera
        .check()
        .map_err(|e| CliError::user(format!("--eye/--look-at/--fov: {e}")))?;
    Ok(View { camera, framed })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_choices_parse() {
        assert_eq!(parse_camera("targets"), Ok(CameraChoice::Targets));
        assert_eq!(parse_camera("all"), Ok(CameraChoice::All));
        assert_eq!(parse_camera("frame:12"), Ok(CameraChoice::Frame(12)));
        for bad in ["frame:", "frame:x", "front", ""] {
            assert!(parse_camera(bad)
                .unwrap_err()
                .contains("targets, all or frame:N"));
        }
    }
}
