//! `wisp validate`: check a scene without simulating it.

use std::path::PathBuf;

use crate::error::CliError;
use crate::scene::new_simulation;

/// Arguments of `wisp validate`.
#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// The scene file (JSON).
    pub scene: PathBuf,
    /// Build the scene even when its estimated memory or work is past the
    /// limits `wisp run` applies without `--force`.
    #[arg(long)]
    pub force: bool,
}

/// `wisp validate SCENE`.
pub fn run(args: &ValidateArgs) -> Result<(), CliError> {
    let scene = &args.scene;
    // Building can take seconds; nothing is written, so a signal ends it at once.
    crate::cache::stop_cleanly_on_interrupt();
    let loaded = wisp_scene::load(scene)?;
    for w in wisp_scene::warnings(&loaded) {
        say!("warning: {w}");
    }
    // Building emits every particle: refuse what could not fit first.
    crate::limits::check_scene(&loaded, args.force)?;
    let spec = loaded.build()?;
    // The instance mesh is read as a run reads it.
    crate::cache::instance(&loaded)?;
    for w in wisp_scene::build_warnings(&loaded) {
        say!("warning: {w}");
    }
    let n = spec.particles.len();
    let frames = spec.timing.frames;
    new_simulation(&loaded, spec)?;
    out!("{}: ok ({n} particles, {frames} frames)", scene.display());
    Ok(())
}
