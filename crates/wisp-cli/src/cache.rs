//! Opening the cache writer for a run, and sorting its failures into the
//! user's (bad format name, unwritable folder) and ours.

use crate::error::CliError;
use wisp_core::{SimError, Timing};
use wisp_export::{manifest::Group, Attributes, CacheWriter, ExportError, RunInfo};
use wisp_scene::{LoadedScene, OutputSettings};

fn export_error(e: &ExportError) -> CliError {
    match e {
        ExportError::UnknownFormat { .. }
        | ExportError::Io { .. }
        | ExportError::Malformed { .. } => CliError::user(e.to_string()),
        _ => CliError::internal(e.to_string()),
    }
}

/// The cache writer for this run.
pub fn open(
    loaded: &LoadedScene,
    output: &OutputSettings,
    formats: &[String],
    groups: &[(String, u32, u32)],
    timing: Timing,
) -> Result<CacheWriter, CliError> {
    let attributes = Attributes::from_names(output.attributes.iter().map(|a| a.as_str()))
        .map_err(|e| export_error(&e))?;
    let run = RunInfo {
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
    };
    let names: Vec<&str> = formats.iter().map(String::as_str).collect();
    // Every failure to set the cache up is about the request: an unknown or
    // disabled format, an unwritable folder, a folder that is not a cache.
    CacheWriter::new(&output.dir, &names, attributes, run).map_err(|e| match e {
        ExportError::UnknownFormat { .. } => CliError::user(format!("--format: {e}")),
        _ => CliError::user(e.to_string()),
    })
}

/// A failure during the run: a sink error carries the export error inside.
pub fn sim_error(loaded: &LoadedScene, e: SimError) -> CliError {
    if let Some(located) = loaded.locate_sim_error(&e) {
        return CliError::user(located.to_string());
    }
    match &e {
        SimError::Sink { source, .. } => match source.downcast_ref::<ExportError>() {
            Some(x) => export_error(x),
            None => CliError::internal(e.to_string()),
        },
        _ => CliError::internal(e.to_string()),
    }
}
