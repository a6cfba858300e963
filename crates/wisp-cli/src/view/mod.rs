//! `wisp view CACHE`: a local web page showing a cache in three.js (orbit,
//! scrub, play), served from the binary itself on 127.0.0.1 only.
//!
//! `source.rs` answers what the page asks for (status, the cache's summary,
//! frame n as glb), `server.rs` maps requests to answers and refuses
//! anything else, `events.rs` streams status changes (server-sent events),
//! `assets.rs` holds the page and the vendored three.js. `wisp watch`
//! (`crate::watch`) serves a live run through the same server and page.

mod assets;
mod events;
mod server;
mod source;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use serde_json::Value;

use crate::error::CliError;

pub(crate) use server::Server;
pub(crate) use source::windows;
pub use source::CacheSource;

/// What the server shows: a finished cache (`wisp view`) or a run in
/// progress that starts over on every edit (`wisp watch`).
pub trait Source: Send + Sync + 'static {
    /// `GET /api/status`: `{"generation", "frames", "simulated", "error"}`.
    fn status(&self) -> Value;
    /// `GET /api/cache`: what the page sets its camera and timeline up from.
    fn summary(&self) -> Value;
    /// `GET /api/frame/<n>`: the generation and glb bytes of frame `n`, when
    /// it exists (is simulated) in the current generation.
    fn frame(&self, n: u32) -> Option<(u64, Vec<u8>)>;
    /// Waits at most `timeout` for the status to change from version `seen`
    /// (`GET /api/events`); returns the version then current.
    fn wait_change(&self, seen: u64, timeout: Duration) -> u64;
}

/// Usage examples shown by `wisp view --help`.
pub const EXAMPLES: &str = "Examples:
  wisp view samples/drift_and_return            serve on http://127.0.0.1:8765/
  wisp view CACHE --port 0                      pick a free port (printed on the first line)

The page: drag to orbit, right-drag to pan, wheel to zoom; space plays and pauses.
Only 127.0.0.1 is served; Ctrl-C stops the server.";

/// Arguments of `wisp view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// The cache directory (holding manifest.json and glb frames).
    pub cache: PathBuf,
    /// Port on 127.0.0.1 to serve on; 0 picks a free one.
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
}

/// `wisp view CACHE`: serves until Ctrl-C or SIGTERM, then exits 0.
pub fn run(args: &ViewArgs) -> Result<(), CliError> {
    let source = Arc::new(CacheSource::open(&args.cache)?);
    let server = server::Server::bind(args.port)?;
    out!("serving http://127.0.0.1:{}/", server.port());
    // Nothing is written, so a signal only has to end the loop below.
    crate::cache::stop_cleanly_on_interrupt();
    crate::cache::arm();
    server.serve(source, crate::cache::interrupted);
    say!("wisp view: stopped");
    Ok(())
}
