//! Writes a synthetic cache and reports how fast, e.g.
//!
//!     cargo run --release -p wisp-export --example write_cache -- OUT 100000 48 glb,ply
//!
//! Arguments: output folder, particles, frames, formats (comma-separated),
//! optional `u16x2` to force the wide id encoding. Used to measure the
//! writer and to feed the glTF validator.

use std::time::Instant;

use glam::{Vec3, Vec4};
use wisp_core::FrameSink;
use wisp_export::manifest::Group;
use wisp_export::state::StateFrame;
use wisp_export::{Attributes, CacheWriter, EncoderRegistry, IdEncoding, RunInfo, WriterOptions};

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = args
        .first()
        .ok_or("usage: write_cache OUT [PARTICLES] [FRAMES] [FORMATS] [u16x2]")?;
    let n: usize = args.get(1).map_or(Ok(10_000), |s| s.parse())?;
    let frames: u32 = args.get(2).map_or(Ok(24), |s| s.parse())?;
    let formats: Vec<&str> = args
        .get(3)
        .map_or("glb,ply", |s| s.as_str())
        .split(',')
        .collect();
    let wide = args.get(4).is_some_and(|s| s == "u16x2");
    let run = run_info(n, frames);
    let options = WriterOptions {
        id_encoding: wide.then_some(IdEncoding::U16x2),
        ..WriterOptions::default()
    };
    let mut state = synthetic(n);
    if out == "mem" {
        // Encoding only, no disk: what the encoders cost per frame.
        let config = wisp_export::EncoderConfig {
            attributes: Attributes::ALL,
            id_encoding: IdEncoding::for_id_limit(n as u64),
            run: run.clone(),
            instance: None,
        };
        let frame = state.frame();
        let mut buf = Vec::new();
        let mut glb = wisp_export::GlbEncoder::new(&config);
        let ply = wisp_export::PlyEncoder::new(&config);
        time_encoder("glb", n, frames, &mut buf, |b| glb.encode_to(&frame, b))?;
        time_encoder("ply", n, frames, &mut buf, |b| ply.encode_to(&frame, b))?;
        return Ok(());
    }
    let mut w = CacheWriter::with_registry(
        out,
        &formats,
        Attributes::ALL,
        run,
        &EncoderRegistry::builtin(),
        options,
    )?;
    let start = Instant::now();
    for k in 1..=frames {
        let time = (k - 1) as f32 / 24.0;
        (state.number, state.time) = (k, time);
        w.write_frame(&state.frame())?;
        for (p, v) in state.position.iter_mut().zip(&state.velocity) {
            *p += *v / 24.0;
        }
        state.age.fill(time);
    }
    let summary = w.commit()?;
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{} frames x {} particles, {}: {} files, {:.1} MB in {:.3} s = {:.1} frames/s, {:.0} MB/s",
        frames,
        n,
        formats.join(","),
        summary.files,
        summary.bytes as f64 / 1e6,
        secs,
        f64::from(frames) / secs,
        summary.bytes as f64 / 1e6 / secs
    );
    Ok(())
}

/// Times `frames` runs of `encode` into `buf` after one warm-up run.
fn time_encoder(
    name: &str,
    n: usize,
    frames: u32,
    buf: &mut Vec<u8>,
    mut encode: impl FnMut(&mut Vec<u8>) -> Result<(), wisp_export::ExportError>,
) -> Result<(), wisp_export::ExportError> {
    encode(buf)?;
    let t = Instant::now();
    for _ in 0..frames {
        encode(buf)?;
    }
    let per = t.elapsed().as_secs_f64() / f64::from(frames.max(1));
    println!(
        "{name}: {n} particles, {:.1} MB, {:.2} ms per frame encoded in memory ({:.0} MB/s)",
        buf.len() as f64 / 1e6,
        per * 1e3,
        buf.len() as f64 / 1e6 / per
    );
    Ok(())
}

/// The run of a synthetic cache of `n` particles and `frames` frames.
fn run_info(n: usize, frames: u32) -> RunInfo {
    RunInfo {
        scene: "synthetic.json".into(),
        scene_hash: "sha256:0".into(),
        seed: 1,
        fps: 24.0,
        substeps: 4,
        frame_start: 1,
        frame_end: frames,
        groups: vec![Group {
            name: "all".into(),
            first: 0,
            count: n as u32,
        }],
        wisp_version: env!("CARGO_PKG_VERSION").into(),
        target_bounds: None,
        floor: None,
    }
}

/// Frame 1 of `n` particles spread over a unit box, rising slowly.
fn synthetic(n: usize) -> StateFrame {
    let position: Vec<Vec3> = (0..n)
        .map(|i| {
            let f = i as f32;
            Vec3::new(
                (f * 0.618).fract(),
                (f * 0.414).fract() + 0.5,
                (f * 0.732).fract(),
            )
        })
        .collect();
    let velocity: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(0.0, 0.1 + (i % 5) as f32 * 0.01, 0.0))
        .collect();
    let color: Vec<Vec4> = (0..n)
        .map(|i| Vec4::new((i % 255) as f32 / 255.0, 0.5, 0.25, 1.0))
        .collect();
    let radius = vec![0.01f32; n];
    let id: Vec<u32> = (0..n as u32).collect();
    StateFrame {
        number: 1,
        time: 0.0,
        position,
        velocity,
        color,
        radius,
        id,
        age: vec![0f32; n],
        orientation: Vec::new(),
    }
}
