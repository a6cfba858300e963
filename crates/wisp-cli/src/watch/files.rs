//! Which files `wisp watch` watches: the scene and every file its last load
//! went to read. Their folders are watched (not the files: an editor that
//! saves by writing a new file and renaming it over the old one replaces
//! the file, and a watch on the old one would end), and only events naming
//! one of the files count, so an editor's swap and backup files beside them
//! do not start runs.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};

use notify::{Event, EventKind, RecommendedWatcher, RecursiveMode, Watcher};

use crate::error::CliError;

/// The watcher and what it watches.
pub struct Watched {
    watcher: RecommendedWatcher,
    folders: BTreeSet<PathBuf>,
    files: Arc<Mutex<BTreeSet<PathBuf>>>,
}

impl Watched {
    /// A watcher that, on a change to a watched file, sets `cancel` (the
    /// running simulation's stop flag: its result is out of date) and sends
    /// on `changed`.
    pub fn new(changed: Sender<()>, cancel: &'static AtomicBool) -> Result<Self, CliError> {
        let files: Arc<Mutex<BTreeSet<PathBuf>>> = Arc::default();
        let ours = Arc::clone(&files);
        let watcher = notify::recommended_watcher(move |event: notify::Result<Event>| {
            let Ok(event) = event else { return };
            let files = ours.lock().unwrap_or_else(|e| e.into_inner());
            if changes_contents(&event.kind) && event.paths.iter().any(|p| files.contains(p)) {
                cancel.store(true, Ordering::SeqCst);
                // The receiver only goes away when wisp stops.
                let _ = changed.send(());
            }
        })
        .map_err(|e| CliError::internal(format!("cannot watch files: {e}")))?;
        Ok(Self {
            watcher,
            folders: BTreeSet::new(),
            files,
        })
    }

    /// Watches exactly `files` from now on (and their folders). A folder
    /// that cannot be watched (it does not exist) is left out: the scene's
    /// error names the missing file, and an edit of the scene runs again.
    pub fn set(&mut self, files: &[PathBuf]) {
        let keys: BTreeSet<PathBuf> = files.iter().filter_map(|f| key(f)).collect();
        let folders: BTreeSet<PathBuf> = keys
            .iter()
            .filter_map(|k| k.parent().map(Path::to_path_buf))
            .collect();
        for gone in self.folders.difference(&folders) {
            let _ = self.watcher.unwatch(gone);
        }
        let mut watched = BTreeSet::new();
        for f in &folders {
            let ok = self.folders.contains(f)
                || self.watcher.watch(f, RecursiveMode::NonRecursive).is_ok();
            if ok {
                watched.insert(f.clone());
            }
        }
        self.folders = watched;
        *self.files.lock().unwrap_or_else(|e| e.into_inner()) = keys;
    }
}

/// `file` as watch events name it: its folder's canonical path joined with
/// its name (the file itself may be missing, or a link).
fn key(file: &Path) -> Option<PathBuf> {
    let name = file.file_name()?;
    let folder = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Some(folder.canonicalize().ok()?.join(name))
}

/// Whether an event may have changed what a file holds: written, created,
/// renamed or removed. Opening and reading (wisp's own loading) and
/// metadata alone do not count.
fn changes_contents(kind: &EventKind) -> bool {
    use notify::event::ModifyKind;
    match kind {
        EventKind::Create(_) | EventKind::Remove(_) => true,
        EventKind::Modify(ModifyKind::Metadata(_)) => false,
        EventKind::Modify(_) => true,
        // `Any`: a change of an unknown kind, which may be one.
        EventKind::Any => true,
        EventKind::Access(_) | EventKind::Other => false,
    }
}
