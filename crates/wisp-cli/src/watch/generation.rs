//! One generation of `wisp watch`: the scene loaded, checked and built as
//! `wisp validate` and `wisp run` do it (same functions, same located
//! errors), then simulated in this process, each frame encoded by the
//! cache's own glb encoder into memory as soon as it is done.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde_json::{json, Value};
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::{SimError, Simulation};
use wisp_export::manifest::Bounds;
use wisp_export::{Attributes, EncoderConfig, GlbEncoder, IdEncoding};
use wisp_scene::LoadedScene;

use super::{fraction, live::Live};
use crate::error::CliError;

/// A scene ready to simulate.
pub struct Prepared {
    loaded: LoadedScene,
    sim: Simulation,
    encoder: GlbEncoder,
    summary: Value,
    frames: u32,
    particles: usize,
}

/// Why a scene could not be prepared, and the files it had read by then.
pub struct Failed {
    /// The one-line located message `wisp validate` prints (without `wisp: `).
    pub message: String,
    /// The referenced files read before the failure (a missing one
    /// included); `None` when the scene file itself did not load.
    pub files: Option<Vec<PathBuf>>,
}

impl Prepared {
    /// The files the scene references (see `LoadedScene::referenced_files`).
    pub fn files(&self) -> Vec<PathBuf> {
        self.loaded.referenced_files()
    }
}

/// Loads `scene`, scales it by `fraction`, checks and builds it; the
/// simulation stops soon after `cancel` is set.
pub fn prepare(
    scene: &Path,
    fraction: f64,
    cancel: &'static AtomicBool,
) -> Result<Prepared, Failed> {
    let mut loaded = wisp_scene::load(scene).map_err(|e| Failed {
        message: CliError::from(e).to_string(),
        files: None,
    })?;
    fraction::apply(&mut loaded.scene, fraction);
    let failed = |loaded: &LoadedScene, e: CliError| Failed {
        message: e.to_string(),
        files: Some(loaded.referenced_files()),
    };
    for w in wisp_scene::warnings(&loaded) {
        say!("warning: {w}");
    }
    crate::limits::check_scene(&loaded, false).map_err(|e| failed(&loaded, e))?;
    frames_fit(&loaded).map_err(|e| failed(&loaded, e))?;
    let spec = loaded.build().map_err(|e| failed(&loaded, e.into()))?;
    let instance = crate::cache::instance(&loaded).map_err(|e| failed(&loaded, e))?;
    for w in wisp_scene::build_warnings(&loaded) {
        say!("warning: {w}");
    }
    let framing = crate::framing::Framing::of(&spec);
    let groups = crate::run::group_ranges(&spec);
    let (frames, particles) = (spec.timing.frames, spec.particles.len());
    let summary = summary(&loaded, &spec, framing, &groups);
    let run = crate::cache::run_info(&loaded, &groups, spec.timing, framing);
    let names = loaded.output().attributes;
    let attributes = Attributes::from_names(names.iter().map(|a| a.as_str()))
        .map_err(|e| failed(&loaded, CliError::user(e.to_string())))?;
    let config = EncoderConfig {
        attributes,
        id_encoding: IdEncoding::for_id_limit(run.id_limit()),
        run,
        instance,
    };
    let mut sim = crate::scene::new_simulation(&loaded, spec).map_err(|e| failed(&loaded, e))?;
    sim.stop_when(cancel);
    Ok(Prepared {
        loaded,
        sim,
        encoder: GlbEncoder::new(&config),
        summary,
        frames,
        particles,
    })
}

/// Refuses a scene whose run and glb frames, all held in memory, would not
/// fit in what is available (the estimate `wisp run` checks, with the
/// frames it would write to disk kept in memory instead).
fn frames_fit(loaded: &LoadedScene) -> Result<(), CliError> {
    let output = loaded.output();
    let e = crate::limits::estimate(loaded, &output, &["glb".to_string()]);
    let need = e.memory.saturating_add(e.disk);
    match crate::limits::memory_limit() {
        Some(limit) if need > limit => Err(CliError::user(format!(
            "{}: the run and its {} frames of {} particles, held in memory, would need about \
             {}, more than the {} available; watch a part with --fraction",
            loaded.file.display(),
            loaded.scene.frames,
            e.particles,
            crate::limits::human(need),
            crate::limits::human(limit)
        ))),
        _ => Ok(()),
    }
}

/// What the page sets itself up from, as `wisp view` gives it for a cache
/// (`bounds` here: of the particles at the start).
fn summary(
    loaded: &LoadedScene,
    spec: &wisp_core::SimSpec,
    framing: crate::framing::Framing,
    groups: &[(String, u32, u32)],
) -> Value {
    let (fps, frames) = (spec.timing.fps, spec.timing.frames);
    // The first frame at or after time t (frame 1 is t = 0).
    let frame_of = |t: f32| (((t * fps) - 0.5).ceil().max(0.0) as u32 + 1).min(frames);
    let groups: Vec<Value> = groups
        .iter()
        .map(|(name, first, count)| json!({"name": name, "first": first, "count": count}))
        .collect();
    json!({
        "scene": loaded.file.file_name().map(|n| n.to_string_lossy().into_owned()),
        "fps": fps,
        "frame_start": 1,
        "frame_end": frames,
        "particle_count": spec.particles.len(),
        "bounds": Bounds::of(&spec.particles.position),
        "target_bounds": framing.target_bounds,
        "floor": framing.floor,
        "groups": groups,
        "keyframes": crate::view::windows(&loaded.scene, frame_of),
        "live": true,
    })
}

/// Encodes each frame as glb and hands it to the live state.
struct ToLive<'a> {
    live: &'a Live,
    generation: u64,
    encoder: &'a mut GlbEncoder,
}

impl FrameSink for ToLive<'_> {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError> {
        let mut bytes = Vec::new();
        self.encoder.encode_to(frame, &mut bytes)?;
        self.live.push(self.generation, bytes);
        Ok(())
    }
}

/// Starts the next generation and simulates it frame by frame into `live`
/// until done, cancelled (no error: the next edit is on its way), or failed
/// (the located error, the frames so far still served).
pub fn simulate(mut p: Prepared, live: &Live) {
    let started = Instant::now();
    let generation = live.start(p.frames, std::mem::take(&mut p.summary));
    let mut sink = ToLive {
        live,
        generation,
        encoder: &mut p.encoder,
    };
    while p.sim.frames_done() < p.frames {
        if let Err(e) = p.sim.write_next_frame(&mut sink) {
            if !matches!(e, SimError::Stopped) {
                let message = crate::cache::sim_error(&p.loaded, e).to_string();
                say!("wisp watch: {message}");
                live.set_error(Some(message));
            }
            return;
        }
    }
    say!(
        "wisp watch: generation {generation}: {} frames of {} particles in {:.2} s",
        p.frames,
        p.particles,
        started.elapsed().as_secs_f64()
    );
}
