//! Loading a scene and preparing its solver, as `run`, `validate`,
//! `preview` and `bench` do.

use std::path::Path;

use wisp_scene::LoadedScene;

use crate::error::CliError;

/// Load, validate and build a scene; errors are the user's. Building emits
/// every particle, so the limits `wisp run` applies (memory, work) are
/// checked first unless `force`.
pub(crate) fn load_and_build(
    path: &Path,
    force: bool,
) -> Result<(LoadedScene, wisp_core::SimSpec), CliError> {
    let loaded = wisp_scene::load(path)?;
    crate::limits::check_scene(&loaded, force)?;
    let spec = loaded.build()?;
    Ok((loaded, spec))
}

/// Prepare the solver; keyframe problems are located in the scene.
pub(crate) fn new_simulation(
    loaded: &LoadedScene,
    spec: wisp_core::SimSpec,
) -> Result<wisp_core::Simulation, CliError> {
    wisp_core::Simulation::new(spec).map_err(|e| match loaded.locate_sim_error(&e) {
        Some(located) => located.into(),
        None => CliError::internal(e.to_string()),
    })
}
