//! [`CacheWriter`]: the [`FrameSink`] that writes a cache directory.
//!
//! The solver thread only checks a frame and copies its slices into a
//! recycled buffer; a background thread computes the frame's statistics and
//! runs the encoders (in parallel with each other). A bounded queue between
//! the two keeps memory bounded whatever the frame count: at most
//! `queue_depth + 2` frame buffers ever exist.
//!
//! Everything goes into a hidden sibling folder, `.NAME.partial-<pid>`; the
//! manifest is written last and the folder renamed into place, so a cache
//! directory is either complete or absent.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

use rayon::prelude::*;
use wisp_core::{Frame, FrameSink, SinkError};

use crate::encoder::{
    Attributes, EncoderConfig, EncoderRegistry, FileInfo, FrameEncoder, IdEncoding, RunInfo,
};
use crate::glb::{check_lengths, position_bounds};
use crate::manifest::{
    Bounds, FormatEntry, FrameEntry, Manifest, FORMAT_NAME, FORMAT_VERSION, MANIFEST_FILE,
};
use crate::ExportError;

/// Tuning of a [`CacheWriter`]; `Default` is right for `wisp run`.
#[derive(Debug, Clone, PartialEq)]
pub struct WriterOptions {
    /// Frames that may wait between the solver and the writer thread.
    /// Larger smooths out slow disks at `48 bytes × particles` per frame.
    /// Default: 2.
    pub queue_depth: usize,
    /// Force an id encoding; `None` (the default) picks `f32` when the run's
    /// groups hold at most 2²⁴ ids, else `u16x2`.
    pub id_encoding: Option<IdEncoding>,
    /// The mesh instanced on every particle: glb frames become
    /// `EXT_mesh_gpu_instancing` nodes over it. Default: none (points).
    pub instance: Option<std::sync::Arc<crate::InstanceMesh>>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            queue_depth: 2,
            id_encoding: None,
            instance: None,
        }
    }
}

/// What a completed cache holds.
#[derive(Debug, Clone, PartialEq)]
pub struct CacheSummary {
    /// The cache directory.
    pub dir: PathBuf,
    /// The manifest as written.
    pub manifest: Manifest,
    /// Files written, manifest included.
    pub files: u64,
    /// Bytes written, manifest included.
    pub bytes: u64,
}

/// An owned copy of a frame's slices, reused from frame to frame.
type FrameBuf = crate::state::StateFrame;

/// What the solver thread sends the writer thread.
enum Job {
    Frame(FrameBuf),
    /// Write a checkpoint with this payload once the frames before it are written.
    Checkpoint(Vec<u8>),
}

/// What the writer thread starts from (nothing, or a checkpoint's state),
/// then its running state: the manifest entries and files written so far.
#[derive(Default)]
struct WorkerStart {
    frames: Vec<FrameEntry>,
    fixed_ids: Option<Vec<u32>>,
    /// The last frame's ids when they are not `fixed_ids`.
    last_ids: Vec<u32>,
    written: Vec<String>,
    /// Lengths of the written files no encoder changes later, as of the
    /// last checkpoint.
    sizes: Vec<(String, u64)>,
    /// Files written since the last checkpoint, with their encoder's index.
    pending: Vec<(String, usize)>,
    /// CRC-32 of the files written whole, by name.
    crc32: BTreeMap<String, u32>,
    files: u64,
    bytes: u64,
}

/// What the writer thread hands back when the queue closes.
struct WorkerOutput {
    encoders: Vec<Box<dyn FrameEncoder>>,
    frames: Vec<FrameEntry>,
    /// Ids of the first frame, while every frame so far has had exactly them.
    fixed_ids: Option<Vec<u32>>,
    crc32: BTreeMap<String, u32>,
    files: u64,
    bytes: u64,
    /// The frame the checkpoint in the folder continues after, if any.
    checkpoint: Option<u32>,
}

struct Worker {
    tx: Option<SyncSender<Job>>,
    recycled: Receiver<FrameBuf>,
    abort: Arc<AtomicBool>,
    handle: Option<JoinHandle<Result<WorkerOutput, ExportError>>>,
}

impl Worker {
    /// Closes the queue and waits for the thread.
    fn join(&mut self) -> Result<WorkerOutput, ExportError> {
        self.tx = None;
        let handle = self
            .handle
            .take()
            .ok_or_else(|| ExportError::WriterStopped("already joined".into()))?;
        match handle.join() {
            Ok(r) => r,
            Err(panic) => Err(ExportError::WriterStopped(
                panic
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "it panicked".into()),
            )),
        }
    }
}

/// Writes a wisp cache directory; the [`FrameSink`] for `wisp run`.
///
/// Frames must arrive numbered `run.frame_start ..= run.frame_end` in order;
/// [`FrameSink::finish`] (or [`CacheWriter::commit`]) writes the manifest and
/// moves the cache into place, replacing an older cache at that path.
/// Dropped before that (an error, a panic, an interrupted run), it removes
/// everything it wrote. It never replaces a directory that is not a wisp
/// cache (or empty).
pub struct CacheWriter {
    dir: PathBuf,
    temp: PathBuf,
    config: EncoderConfig,
    formats: BTreeMap<String, FormatEntry>,
    next_frame: u64,
    worker: Option<Worker>,
    committed: bool,
    keyframe_stats: Vec<crate::manifest::KeyframeEntry>,
    extra_files: Vec<(String, Vec<u8>)>,
    /// Leave the hidden folder in place when dropped: it holds a checkpoint
    /// that `wisp run --resume` continues from.
    keep_for_resume: bool,
}

/// A configured writer before its folder exists.
struct Prepared {
    dir: PathBuf,
    name: String,
    parent: PathBuf,
    config: EncoderConfig,
    encoders: Vec<Box<dyn FrameEncoder>>,
    entries: BTreeMap<String, FormatEntry>,
    fingerprint: String,
}

/// What [`CacheWriter::resume`] found.
pub enum Resumed {
    /// No interrupted run of this cache to continue: a fresh writer.
    Fresh(CacheWriter),
    /// A writer continuing an interrupted run after frame `frame`, and the
    /// payload of its checkpoint (see [`CacheWriter::push_checkpoint`]).
    Continue {
        /// The writer; the next frame it takes is `frame + 1`.
        writer: CacheWriter,
        /// Frames already in the cache.
        frame: u32,
        /// The caller's state at that frame.
        payload: Vec<u8>,
    },
}

impl std::fmt::Debug for CacheWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CacheWriter")
            .field("dir", &self.dir)
            .field("temp", &self.temp)
            .field("formats", &self.formats.keys().collect::<Vec<_>>())
            .field("next_frame", &self.next_frame)
            .field("committed", &self.committed)
            .finish()
    }
}

impl CacheWriter {
    /// A writer of the built-in formats (`glb`, `ply`) with default options.
    ///
    /// # Errors
    /// See [`CacheWriter::with_registry`].
    pub fn new(
        dir: impl Into<PathBuf>,
        formats: &[&str],
        attributes: Attributes,
        run: RunInfo,
    ) -> Result<Self, ExportError> {
        Self::with_registry(
            dir,
            formats,
            attributes,
            run,
            &EncoderRegistry::builtin(),
            WriterOptions::default(),
        )
    }

    /// A writer of `formats`, looked up in `registry`.
    ///
    /// Checks everything it can before the simulation starts: the run's
    /// numbers, the format names, and that `dir` is absent, empty or a wisp
    /// cache. Creates the hidden temporary folder beside `dir` (and `dir`'s
    /// parents), removing stale temporary folders of dead wisp processes.
    ///
    /// # Errors
    /// [`ExportError::UnknownFormat`], [`ExportError::InvalidInput`] for bad
    /// run numbers or a `dir` that must not be replaced, [`ExportError::File`] (`Io`).
    pub fn with_registry(
        dir: impl Into<PathBuf>,
        formats: &[&str],
        attributes: Attributes,
        run: RunInfo,
        registry: &EncoderRegistry,
        options: WriterOptions,
    ) -> Result<Self, ExportError> {
        let p = prepare(dir.into(), formats, attributes, run, registry, &options)?;
        Self::fresh(p, &options)
    }

    /// A writer of a new run: its hidden folder created empty (and stale
    /// ones of dead processes removed).
    fn fresh(p: Prepared, options: &WriterOptions) -> Result<Self, ExportError> {
        std::fs::create_dir_all(&p.parent).map_err(|e| ExportError::io(&p.parent, e))?;
        remove_stale_siblings(&p.parent, &p.name);
        let temp = p
            .parent
            .join(format!(".{}.partial-{}", p.name, std::process::id()));
        if temp.exists() {
            std::fs::remove_dir_all(&temp).map_err(|e| ExportError::io(&temp, e))?;
        }
        std::fs::create_dir(&temp).map_err(|e| ExportError::io(&temp, e))?;
        Self::start(p, temp, WorkerStart::default(), options)
    }

    /// Like [`CacheWriter::with_registry`], but continues the interrupted run
    /// of this cache when its hidden folder (left by a process that is gone)
    /// holds a checkpoint: frames after the checkpoint are deleted, the
    /// encoders pick up where they were, and the caller gets the payload to
    /// restore its own state. Without such a folder, a fresh writer.
    ///
    /// # Errors
    /// Those of [`CacheWriter::with_registry`]; [`ExportError::InvalidInput`]
    /// when the interrupted run was written with other formats, attributes or
    /// run settings; [`ExportError::File`] (`Malformed`) for a damaged checkpoint.
    pub fn resume(
        dir: impl Into<PathBuf>,
        formats: &[&str],
        attributes: Attributes,
        run: RunInfo,
        registry: &EncoderRegistry,
        options: WriterOptions,
    ) -> Result<Resumed, ExportError> {
        let mut p = prepare(dir.into(), formats, attributes, run, registry, &options)?;
        let Some(found) = resumable_sibling(&p.parent, &p.name) else {
            return Ok(Resumed::Fresh(Self::fresh(p, &options)?));
        };
        let c = crate::checkpoint::read(&found)?;
        crate::checkpoint::verify(&found, &c.sizes, &c.crc32)?;
        if c.fingerprint != p.fingerprint {
            return Err(ExportError::InvalidInput(format!(
                "{}: the interrupted run was written with other formats, attributes or \
                 scene settings; run without --resume to start over",
                found.display()
            )));
        }
        if c.encoder_states.len() != p.encoders.len() {
            return Err(ExportError::malformed(
                found.join(crate::checkpoint::CHECKPOINT_FILE),
                "encoder states do not match the formats",
            ));
        }
        let frames: Vec<FrameEntry> = c.frames.iter().map(FrameEntry::from).collect();
        let frame = frames.last().map_or(0, |f| f.frame);
        let expected = u64::from(p.config.run.frame_start) + frames.len() as u64;
        if frames.is_empty() || u64::from(frame) + 1 != expected {
            return Err(ExportError::malformed(
                found.join(crate::checkpoint::CHECKPOINT_FILE),
                "its frames do not follow the run's first frame",
            ));
        }
        let temp = p
            .parent
            .join(format!(".{}.partial-{}", p.name, std::process::id()));
        if temp.exists() {
            std::fs::remove_dir_all(&temp).map_err(|e| ExportError::io(&temp, e))?;
        }
        std::fs::rename(&found, &temp).map_err(|e| ExportError::io(&found, e))?;
        let mut keep: std::collections::BTreeSet<String> = c.written.iter().cloned().collect();
        keep.insert(crate::checkpoint::CHECKPOINT_FILE.to_string());
        for (enc, state) in p.encoders.iter_mut().zip(&c.encoder_states) {
            keep.extend(enc.restore_state(state, &temp)?);
        }
        // Frames after the checkpoint (and half-written files) go: they are
        // written again.
        for entry in std::fs::read_dir(&temp).map_err(|e| ExportError::io(&temp, e))? {
            let entry = entry.map_err(|e| ExportError::io(&temp, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if !keep.contains(&name) {
                let path = entry.path();
                let r = if path.is_dir() {
                    std::fs::remove_dir_all(&path)
                } else {
                    std::fs::remove_file(&path)
                };
                r.map_err(|e| ExportError::io(&path, e))?;
            }
        }
        let start = WorkerStart {
            frames,
            fixed_ids: c.fixed_ids,
            last_ids: c.last_ids,
            written: c.written,
            sizes: c.sizes,
            pending: Vec::new(),
            crc32: c.crc32.into_iter().collect(),
            files: c.files,
            bytes: c.bytes,
        };
        let mut writer = Self::start(p, temp, start, &options)?;
        writer.next_frame = u64::from(frame) + 1;
        Ok(Resumed::Continue {
            writer,
            frame,
            payload: c.payload,
        })
    }

    /// Starts the writer thread over the existing folder `temp`.
    fn start(
        p: Prepared,
        temp: PathBuf,
        state: WorkerStart,
        options: &WriterOptions,
    ) -> Result<Self, ExportError> {
        let worker = match spawn_worker(
            p.encoders,
            temp.clone(),
            options.queue_depth,
            state,
            p.fingerprint,
        ) {
            Ok(w) => w,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&temp);
                return Err(e);
            }
        };
        Ok(Self {
            dir: p.dir,
            temp,
            next_frame: u64::from(p.config.run.frame_start),
            config: p.config,
            formats: p.entries,
            worker: Some(worker),
            committed: false,
            keyframe_stats: Vec::new(),
            extra_files: Vec::new(),
            keep_for_resume: false,
        })
    }

    /// The final cache directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The hidden folder frames are written into until [`CacheWriter::commit`].
    pub fn temp_dir(&self) -> &Path {
        &self.temp
    }

    /// The id encoding glb frames use.
    pub fn id_encoding(&self) -> IdEncoding {
        self.config.id_encoding
    }

    /// Queues one frame for writing.
    ///
    /// # Errors
    /// [`ExportError::InvalidInput`] for a frame out of order or past
    /// `frame_end`, or with slices of different lengths; the writer thread's
    /// error (a bad position, a full disk, ...) once it has stopped on one.
    pub fn push(&mut self, frame: &Frame<'_>) -> Result<(), ExportError> {
        let worker = self.worker.as_mut().ok_or_else(|| {
            ExportError::InvalidInput("frame written after the cache was finished".into())
        })?;
        check_lengths(frame)?;
        if !frame.time.is_finite() {
            return Err(ExportError::InvalidInput(format!(
                "frame {}: time {} is not a finite number",
                frame.number, frame.time
            )));
        }
        let run = &self.config.run;
        if u64::from(frame.number) != self.next_frame || frame.number > run.frame_end {
            return Err(ExportError::InvalidInput(format!(
                "frame {} arrived, expected frame {} (the cache holds frames {}..={})",
                frame.number, self.next_frame, run.frame_start, run.frame_end
            )));
        }
        let mut buf = worker.recycled.try_recv().unwrap_or_default();
        buf.fill(frame);
        self.send(Job::Frame(buf))?;
        self.next_frame += 1;
        Ok(())
    }

    /// Queues a checkpoint after the frames pushed so far: once they are on
    /// disk, the writer thread stores `payload` (the caller's state) with
    /// its own in the hidden folder, replacing the previous checkpoint.
    /// [`CacheWriter::resume`] continues from it after an interruption.
    ///
    /// # Errors
    /// The writer thread's error once it has stopped on one.
    pub fn push_checkpoint(&mut self, payload: Vec<u8>) -> Result<(), ExportError> {
        self.send(Job::Checkpoint(payload))
    }

    fn send(&mut self, job: Job) -> Result<(), ExportError> {
        let worker = self.worker.as_mut().ok_or_else(|| {
            ExportError::InvalidInput("frame written after the cache was finished".into())
        })?;
        let sent = worker.tx.as_ref().is_some_and(|tx| tx.send(job).is_ok());
        if !sent {
            // The thread stopped: its result says why.
            let out = worker.join();
            self.worker = None;
            return Err(match out {
                Err(e) => e,
                Ok(_) => ExportError::WriterStopped("it stopped taking frames".into()),
            });
        }
        Ok(())
    }

    /// After an interruption: let the writer thread finish what is queued
    /// and, when the hidden folder holds a checkpoint, keep it for
    /// [`CacheWriter::resume`] instead of deleting it. Returns the frame the
    /// checkpoint continues after, or `None` (the folder is then removed
    /// when the writer is dropped, as always).
    pub fn keep_for_resume(&mut self) -> Option<u32> {
        let frame = self.worker.take()?.join().ok()?.checkpoint?;
        self.keep_for_resume = true;
        Some(frame)
    }

    /// Per-keyframe statistics for the manifest's `keyframes` list; call
    /// before [`CacheWriter::commit`].
    pub fn set_keyframe_stats(&mut self, stats: Vec<crate::manifest::KeyframeEntry>) {
        self.keyframe_stats = stats;
    }

    /// A file to write beside the frames at [`CacheWriter::commit`] (before
    /// the manifest), such as a shard's `shard.json`.
    ///
    /// # Errors
    /// [`ExportError::InvalidInput`] for a name that is not a plain file
    /// name, or the manifest's.
    pub fn add_file(&mut self, name: &str, bytes: Vec<u8>) -> Result<(), ExportError> {
        if name.is_empty()
            || name == MANIFEST_FILE
            || name.starts_with('.')
            || name.contains(['/', '\\'])
        {
            return Err(ExportError::InvalidInput(format!(
                "\"{name}\" is not a plain file name for a cache"
            )));
        }
        self.extra_files.push((name.to_string(), bytes));
        Ok(())
    }

    /// Waits for every frame to be written, writes `manifest.json` and moves
    /// the cache into place (an older cache there is moved aside, then deleted).
    ///
    /// # Errors
    /// [`ExportError::InvalidInput`] when frames are missing, or the writer's
    /// or the file system's error; the temporary folder is removed when the
    /// writer is dropped.
    pub fn commit(&mut self) -> Result<CacheSummary, ExportError> {
        let mut worker = self.worker.take().ok_or_else(|| {
            ExportError::InvalidInput("the cache was already finished (or failed)".into())
        })?;
        let run = &self.config.run;
        let out = worker.join()?;
        if self.next_frame != u64::from(run.frame_end) + 1 {
            return Err(ExportError::InvalidInput(format!(
                "only frames {}..{} of {}..={} were written",
                run.frame_start, self.next_frame, run.frame_start, run.frame_end
            )));
        }
        let WorkerOutput {
            mut encoders,
            frames,
            fixed_ids,
            mut crc32,
            mut files,
            mut bytes,
            ..
        } = out;
        let mut written = |f: &FileInfo, crc32: &mut BTreeMap<String, u32>| {
            files += 1;
            bytes += f.bytes;
            if let Some(name) = f.path.file_name() {
                note_crc(crc32, &name.to_string_lossy(), f.crc32);
            }
        };
        for enc in &mut encoders {
            for f in enc.finish(&self.temp)? {
                written(&f, &mut crc32);
            }
        }
        for (name, content) in std::mem::take(&mut self.extra_files) {
            let info = crate::encoder::write_file(&self.temp, &name, &content)?;
            written(&info, &mut crc32);
        }
        let mut manifest = self.manifest(frames, fixed_ids.is_some());
        let checkpoint = self.temp.join(crate::checkpoint::CHECKPOINT_FILE);
        if checkpoint.exists() {
            std::fs::remove_file(&checkpoint).map_err(|e| ExportError::io(&checkpoint, e))?;
        }
        manifest.files = crate::replace::entry_names(&self.temp)?;
        crc32.retain(|name, _| manifest.files.binary_search(name).is_ok());
        // Files no encoder hashed as it wrote them (pc2, patched at the end;
        // OpenVDB's own writes): read back once, so every file has its CRC.
        for name in &manifest.files {
            let path = self.temp.join(name);
            if !crc32.contains_key(name) && path.is_file() {
                let crc =
                    crate::checkpoint::file_crc32(&path).map_err(|e| ExportError::io(&path, e))?;
                crc32.insert(name.clone(), crc);
            }
        }
        manifest.crc32 = crc32;
        let text = manifest.to_json()?;
        let info = crate::encoder::write_file(&self.temp, MANIFEST_FILE, text.as_bytes())?;
        files += 1;
        bytes += info.bytes;
        install(&self.temp, &self.dir)?;
        self.committed = true;
        Ok(CacheSummary {
            dir: self.dir.clone(),
            manifest,
            files,
            bytes,
        })
    }
}

impl CacheWriter {
    /// The manifest of the frames written, without its `files` and `crc32`.
    fn manifest(&mut self, frames: Vec<FrameEntry>, fixed_count: bool) -> Manifest {
        let run = &self.config.run;
        let particle_count = frames.iter().map(|f| f.count).max().unwrap_or(0);
        let bounds = frames.iter().filter_map(|f| f.bounds).reduce(Bounds::union);
        Manifest {
            format: FORMAT_NAME.into(),
            format_version: FORMAT_VERSION,
            wisp_version: run.wisp_version.clone(),
            scene: run.scene.clone(),
            scene_hash: run.scene_hash.clone(),
            seed: run.seed,
            fps: run.fps,
            substeps: run.substeps,
            frame_start: run.frame_start,
            frame_end: run.frame_end,
            particle_count,
            fixed_count,
            up_axis: "+Y".into(),
            units: "m".into(),
            groups: run.groups.clone(),
            attributes: self.config.attribute_entries(),
            formats: self.formats.clone(),
            frames,
            bounds,
            target_bounds: run.target_bounds,
            floor: run.floor,
            keyframes: std::mem::take(&mut self.keyframe_stats),
            files: Vec::new(),
            crc32: BTreeMap::new(),
        }
    }
}

/// Records the CRC of file `name` (rewritten files keep their last); a file
/// rewritten without one has none.
fn note_crc(map: &mut BTreeMap<String, u32>, name: &str, crc: Option<u32>) {
    match crc {
        Some(c) => {
            map.insert(name.to_string(), c);
        }
        None => {
            map.remove(name);
        }
    }
}

impl FrameSink for CacheWriter {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError> {
        Ok(self.push(frame)?)
    }

    fn finish(&mut self) -> Result<(), SinkError> {
        self.commit()?;
        Ok(())
    }
}

impl Drop for CacheWriter {
    fn drop(&mut self) {
        if let Some(mut w) = self.worker.take() {
            w.abort.store(true, Ordering::Relaxed);
            let _ = w.join();
        }
        if !self.committed && !self.keep_for_resume {
            let _ = std::fs::remove_dir_all(&self.temp);
        }
    }
}

/// Checks everything that can be checked before a folder is touched: the
/// run's numbers, the formats, that `dir` may be replaced.
fn prepare(
    dir: PathBuf,
    formats: &[&str],
    attributes: Attributes,
    run: RunInfo,
    registry: &EncoderRegistry,
    options: &WriterOptions,
) -> Result<Prepared, ExportError> {
    check_run(&run)?;
    if formats.is_empty() {
        return Err(ExportError::InvalidInput(
            "no output format asked for".into(),
        ));
    }
    let id_encoding = options
        .id_encoding
        .unwrap_or_else(|| IdEncoding::for_id_limit(run.id_limit()));
    let config = EncoderConfig {
        attributes,
        id_encoding,
        run,
        instance: options.instance.clone(),
    };
    let mut encoders = Vec::with_capacity(formats.len());
    let mut entries = BTreeMap::new();
    let mut patterns = BTreeMap::new();
    for &name in formats {
        if entries.contains_key(name) {
            return Err(ExportError::InvalidInput(format!(
                "output format \"{name}\" is asked for twice"
            )));
        }
        let enc = registry.create(name, &config)?;
        let entry = enc.manifest_entry();
        if entry.file_name(config.run.frame_start).is_none()
            || entry.pattern.contains(['/', '\\'])
            || entry.pattern.starts_with('.')
        {
            return Err(ExportError::InvalidInput(format!(
                "format \"{name}\": file pattern \"{}\" must be a plain file name with one %d",
                entry.pattern
            )));
        }
        if let Some(other) = patterns.insert(entry.pattern.clone(), name.to_string()) {
            return Err(ExportError::InvalidInput(format!(
                "formats \"{other}\" and \"{name}\" both write \"{}\"",
                entry.pattern
            )));
        }
        entries.insert(name.to_string(), entry);
        encoders.push(enc);
    }
    let name = dir
        .file_name()
        .ok_or_else(|| {
            ExportError::InvalidInput(format!(
                "{}: the output path must name a folder",
                dir.display()
            ))
        })?
        .to_string_lossy()
        .into_owned();
    crate::replace::check_replaceable(&dir)?;
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let fingerprint = format!("{formats:?} {:?}", config);
    Ok(Prepared {
        dir,
        name,
        parent,
        config,
        encoders,
        entries,
        fingerprint,
    })
}

/// The hidden folder of an interrupted run of cache `name` in `parent` that
/// holds a checkpoint and whose process is gone; the newest if several.
fn resumable_sibling(parent: &Path, name: &str) -> Option<PathBuf> {
    let entries = std::fs::read_dir(parent).ok()?;
    let mut best: Option<(std::time::SystemTime, PathBuf)> = None;
    for entry in entries.flatten() {
        let file = entry.file_name();
        let file = file.to_string_lossy();
        let Some(pid) = file
            .strip_prefix(&format!(".{name}.partial-"))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let alive = pid == std::process::id() || process_alive(pid);
        let checkpoint = entry.path().join(crate::checkpoint::CHECKPOINT_FILE);
        let Ok(meta) = std::fs::metadata(&checkpoint) else {
            continue;
        };
        if alive {
            continue;
        }
        let time = meta.modified().unwrap_or(std::time::UNIX_EPOCH);
        if best.as_ref().is_none_or(|(t, _)| time > *t) {
            best = Some((time, entry.path()));
        }
    }
    best.map(|(_, p)| p)
}

/// Whether process `pid` still runs. A zombie (killed, not yet reaped) does
/// not; without `/proc` every process is assumed alive, so that nothing of
/// a running wisp is ever taken.
fn process_alive(pid: u32) -> bool {
    if !Path::new("/proc/self").exists() {
        return true;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the parenthesised command name.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.trim_start().chars().next())
            .is_none_or(|state| state != 'Z'),
        Err(_) => false,
    }
}

fn check_run(run: &RunInfo) -> Result<(), ExportError> {
    let bad = |m: String| Err(ExportError::InvalidInput(m));
    if !(run.fps.is_finite() && run.fps > 0.0) {
        return bad(format!("fps must be a positive number, got {}", run.fps));
    }
    if run.substeps == 0 {
        return bad("substeps must be at least 1".into());
    }
    if run.frame_end < run.frame_start {
        return bad(format!(
            "frame_end {} is before frame_start {}",
            run.frame_end, run.frame_start
        ));
    }
    Ok(())
}

/// Removes `.NAME.partial-PID` and `.NAME.old-PID` folders left by wisp
/// processes that no longer run (killed before they could clean up). Only
/// where liveness can be checked (`/proc`); best effort.
fn remove_stale_siblings(parent: &Path, name: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let file = file.to_string_lossy();
        let Some(rest) = file.strip_prefix(&format!(".{name}.")) else {
            continue;
        };
        let pid = rest
            .strip_prefix("partial-")
            .or_else(|| rest.strip_prefix("old-"))
            .and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid {
            if pid != std::process::id() && !process_alive(pid) {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
    }
}

/// Moves `temp` to `dir`; an existing `dir` is moved aside first and deleted
/// after, and put back if the move fails.
fn install(temp: &Path, dir: &Path) -> Result<(), ExportError> {
    crate::replace::check_replaceable(dir)?;
    if std::fs::symlink_metadata(dir).is_err() {
        return std::fs::rename(temp, dir).map_err(|e| ExportError::io(dir, e));
    }
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let old = temp.with_file_name(format!(".{name}.old-{}", std::process::id()));
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| ExportError::io(&old, e))?;
    }
    std::fs::rename(dir, &old).map_err(|e| ExportError::io(dir, e))?;
    if let Err(e) = std::fs::rename(temp, dir) {
        let _ = std::fs::rename(&old, dir);
        return Err(ExportError::io(dir, e));
    }
    // The new cache is in place; a failure to delete the old one only leaves
    // a hidden folder that the next run removes.
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

fn spawn_worker(
    encoders: Vec<Box<dyn FrameEncoder>>,
    dir: PathBuf,
    queue_depth: usize,
    start: WorkerStart,
    fingerprint: String,
) -> Result<Worker, ExportError> {
    let (tx, rx) = sync_channel::<Job>(queue_depth);
    // One slot per buffer that can be in flight, so returning one never blocks.
    let (back_tx, back_rx) = sync_channel::<FrameBuf>(queue_depth + 2);
    let abort = Arc::new(AtomicBool::new(false));
    let stop = abort.clone();
    let handle = std::thread::Builder::new()
        .name("wisp-cache-writer".into())
        .spawn(move || run_worker(encoders, &dir, &rx, &back_tx, &stop, start, &fingerprint));
    let handle = handle.map_err(|e| {
        ExportError::WriterStopped(format!("the writer thread could not start: {e}"))
    })?;
    Ok(Worker {
        tx: Some(tx),
        recycled: back_rx,
        abort,
        handle: Some(handle),
    })
}

fn run_worker(
    mut encoders: Vec<Box<dyn FrameEncoder>>,
    dir: &Path,
    rx: &Receiver<Job>,
    back: &SyncSender<FrameBuf>,
    abort: &AtomicBool,
    start: WorkerStart,
    fingerprint: &str,
) -> Result<WorkerOutput, ExportError> {
    let mut s = start;
    let mut first = s.frames.is_empty();
    // A resumed run's folder holds the checkpoint it resumed from.
    let mut checkpoint = s.frames.last().map(|f| f.frame);
    while let Ok(job) = rx.recv() {
        if abort.load(Ordering::Relaxed) {
            break;
        }
        let buf = match job {
            Job::Frame(buf) => buf,
            Job::Checkpoint(payload) => {
                save_checkpoint(&mut encoders, dir, fingerprint, &mut s, payload)?;
                checkpoint = s.frames.last().map(|f| f.frame);
                continue;
            }
        };
        let frame = buf.frame();
        let mut entry = frame_entry(&frame)?;
        let last = s.fixed_ids.as_deref().unwrap_or(&s.last_ids);
        (entry.births, entry.deaths) = births_and_deaths(last, frame.id);
        if first {
            first = false;
            // Fixed-count caches store particles in increasing id order.
            if frame.id.windows(2).all(|w| w[0] < w[1]) {
                s.fixed_ids = Some(frame.id.to_vec());
            }
        } else if s.fixed_ids.as_deref().is_some_and(|ids| ids != frame.id) {
            s.fixed_ids = None;
        }
        if s.fixed_ids.is_none() {
            s.last_ids.clear();
            s.last_ids.extend_from_slice(frame.id);
        }
        s.frames.push(entry);
        encode_frame(&mut encoders, &frame, dir, &mut s)?;
        let _ = back.try_send(buf);
    }
    Ok(WorkerOutput {
        encoders,
        frames: s.frames,
        fixed_ids: s.fixed_ids,
        crc32: s.crc32,
        files: s.files,
        bytes: s.bytes,
        checkpoint,
    })
}

/// Writes `checkpoint.wisp`: the writer's state `s`, each encoder's and the
/// caller's `payload`.
fn save_checkpoint(
    encoders: &mut [Box<dyn FrameEncoder>],
    dir: &Path,
    fingerprint: &str,
    s: &mut WorkerStart,
    payload: Vec<u8>,
) -> Result<(), ExportError> {
    let encoder_states = encoders
        .iter_mut()
        .map(|e| e.save_state())
        .collect::<Result<Vec<_>, _>>()?;
    let pending = std::mem::take(&mut s.pending);
    crate::checkpoint::sync_files(dir, &pending, &encoder_states, &mut s.sizes)?;
    crate::checkpoint::write(
        dir,
        &crate::checkpoint::Checkpoint {
            fingerprint: fingerprint.to_string(),
            frames: s.frames.iter().map(Into::into).collect(),
            fixed_ids: s.fixed_ids.clone(),
            last_ids: s.last_ids.clone(),
            written: s.written.clone(),
            sizes: s.sizes.clone(),
            crc32: s.crc32.iter().map(|(n, c)| (n.clone(), *c)).collect(),
            files: s.files,
            bytes: s.bytes,
            encoder_states,
            payload,
        },
    )
}

/// The manifest entry of `frame`: its count and bounds (an error naming the
/// first non-finite position).
fn frame_entry(frame: &Frame<'_>) -> Result<FrameEntry, ExportError> {
    let bounds = position_bounds(frame)?.map(|(lo, hi)| Bounds {
        min: lo.to_array(),
        max: hi.to_array(),
    });
    let count = u32::try_from(frame.len()).map_err(|_| {
        ExportError::InvalidInput(format!(
            "frame {}: {} particles is more than a cache holds (2^32 - 1)",
            frame.number,
            frame.len()
        ))
    })?;
    Ok(FrameEntry {
        frame: frame.number,
        time: frame.time,
        count,
        births: 0,
        deaths: 0,
        bounds,
    })
}

/// How many of `now`'s ids are not in `last` (births) and of `last`'s are
/// not in `now` (deaths): a merge walk when both ascend (wisp's frames do),
/// else a hash set.
fn births_and_deaths(last: &[u32], now: &[u32]) -> (u32, u32) {
    let ascending = |ids: &[u32]| ids.windows(2).all(|w| w[0] < w[1]);
    let common = if ascending(last) && ascending(now) {
        let (mut i, mut j, mut common) = (0, 0, 0usize);
        while i < last.len() && j < now.len() {
            match last[i].cmp(&now[j]) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => (i, j, common) = (i + 1, j + 1, common + 1),
            }
        }
        common
    } else {
        let set: std::collections::HashSet<u32> = last.iter().copied().collect();
        now.iter().filter(|id| set.contains(id)).count()
    };
    ((now.len() - common) as u32, (last.len() - common) as u32)
}

/// Encodes `frame` with every encoder and records the files in `s`. Each
/// encoder is sequential in frames; different formats run in parallel.
/// Errors are reported in format order, whatever finished first.
fn encode_frame(
    encoders: &mut [Box<dyn FrameEncoder>],
    frame: &Frame<'_>,
    dir: &Path,
    s: &mut WorkerStart,
) -> Result<(), ExportError> {
    let results: Vec<Result<Vec<FileInfo>, ExportError>> = encoders
        .par_iter_mut()
        .map(|e| e.encode(frame, dir))
        .collect();
    for (encoder, r) in results.into_iter().enumerate() {
        for f in r? {
            s.files += 1;
            s.bytes += f.bytes;
            if let Some(name) = f.path.file_name() {
                let name = name.to_string_lossy().into_owned();
                note_crc(&mut s.crc32, &name, f.crc32);
                s.pending.push((name.clone(), encoder));
                s.written.push(name);
            }
        }
    }
    Ok(())
}
