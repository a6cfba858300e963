//! What `wisp watch` serves: the current generation's frames as they are
//! simulated, its summary, and the last edit's error, shared between the
//! thread that simulates and the server.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use serde_json::{json, Value};

use crate::view::Source;

/// The state of the watch, behind one lock.
#[derive(Debug, Default)]
struct State {
    /// Bumped on every change the page may want to hear of.
    version: u64,
    /// 0 until a first run starts; then one more per run started.
    generation: u64,
    /// Frames of the current generation's run.
    frames: u32,
    /// Its frames simulated so far, as glb (frame 1 first).
    glb: Vec<Arc<Vec<u8>>>,
    /// The last edit's error, one line, until a run starts again.
    error: Option<String>,
    /// `GET /api/cache` of the current generation.
    summary: Value,
}

/// The shared state with a condition variable for `GET /api/events`.
#[derive(Debug, Default)]
pub struct Live {
    state: Mutex<State>,
    changed: Condvar,
}

impl Live {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic elsewhere leaves the data as consistent as between calls.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn bump(&self, mut state: MutexGuard<'_, State>) {
        state.version += 1;
        drop(state);
        self.changed.notify_all();
    }

    /// A run of `frames` frames starts: the next generation, no frames yet,
    /// no error. Returns its number.
    pub fn start(&self, frames: u32, mut summary: Value) -> u64 {
        let mut s = self.lock();
        s.generation += 1;
        s.frames = frames;
        s.glb.clear();
        s.error = None;
        summary["generation"] = json!(s.generation);
        s.summary = summary;
        let generation = s.generation;
        self.bump(s);
        generation
    }

    /// Frame `glb.len() + 1` of `generation`, simulated; dropped when a newer
    /// generation has started meanwhile.
    pub fn push(&self, generation: u64, bytes: Vec<u8>) {
        let mut s = self.lock();
        if s.generation == generation {
            s.glb.push(Arc::new(bytes));
            self.bump(s);
        }
    }

    /// The last edit failed (`Some`), keeping what is served; or not.
    pub fn set_error(&self, error: Option<String>) {
        let mut s = self.lock();
        if s.error != error {
            s.error = error;
            self.bump(s);
        }
    }
}

impl Source for Live {
    fn status(&self) -> Value {
        let s = self.lock();
        json!({
            "generation": s.generation,
            "frames": s.frames,
            "simulated": s.glb.len(),
            "error": s.error,
        })
    }

    fn summary(&self) -> Value {
        self.lock().summary.clone()
    }

    fn frame(&self, n: u32) -> Option<(u64, Vec<u8>)> {
        let i = usize::try_from(n.checked_sub(1)?).ok()?;
        let (generation, bytes) = {
            let s = self.lock();
            (s.generation, Arc::clone(s.glb.get(i)?))
        };
        // Copied outside the lock: the simulation goes on meanwhile.
        Some((generation, bytes.to_vec()))
    }

    fn wait_change(&self, seen: u64, timeout: Duration) -> u64 {
        let s = self.lock();
        let (s, _) = self
            .changed
            .wait_timeout_while(s, timeout, |s| s.version == seen)
            .unwrap_or_else(|e| e.into_inner());
        s.version
    }
}
