//! `wisp watch SCENE`: `wisp view`'s page over a scene that is simulated in
//! this process and simulated again whenever it or a file it references
//! changes; each run is a generation, its frames served as they are done.
//!
//! `generation.rs` loads, checks, builds and simulates one generation,
//! `live.rs` is what the server serves from (the current frames, the last
//! edit's error), `files.rs` watches the files, `fraction.rs` is
//! `--fraction`. The server and the page are `crate::view`'s.

mod files;
mod fraction;
mod generation;
mod live;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;

use crate::error::CliError;
use live::Live;

/// Usage examples shown by `wisp watch --help`.
pub const EXAMPLES: &str = "Examples:
  wisp watch samples/drift_and_return.json      serve on http://127.0.0.1:8765/, re-simulate on save
  wisp watch scene.json --port 0 --fraction 0.25
                                                a free port; a quarter of each group's particles

Every save of the scene, or of a file it references (meshes, images, fonts, targets,
points), starts a new generation; an invalid edit shows its error over the last result.
Only 127.0.0.1 is served; Ctrl-C stops.";

/// Arguments of `wisp watch`.
#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    /// The scene file (JSON).
    pub scene: PathBuf,
    /// Port on 127.0.0.1 to serve on; 0 picks a free one.
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Simulate this fraction (0 < F <= 1) of each group's particles, the same ones
    /// every time: group counts, select counts and density counts scaled by F.
    #[arg(long, value_name = "F", default_value = "1", value_parser = fraction::parse)]
    pub fraction: f64,
}

/// The stop flag of the run in progress: set by an edit (the run is out of
/// date) or by Ctrl-C. The solver takes a `'static` flag; one watch runs
/// per process.
static CANCEL: AtomicBool = AtomicBool::new(false);

/// Time without further events before a run starts: an editor's save is
/// often several writes, a rename or a truncate and a write.
const DEBOUNCE: Duration = Duration::from_millis(100);

/// `wisp watch SCENE`: serves until Ctrl-C or SIGTERM, then exits 0.
pub fn run(args: &WatchArgs) -> Result<(), CliError> {
    if !args.scene.is_file() {
        return Err(CliError::user(format!(
            "{}: no such scene file",
            args.scene.display()
        )));
    }
    let live = Arc::new(Live::default());
    let server = crate::view::Server::bind(args.port)?;
    let (changed, edits) = mpsc::channel();
    let watched = files::Watched::new(changed, &CANCEL)?;
    out!("serving http://127.0.0.1:{}/", server.port());
    // Nothing is written, so a signal only has to end the serving loop.
    crate::cache::stop_cleanly_on_interrupt();
    crate::cache::arm();
    let (scene, fraction, ours) = (args.scene.clone(), args.fraction, Arc::clone(&live));
    std::thread::Builder::new()
        .name("wisp-watch".into())
        .spawn(move || generations(&scene, fraction, &ours, watched, &edits))
        .map_err(|e| CliError::internal(format!("cannot start the simulation thread: {e}")))?;
    server.serve(live, crate::cache::interrupted);
    // The run in progress stops between blocks; the process ends with this
    // thread, and nothing is on disk to clean up.
    CANCEL.store(true, Ordering::SeqCst);
    say!("wisp watch: stopped");
    Ok(())
}

/// Runs a generation, then another after each (debounced) change, until
/// wisp stops.
fn generations(
    scene: &Path,
    fraction: f64,
    live: &Live,
    mut watched: files::Watched,
    edits: &Receiver<()>,
) {
    // The scene and what its last load read: a scene that does not load
    // (bad JSON) keeps the files of the one before.
    let mut files = vec![scene.to_path_buf()];
    loop {
        CANCEL.store(false, Ordering::SeqCst);
        watched.set(&files);
        match generation::prepare(scene, fraction, &CANCEL) {
            Ok(p) => {
                files.truncate(1);
                files.extend(p.files());
                // Watched before the run, so that an edit of a newly
                // referenced file cancels it.
                watched.set(&files);
                generation::simulate(p, live);
            }
            Err(failed) => {
                say!("wisp watch: {}", failed.message);
                if let Some(read) = failed.files {
                    files.truncate(1);
                    files.extend(read);
                }
                watched.set(&files);
                live.set_error(Some(failed.message));
            }
        }
        if !next_edit(edits) {
            return;
        }
    }
}

/// Waits for a change, then for [`DEBOUNCE`] without another; false when
/// wisp stops meanwhile.
fn next_edit(edits: &Receiver<()>) -> bool {
    loop {
        match edits.recv_timeout(Duration::from_millis(250)) {
            Ok(()) => break,
            Err(RecvTimeoutError::Timeout) if !crate::cache::interrupted() => {}
            Err(_) => return false,
        }
    }
    while edits.recv_timeout(DEBOUNCE).is_ok() {}
    !crate::cache::interrupted()
}
