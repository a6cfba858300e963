//! Loading a scene and preparing its solver, as `run`, `validate`,
//! `preview` and `bench` do.

use std::path::Path;

use wisp_scene::LoadedScene;

use crate::error::CliError;

/// Load, validate and build a scene; errors are the user's.
pub(crate) fn load_and_build(path: &Path) -> Result<(LoadedScene, wisp_core::SimSpec), CliError> {
    let loaded = wisp_scene::load(path)?;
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
