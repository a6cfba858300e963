//! Up-front resource limits for `wisp run`: a run whose particle state would
//! not fit in memory, or whose cache would not fit on the output's file
//! system, is refused before any particle is emitted or any file written,
//! with the estimate and the limit (`--force` runs it anyway).
//!
//! The estimate comes from the scene alone (group counts, or for image
//! emitters without a count the image's pixel count read from its header;
//! frames; formats and attributes) and errs on the high side. Limits: memory
//! is `MemAvailable` of `/proc/meminfo`, or the cgroup's remaining allowance
//! when that is lower; disk is the space available to unprivileged users on
//! the file system of the output folder's nearest existing ancestor.

use crate::error::CliError;
use std::path::Path;
use wisp_scene::types::{Attribute, Group, Keyframe, Shape};
use wisp_scene::{LoadedScene, OutputSettings};

mod work;

/// Solver state per particle (as wisp-scene's count limit assumes), plus the
/// emitted copy the scene builder hands over.
const STATE_BYTES: u64 = 2 * wisp_core::Particles::STATE_BYTES as u64;
/// Per member of a particle-moving (or velocity, orientation) keyframe:
/// destination, plan and index.
const KEYFRAME_BYTES: u64 = 32;
/// Per member of an attribute keyframe (colour, alpha, radius): its index,
/// its own start and the value captured when it begins (23.5 B measured:
/// 1000 alpha keyframes on 20 000 particles peak 470 MB above none).
const ATTRIBUTE_BYTES: u64 = 24;
/// A colour keyframe may also hold a target colour per member (from an image).
const COLOR_TARGET_BYTES: u64 = 16;
/// One frame as the writer copies it (position, velocity, colour, radius,
/// id, age); at most `queue_depth + 2` = 4 of them exist (bounded queue).
pub(crate) const FRAME_COPY_BYTES: u64 = wisp_core::Particles::FRAME_BYTES as u64;
const FRAME_COPIES: u64 = 4;
/// Allowance for everything that does not grow with the particle count.
const FIXED_MEMORY: u64 = 64 << 20;

/// What a run would use, bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Estimate {
    /// Particles emitted at t = 0.
    pub particles: u64,
    /// Keyframe members (a particle counts once per keyframe acting on it).
    pub members: u64,
    /// Peak memory.
    pub memory: u64,
    /// Size of the finished cache.
    pub disk: u64,
}

/// Bytes per particle per frame a format writes, and a per-file overhead.
/// Binary formats: exact payload sizes; text formats: measured on the
/// samples, rounded up.
fn format_bytes(format: &str, attributes: &[Attribute]) -> (u64, u64) {
    let attrs: u64 = attributes
        .iter()
        .map(|a| match a {
            Attribute::Velocity => 12,
            Attribute::Orientation => 16,
            _ => 4,
        })
        .sum();
    match format {
        // position + colour (f32x4) + attributes, one file per frame.
        "glb" | "ply" => (12 + 16 + attrs, 4096),
        // positions only, one file for the run.
        "pc2" => (12, 0),
        // USD clips: as glb, colour split into RGB and opacity, ids as int64.
        "usd" => (12 + 16 + attrs + 4, 8192),
        // POV-Ray text: a sphere (or blob component) per particle (138 B
        // measured on samples/drift_and_return).
        "pov" | "pov-blob" => (160, 8192),
        // df3 voxels: bounded per frame, not per particle.
        "pov-smoke" => (0, 16 << 20),
        // OpenVDB points (position, colour, attributes) and a density grid.
        "vdb" => (12 + 16 + attrs, 16 << 20),
        // Unknown formats are refused later by the writer, with its message.
        _ => (0, 0),
    }
}

/// What the usd encoder holds beyond one encoded frame: the frame's arrays
/// as USD values and the previous clip, whose write overlaps this one.
fn usd_extra(formats: &[String], attributes: &[Attribute], particles: u64) -> u64 {
    if !formats.iter().any(|f| f == "usd") {
        return 0;
    }
    let (per_particle, _) = format_bytes("usd", attributes);
    per_particle.saturating_mul(particles).saturating_mul(2)
}

/// Particles of a group: its count, or for an image emitter without one the
/// image's pixel count (one particle per pixel at most), read from its header.
fn group_particles(loaded: &LoadedScene, g: &Group) -> u64 {
    if let Some(n) = g.count {
        return n;
    }
    match &g.emit.shape {
        // Not a regular file (a FIFO would block the header read): the
        // builder refuses it, naming the field.
        Shape::Image(img) if !wisp_io::input::is_regular(&loaded.resolve(&img.path)) => 0,
        Shape::Image(img) => image::ImageReader::open(loaded.resolve(&img.path))
            .ok()
            .and_then(|r| r.with_guessed_format().ok())
            .and_then(|r| r.into_dimensions().ok())
            .map_or(0, |(w, h)| w as u64 * h as u64),
        _ => 0,
    }
}

/// Bytes a keyframe holds per member.
fn member_bytes(k: &Keyframe) -> u64 {
    match k {
        Keyframe::Color(_) => ATTRIBUTE_BYTES + COLOR_TARGET_BYTES,
        Keyframe::Alpha(_) | Keyframe::Radius(_) => ATTRIBUTE_BYTES,
        _ => KEYFRAME_BYTES,
    }
}

/// Each group's name and particle count.
fn by_group(loaded: &LoadedScene) -> Vec<(&str, u64)> {
    loaded
        .scene
        .groups
        .iter()
        .map(|g| (g.name.as_str(), group_particles(loaded, g)))
        .collect()
}

/// The estimate for running `loaded` into `output` with `formats`.
pub(crate) fn estimate(
    loaded: &LoadedScene,
    output: &OutputSettings,
    formats: &[String],
) -> Estimate {
    let scene = &loaded.scene;
    let by_group = by_group(loaded);
    let particles: u64 = by_group.iter().map(|g| g.1).fold(0, u64::saturating_add);
    // Every keyframe holds state per member (the group's count bounds them).
    let (mut members, mut keyframe_bytes) = (0u64, 0u64);
    for k in &scene.keyframes {
        if let Some(g) = by_group.iter().find(|g| g.0 == k.common().group) {
            members = members.saturating_add(g.1);
            keyframe_bytes = keyframe_bytes.saturating_add(g.1.saturating_mul(member_bytes(k)));
        }
    }
    let frames = scene.frames as u64;
    let per_frame = formats.iter().fold(0u64, |acc, f| {
        let (per_particle, _) = format_bytes(f, &output.attributes);
        acc.saturating_add(per_particle.saturating_mul(particles))
    });
    let per_file: u64 = formats
        .iter()
        .map(|f| format_bytes(f, &output.attributes).1)
        .sum();
    let memory = particles
        .saturating_mul(STATE_BYTES + FRAME_COPY_BYTES * FRAME_COPIES)
        .saturating_add(keyframe_bytes)
        // Each encoder builds one frame's file in memory before writing it;
        // usd also holds the frame's arrays and the clip still being written.
        .saturating_add(per_frame)
        .saturating_add(usd_extra(formats, &output.attributes, particles))
        .saturating_add(FIXED_MEMORY);
    let disk = per_frame
        .saturating_add(per_file)
        .saturating_mul(frames)
        .saturating_add(1 << 20);
    Estimate {
        particles,
        members,
        memory,
        disk,
    }
}

/// Bytes of memory this process can still use: `MemAvailable`, or the
/// cgroup's limit minus its usage when lower. `None` when neither is known.
pub(crate) fn memory_limit() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let read = |p: &str| {
        std::fs::read_to_string(p)
            .ok()
            .and_then(|t| t.trim().parse::<u64>().ok())
    };
    // cgroup v2, then v1 ("max" or a huge number means no limit).
    let cgroup = match (
        read("/sys/fs/cgroup/memory.max"),
        read("/sys/fs/cgroup/memory.current"),
    ) {
        (Some(max), Some(cur)) => Some(max.saturating_sub(cur)),
        _ => match (
            read("/sys/fs/cgroup/memory/memory.limit_in_bytes"),
            read("/sys/fs/cgroup/memory/memory.usage_in_bytes"),
        ) {
            (Some(max), Some(cur)) if max < (1 << 60) => Some(max.saturating_sub(cur)),
            _ => None,
        },
    };
    match (meminfo, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Bytes available to unprivileged users on the file system holding `dir`
/// (or its nearest existing ancestor, since the cache folder is created later).
pub(crate) fn disk_available(dir: &Path) -> Option<u64> {
    let absolute = std::path::absolute(dir).ok()?;
    let existing = absolute.ancestors().find(|p| p.exists())?;
    let st = rustix::fs::statvfs(existing).ok()?;
    Some(st.f_bavail.saturating_mul(st.f_frsize))
}

/// Why the cache cannot be written at `dir`: its folder (the nearest
/// existing ancestor), where the hidden folder is made and renamed, must be
/// writable. A read-only file system reports no free space, and "no space
/// left" would not be the reason.
fn unwritable(dir: &Path) -> Option<String> {
    let absolute = std::path::absolute(dir).ok()?;
    let existing = absolute.ancestors().skip(1).find(|p| p.exists())?;
    let e = rustix::fs::access(existing, rustix::fs::Access::WRITE_OK).err()?;
    let why = std::io::Error::from(e);
    Some(format!(
        "{} cannot be written ({})",
        existing.display(),
        why
    ))
}

/// Human size: `1.5 GiB`.
pub(crate) fn human(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut v = bytes as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

/// Refuse a run that would not fit (exit 2, one line with the estimate and
/// the limit), unless `force`. Runs before the scene is built.
pub(crate) fn check(
    loaded: &LoadedScene,
    output: &OutputSettings,
    formats: &[String],
    force: bool,
) -> Result<(), CliError> {
    if force {
        return Ok(());
    }
    let e = estimate(loaded, output, formats);
    memory_fits(loaded, &e)?;
    work::check(loaded, &by_group(loaded))?;
    let scene = loaded.file.display();
    if let Some(why) = unwritable(&output.dir) {
        return Err(CliError::user(format!(
            "{scene}: the cache {}: {why}",
            output.dir.display()
        )));
    }
    if let Some(free) = disk_available(&output.dir) {
        if e.disk > free {
            return Err(CliError::user(format!(
                "{scene}: the cache {} would need about {} ({} frames of {} particles, {}), more \
                 than the {} free there (No space left on device); pass --force to run anyway",
                output.dir.display(),
                human(e.disk),
                loaded.scene.frames,
                e.particles,
                formats.join(", "),
                human(free)
            )));
        }
    }
    Ok(())
}

fn memory_fits(loaded: &LoadedScene, e: &Estimate) -> Result<(), CliError> {
    if let Some(limit) = memory_limit() {
        if e.memory > limit {
            let members = match e.members {
                0 => String::new(),
                n => format!(" and {n} keyframe members"),
            };
            return Err(CliError::user(format!(
                "{}: the run would need about {} of memory for {} particles{members}, more \
                 than the {} available; reduce the counts, or pass --force to run anyway",
                loaded.file.display(),
                human(e.memory),
                e.particles,
                human(limit)
            )));
        }
    }
    Ok(())
}

/// `wisp validate` and `wisp preview` build the scene, emission included:
/// refuse (exit 2) a scene whose particles could not even be held in
/// memory, or whose run would take more work than `wisp run` takes without
/// `--force`, with the estimate; `force` skips both checks.
pub(crate) fn check_scene(loaded: &LoadedScene, force: bool) -> Result<(), CliError> {
    if force {
        return Ok(());
    }
    let output = loaded.output();
    let formats: Vec<String> = output
        .formats
        .iter()
        .map(|f| f.as_str().to_string())
        .collect();
    memory_fits(loaded, &estimate(loaded, &output, &formats))?;
    work::check(loaded, &by_group(loaded))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loaded(text: &str) -> LoadedScene {
        LoadedScene::from_bytes(text.as_bytes().to_vec(), Path::new("t.json")).expect("scene")
    }

    #[test]
    fn estimate_scales_with_particles_frames_and_formats() {
        let s = loaded(
            r#"{ "wisp": 1, "frames": 100, "groups": [ { "name": "a", "count": 1000000,
                 "emit": { "sphere": { "radius": 1 } } } ] }"#,
        );
        let out = s.output();
        let glb = estimate(&s, &out, &["glb".into()]);
        assert_eq!(glb.particles, 1_000_000);
        // position 12 + colour 16 + velocity 12 + id 4 + radius 4 = 48 B per particle-frame.
        assert_eq!(glb.disk, 100 * (48 * 1_000_000 + 4096) + (1 << 20));
        let both = estimate(&s, &out, &["glb".into(), "pc2".into()]);
        assert_eq!(both.disk - glb.disk, 100 * 12 * 1_000_000);
        assert_eq!(
            glb.memory,
            1_000_000 * (STATE_BYTES + FRAME_COPY_BYTES * FRAME_COPIES + 48) + FIXED_MEMORY
        );
    }

    #[test]
    fn human_sizes() {
        assert_eq!(human(512), "512 B");
        assert_eq!(human(1536), "1.5 KiB");
        assert_eq!(human(3 << 30), "3.0 GiB");
    }
}
