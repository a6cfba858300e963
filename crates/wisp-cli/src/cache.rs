//! Opening the cache writer for a run, and sorting its failures into the
//! user's (bad format name, unwritable folder) and ours.

use crate::error::CliError;
use crate::framing::Framing;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::{SimError, Timing};
use wisp_export::{manifest::Group, Attributes, CacheWriter, ExportError, InstanceMesh, RunInfo};
use wisp_export::{EncoderRegistry, WriterOptions};
use wisp_scene::{LoadedScene, OutputSettings};

/// The mesh the scene's `output.instance` names, read (errors located).
pub fn instance(loaded: &LoadedScene) -> Result<Option<Arc<InstanceMesh>>, CliError> {
    let Some(g) = loaded.instance().map_err(|e| loaded.locate(e))? else {
        return Ok(None);
    };
    let mesh = match &g.triangles {
        None => InstanceMesh::quad(g.scale),
        Some(t) => InstanceMesh::from_triangles(&g.name, t, g.scale),
    };
    Ok(Some(Arc::new(mesh)))
}

/// The cache writer for this run.
pub fn open(
    loaded: &LoadedScene,
    output: &OutputSettings,
    formats: &[String],
    groups: &[(String, u32, u32)],
    timing: Timing,
    framing: Framing,
    instance: Option<Arc<InstanceMesh>>,
) -> Result<CacheWriter, CliError> {
    let attributes: Vec<&str> = output.attributes.iter().map(|a| a.as_str()).collect();
    open_run(
        &output.dir,
        formats,
        &attributes,
        run_info(loaded, groups, timing, framing),
        instance,
    )
}

/// The cache writer for this run, continuing an interrupted run of it
/// when there is one (see [`CacheWriter::resume`]).
pub fn resume(
    loaded: &LoadedScene,
    output: &OutputSettings,
    formats: &[String],
    groups: &[(String, u32, u32)],
    timing: Timing,
    framing: Framing,
    instance: Option<Arc<InstanceMesh>>,
) -> Result<wisp_export::Resumed, CliError> {
    let attributes = Attributes::from_names(output.attributes.iter().map(|a| a.as_str()))?;
    let names: Vec<&str> = formats.iter().map(String::as_str).collect();
    CacheWriter::resume(
        &output.dir,
        &names,
        attributes,
        run_info(loaded, groups, timing, framing),
        &EncoderRegistry::builtin(),
        WriterOptions {
            instance,
            ..WriterOptions::default()
        },
    )
    .map_err(setup_error)
}

/// What the manifest records about the run of `loaded`.
pub fn run_info(
    loaded: &LoadedScene,
    groups: &[(String, u32, u32)],
    timing: Timing,
    framing: Framing,
) -> RunInfo {
    RunInfo {
        scene: loaded
            .file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        scene_hash: loaded.scene_hash.clone(),
        seed: loaded.scene.seed,
        fps: timing.fps,
        substeps: timing.substeps,
        frame_start: 1,
        frame_end: timing.frames,
        groups: groups
            .iter()
            .map(|(name, first, count)| Group {
                name: name.clone(),
                first: *first,
                count: *count,
            })
            .collect(),
        wisp_version: env!("CARGO_PKG_VERSION").to_string(),
        target_bounds: framing.target_bounds,
        floor: framing.floor,
    }
}

/// A cache writer of `formats` with the attributes named `attributes` into `dir`.
pub fn open_run(
    dir: &std::path::Path,
    formats: &[String],
    attributes: &[impl AsRef<str>],
    run: RunInfo,
    instance: Option<Arc<InstanceMesh>>,
) -> Result<CacheWriter, CliError> {
    let attributes = Attributes::from_names(attributes.iter().map(|a| a.as_ref()))?;
    let names: Vec<&str> = formats.iter().map(String::as_str).collect();
    let options = WriterOptions {
        instance,
        ..WriterOptions::default()
    };
    CacheWriter::with_registry(
        dir,
        &names,
        attributes,
        run,
        &EncoderRegistry::builtin(),
        options,
    )
    .map_err(setup_error)
}

/// Every failure to set the cache up is about the request: an unknown or
/// disabled format, an unwritable folder, a folder that is not a cache.
pub(crate) fn setup_error(e: ExportError) -> CliError {
    match e {
        ExportError::UnknownFormat { .. } => CliError::user(format!("--format: {e}")),
        _ => CliError::user(e.to_string()),
    }
}

/// A failure during the run: a sink error carries the export error inside.
pub fn sim_error(loaded: &LoadedScene, e: SimError) -> CliError {
    if let Some(located) = loaded.locate_sim_error(&e) {
        return CliError::user(located.to_string());
    }
    match &e {
        SimError::Stopped => CliError::interrupted(Interrupted.to_string()),
        SimError::Sink { source, .. } if source.is::<Interrupted>() => {
            CliError::interrupted(source.to_string())
        }
        SimError::Sink { source, .. } => match source.downcast_ref::<ExportError>() {
            Some(x) => CliError::from_export(x),
            None => CliError::internal(e.to_string()),
        },
        _ => CliError::internal(e.to_string()),
    }
}

/// Set by Ctrl-C (SIGINT) or SIGTERM once [`arm`]ed: the simulation
/// stops between blocks of particles (well within 0.5 s), merge and convert
/// between frames.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Whether something is on disk that a signal must let the run remove
/// (see [`arm`]); until then a signal ends the process at once.
static ARMED: AtomicBool = AtomicBool::new(false);

/// Turn Ctrl-C and SIGTERM into a clean stop: before [`arm`] (loading,
/// sampling, building: nothing written yet) the process exits 130 at once;
/// after it, the simulation and the frame sink fail with [`Interrupted`],
/// the writer removes its partial folder, and the CLI exits 130. Without it
/// the process would die leaving the hidden partial folder.
pub fn stop_cleanly_on_interrupt() {
    // A second handler cannot be installed (tests call this repeatedly); the
    // first one stays in force.
    let _ = ctrlc::set_handler(|| {
        if ARMED.load(Ordering::SeqCst) {
            INTERRUPTED.store(true, Ordering::SeqCst);
        } else {
            eprintln!("wisp: interrupted: nothing was written");
            std::process::exit(130);
        }
    });
}

/// From now on a signal only sets the flag, so that what is being written
/// can be removed (or kept for `--resume`) by the code that wrote it.
pub fn arm() {
    ARMED.store(true, Ordering::SeqCst);
}

/// The flag a signal sets, for `Simulation::stop_when`.
pub fn stop_flag() -> &'static AtomicBool {
    &INTERRUPTED
}

/// Whether Ctrl-C or SIGTERM has arrived (after
/// [`stop_cleanly_on_interrupt`]).
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// The run was interrupted by a signal.
#[derive(Debug)]
pub struct Interrupted;

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("interrupted: no cache was written")
    }
}

impl std::error::Error for Interrupted {}

/// Passes frames to the cache writer but leaves `finish` to the caller, who
/// commits the cache after adding the run's statistics to the manifest.
/// Stops the run when interrupted.
pub struct FramesOnly<'a>(pub &'a mut CacheWriter);

impl FrameSink for FramesOnly<'_> {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError> {
        if interrupted() {
            return Err(Box::new(Interrupted));
        }
        self.0.write_frame(frame)
    }
}

/// Refuse, before simulating, merged-cache formats this wisp cannot write.
pub fn check_formats(formats: &[String]) -> Result<(), CliError> {
    let registry = wisp_export::EncoderRegistry::builtin();
    let known: Vec<&str> = registry.names().collect();
    if formats.is_empty() {
        return Err(CliError::user("--format: no output format asked for"));
    }
    for f in formats {
        if !known.contains(&f.as_str()) {
            return Err(CliError::user(format!(
                "--format: unknown output format \"{f}\" (known: {})",
                known.join(", ")
            )));
        }
    }
    Ok(())
}
