//! `wisp bench --only usd_write`: the usd encoder against the glb encoder on
//! the same frames, in one run. A glb cache of the 10 M scenario's scene at
//! `--n` particles (default 1 M) × 48 frames is written first; then each of
//! its frames is read back (untimed) and handed to a glb and a usd encoder
//! in turn, timing each encoder's `encode` (encoding and writing its file)
//! and the usd stage's `finish`. The ratio is usd time / glb time.

use std::path::Path;
use std::time::Instant;

use wisp_core::Frame;
use wisp_export::{
    Attributes, EncoderConfig, EncoderRegistry, FrameData, FrameEncoder, IdEncoding, RunInfo,
};

use crate::bench::BenchResult;
use crate::error::CliError;

/// Frames of the scenario.
const FRAMES: u32 = 48;

fn internal(e: impl std::fmt::Display) -> CliError {
    CliError::internal(format!("bench usd_write: {e}"))
}

/// Runs the scenario in the scratch folder `dir` with `n` particles.
pub fn usd_write(scene: &str, n: usize, dir: &Path) -> Result<BenchResult, CliError> {
    let file = crate::bench::write_scene("usd_write", scene, Some((n, FRAMES)), dir)?;
    let src = dir.join("usd_write_glb");
    crate::run::run(&crate::run::RunArgs::quiet_run(&file, &src, &["glb"]))?;
    let m = wisp_export::read_manifest(&src).map_err(internal)?;
    let id_limit = m
        .groups
        .iter()
        .map(|g| u64::from(g.first) + u64::from(g.count))
        .max();
    let config = EncoderConfig {
        attributes: Attributes::default(),
        id_encoding: IdEncoding::for_id_limit(id_limit.unwrap_or(0)),
        run: RunInfo::from_manifest(&m),
        instance: None,
    };
    let registry = EncoderRegistry::builtin();
    let mut glb = registry.create("glb", &config).map_err(internal)?;
    let mut usd = registry.create("usd", &config).map_err(internal)?;
    let (out_glb, out_usd) = (dir.join("usd_write_out_glb"), dir.join("usd_write_out_usd"));
    for d in [&out_glb, &out_usd] {
        std::fs::create_dir_all(d).map_err(internal)?;
    }
    let mut totals = Totals::default();
    for e in &m.frames {
        let path = src.join(format!("frame_{:04}.glb", e.frame));
        let data = wisp_export::read_glb_frame(&path).map_err(internal)?;
        let encoders: [&mut dyn FrameEncoder; 2] = [&mut *glb, &mut *usd];
        totals.encode(&data, (e.frame, e.time), encoders, [&out_glb, &out_usd])?;
    }
    let [t_glb, mut t_usd] = totals.seconds;
    let [b_glb, mut b_usd] = totals.bytes;
    let t = Instant::now();
    b_usd += usd
        .finish(&out_usd)
        .map_err(internal)?
        .iter()
        .map(|f| f.bytes)
        .sum::<u64>();
    t_usd += t.elapsed().as_secs_f64();
    for d in [&src, &out_glb, &out_usd] {
        let _ = std::fs::remove_dir_all(d);
    }
    let particles = m.particle_count as usize;
    let mut r = BenchResult {
        name: "usd_write".into(),
        particles,
        steps: u64::from(FRAMES),
        particle_substeps_per_second: particles as f64 * f64::from(FRAMES) / t_usd,
        wall_seconds: t_usd,
        setup_seconds: 0.0,
        peak_memory_bytes: None,
        threads: rayon::current_num_threads(),
        detail: Default::default(),
    };
    let d = &mut r.detail;
    d.insert("glb_write_seconds".into(), t_glb.into());
    d.insert("usd_write_seconds".into(), t_usd.into());
    d.insert("usd_over_glb".into(), (t_usd / t_glb).into());
    d.insert("glb_bytes".into(), b_glb.into());
    d.insert("usd_bytes".into(), b_usd.into());
    Ok(r)
}

/// Seconds and bytes of the glb and the usd encoder, in that order.
#[derive(Default)]
struct Totals {
    seconds: [f64; 2],
    bytes: [u64; 2],
}

impl Totals {
    /// Hands frame `(number, time)`, read as `data`, to each encoder in turn, timing each.
    fn encode(
        &mut self,
        data: &FrameData,
        (number, time): (u32, f32),
        encoders: [&mut dyn FrameEncoder; 2],
        dirs: [&Path; 2],
    ) -> Result<(), CliError> {
        let zeros = vec![0.0f32; data.len()];
        let frame = Frame {
            number,
            time,
            position: &data.positions,
            velocity: data
                .velocities
                .as_deref()
                .ok_or_else(|| internal("no velocities"))?,
            color: &data.colors,
            radius: data.radii.as_deref().ok_or_else(|| internal("no radii"))?,
            id: data.ids.as_deref().ok_or_else(|| internal("no ids"))?,
            age: &zeros,
            orientation: &[],
        };
        for (k, (e, d)) in encoders.into_iter().zip(dirs).enumerate() {
            let t = Instant::now();
            let files = e.encode(&frame, d).map_err(internal)?;
            self.seconds[k] += t.elapsed().as_secs_f64();
            self.bytes[k] += files.iter().map(|f| f.bytes).sum::<u64>();
        }
        Ok(())
    }
}
