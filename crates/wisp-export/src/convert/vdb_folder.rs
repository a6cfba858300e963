//! `wisp convert` of a folder of OpenVDB points files written by other tools
//! (Houdini and friends): the route for VDB points into Blender, which cannot
//! read them (docs/cache-format.md, "Converting a cache").
//!
//! Every `NAME<number>.vdb` in the folder is one frame, its number the digits
//! that end the file's stem (`points_0001.vdb`, `sim.1001.vdb`); the numbers
//! must run without gaps. Each file's first `PointDataGrid` gives `P` and,
//! when the first frame has them (then every frame must), `v`, `Cd` with
//! `Alpha`, `pscale` (the radius), `id`, `age` and `orient` (Houdini's
//! quaternion, x y z w: the cache's `orientation`); without `Cd` the points
//! are white.
//! OpenVDB stores points by voxel: they are put in id order when ids are
//! there. The run is one group, `points`, at the fps asked for (default 24).

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3, Vec4};
use sha2::{Digest, Sha256};

use super::ConvertError;
use crate::manifest::Group;
use crate::{Attributes, ExportError, FrameData, RunInfo};

/// Frames per second of a VDB folder unless told otherwise.
pub const DEFAULT_FPS: f32 = 24.0;

/// The frames of a VDB points folder, in frame order.
pub(super) struct VdbFolder {
    pub(super) frames: Vec<(u32, PathBuf)>,
    pub(super) attributes: Attributes,
    pub(super) run: RunInfo,
}

/// Whether `dir` is a folder of `.vdb` files (and not a wisp cache).
pub(super) fn is_vdb_folder(dir: &Path) -> bool {
    !dir.join("manifest.json").exists() && !vdb_files(dir).unwrap_or_default().is_empty()
}

fn vdb_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "vdb"))
        .collect();
    v.sort();
    Ok(v)
}

fn frame_number(path: &Path) -> Option<u32> {
    let stem = path.file_stem()?.to_str()?;
    let digits = stem.len() - stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    stem[stem.len() - digits..].parse().ok()
}

fn bad(path: &Path, message: impl Into<String>) -> ConvertError {
    ConvertError::Source(ExportError::malformed(path, message))
}

/// Lists `dir`'s frames and reads the first for the attributes and ids.
pub(super) fn open(dir: &Path, fps: f32) -> Result<VdbFolder, ConvertError> {
    let files = vdb_files(dir).map_err(|e| ConvertError::Source(ExportError::io(dir, e)))?;
    let mut frames = Vec::with_capacity(files.len());
    for f in files {
        let n =
            frame_number(&f).ok_or_else(|| bad(&f, "no frame number at the end of the name"))?;
        frames.push((n, f));
    }
    frames.sort();
    for w in frames.windows(2) {
        if w[1].0 != w[0].0 + 1 {
            return Err(bad(
                &w[1].1,
                format!(
                    "frame {} follows frame {}: frames must not repeat or skip",
                    w[1].0, w[0].0
                ),
            ));
        }
    }
    let first = read_points(&frames[0].1)?;
    let attributes = Attributes {
        velocity: first.velocity.is_some(),
        id: first.id.is_some(),
        radius: first.pscale.is_some(),
        age: first.age.is_some(),
        orientation: first.orient.is_some(),
    };
    // Ids bound the group; without ids, the largest frame does.
    let mut limit = 0u64;
    for (_, path) in &frames {
        let p = read_points(path)?;
        limit = limit.max(match &p.id {
            Some(ids) => ids.iter().map(|&i| i as u64 + 1).max().unwrap_or(0),
            None => p.len() as u64,
        });
    }
    let count = u32::try_from(limit).map_err(|_| bad(dir, "more than 2^32 points"))?;
    let mut hash = Sha256::new();
    for (_, p) in &frames {
        let size = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        hash.update(format!(
            "{} {size}\n",
            p.file_name().unwrap_or_default().to_string_lossy()
        ));
    }
    let name = dir
        .file_name()
        .map_or("vdb".into(), |n| n.to_string_lossy().into_owned());
    let run = RunInfo {
        scene: format!("{name}.vdb"),
        scene_hash: format!("sha256:{:x}", hash.finalize()),
        seed: 0,
        fps,
        substeps: 1,
        frame_start: frames[0].0,
        frame_end: frames[frames.len() - 1].0,
        groups: vec![Group {
            name: "points".into(),
            first: 0,
            count,
        }],
        wisp_version: env!("CARGO_PKG_VERSION").into(),
        target_bounds: None,
        floor: None,
    };
    Ok(VdbFolder {
        frames,
        attributes,
        run,
    })
}

fn read_points(path: &Path) -> Result<wisp_vdb_sys::Points, ConvertError> {
    let p = wisp_vdb_sys::read_points(path, None).map_err(|e| bad(path, e.to_string()))?;
    if let Some(ids) = &p.id {
        if ids.iter().any(|&i| i < 0) {
            return Err(bad(path, "id: negative ids"));
        }
    }
    Ok(p)
}

/// Frame `number` from `path`, in id order, holding what `a` lists.
pub(super) fn read_frame(
    path: &Path,
    number: u32,
    fps: f32,
    a: Attributes,
) -> Result<FrameData, ConvertError> {
    let p = read_points(path)?;
    let n = p.len();
    let has = [
        p.velocity.is_some(),
        p.id.is_some(),
        p.pscale.is_some(),
        p.age.is_some(),
        p.orient.is_some(),
    ];
    if has != [a.velocity, a.id, a.radius, a.age, a.orientation] {
        return Err(bad(
            path,
            "carries other attributes (v, id, pscale, age, orient) than the first frame",
        ));
    }
    let mut order: Vec<usize> = (0..n).collect();
    if let Some(ids) = &p.id {
        order.sort_by_key(|&i| ids[i]);
    }
    let v3 = |v: &[[f32; 3]]| order.iter().map(|&i| Vec3::from(v[i])).collect::<Vec<_>>();
    let f1 = |v: &[f32]| order.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let colors = order
        .iter()
        .map(|&i| {
            let rgb = p.color.as_ref().map_or(Vec3::ONE, |c| Vec3::from(c[i]));
            rgb.extend(p.alpha.as_ref().map_or(1.0, |a| a[i]))
        })
        .collect::<Vec<Vec4>>();
    Ok(FrameData {
        number: Some(number),
        time: Some((number as f32 - 1.0) / fps),
        positions: v3(&p.position),
        colors,
        velocities: p.velocity.as_deref().map(v3),
        ids: p
            .id
            .as_ref()
            .map(|ids| order.iter().map(|&i| ids[i] as u32).collect()),
        radii: p.pscale.as_deref().map(f1),
        ages: p.age.as_deref().map(f1),
        orientations: p
            .orient
            .as_ref()
            .map(|q| order.iter().map(|&i| Quat::from_array(q[i])).collect()),
    })
}

#[cfg(test)]
mod tests {
    use super::frame_number;
    use std::path::Path;

    #[test]
    fn frame_numbers_end_the_name() {
        assert_eq!(frame_number(Path::new("a/points_0012.vdb")), Some(12));
        assert_eq!(frame_number(Path::new("sim.1001.vdb")), Some(1001));
        assert_eq!(frame_number(Path::new("points.vdb")), None);
    }
}
