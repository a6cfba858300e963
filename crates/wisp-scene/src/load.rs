//! Reading a scene file: text, hash, parse and validation, and the settings
//! derived from where the file is.

use crate::error::{ErrorKind, Location, SceneError};
use crate::types::{Attribute, Format, Scene};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use wisp_core::SimError;

/// A parsed and validated scene with what is needed to resolve its paths and
/// locate its errors.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    /// The scene.
    pub scene: Scene,
    /// The scene file as given.
    pub file: PathBuf,
    /// The folder relative paths in the scene resolve against (`.` for a bare file name).
    pub folder: PathBuf,
    /// The file's text, for locating errors found after parsing.
    pub text: String,
    /// `sha256:<hex>` of the file's bytes.
    pub scene_hash: String,
    /// Warnings found while building shapes (an open mesh whose winding
    /// number is ambiguous), one line each, in the order found, without
    /// repeats: see [`crate::build_warnings`].
    pub(crate) notes: Arc<Mutex<Vec<String>>>,
    /// Every file [`LoadedScene::readable`] resolved, in first-read order
    /// without repeats: see [`LoadedScene::referenced_files`].
    reads: Arc<Mutex<Vec<PathBuf>>>,
}

/// The mesh of instanced glb frames, read from the scene's `output.instance`.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceGeometry {
    /// `quad`, or the mesh file's name.
    pub name: String,
    /// The mesh's triangles (corners), `None` for the built-in quad.
    pub triangles: Option<Vec<[glam::Vec3; 3]>>,
    /// Instance size per metre of radius.
    pub scale: f32,
}

/// Where and what a run writes, with the folder resolved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputSettings {
    /// Cache formats, in the scene's order.
    pub formats: Vec<Format>,
    /// Cache folder: `output.dir` against the scene's folder, or the scene
    /// file's name without extension beside it.
    pub dir: PathBuf,
    /// Attributes written beside position and colour, in the scene's order
    /// (`orientation` added last when the scene instances a mesh).
    pub attributes: Vec<Attribute>,
}

/// Read, parse and validate a scene file. A missing or unreadable file is a
/// [`SceneError::Read`] naming it.
pub fn load(path: &Path) -> Result<LoadedScene, SceneError> {
    let bytes =
        wisp_io::input::read_regular(path, wisp_io::input::MAX_SCENE_BYTES).map_err(|source| {
            SceneError::Read {
                file: path.to_path_buf(),
                source,
            }
        })?;
    LoadedScene::from_bytes(bytes, path)
}

impl LoadedScene {
    /// Parse and validate a scene from its bytes, as if read from `file`
    /// (which names it in errors and anchors its relative paths).
    pub fn from_bytes(bytes: Vec<u8>, file: &Path) -> Result<Self, SceneError> {
        let scene_hash = format!("sha256:{:x}", Sha256::digest(&bytes));
        let text = String::from_utf8(bytes).map_err(|e| {
            let valid = e.utf8_error().valid_up_to();
            let prefix = String::from_utf8_lossy(&e.as_bytes()[..valid]).into_owned();
            let (line, column) = crate::span::line_col(&prefix, valid);
            SceneError::At {
                file: file.to_path_buf(),
                at: Location {
                    path: String::new(),
                    line: Some(line),
                    column: Some(column),
                },
                kind: ErrorKind::Syntax,
                message: "the file is not UTF-8 text".into(),
            }
        })?;
        let scene = crate::parse(&text, file)?;
        crate::validate(&scene).map_err(|e| e.locate(file, &text))?;
        let folder = match file.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        Ok(LoadedScene {
            scene,
            file: file.to_path_buf(),
            folder,
            text,
            scene_hash,
            notes: Arc::default(),
            reads: Arc::default(),
        })
    }

    /// A path from the scene, resolved against the scene file's folder
    /// (absolute paths stay as they are).
    pub fn resolve(&self, path: &Path) -> PathBuf {
        self.folder.join(path)
    }

    /// The path of a file the scene names at `at`, resolved like
    /// [`LoadedScene::resolve`], for reading: unless the scene sets
    /// `allow_outside_paths`, a symbolic link must lead to a file inside the
    /// scene's folder, as the path itself must.
    ///
    /// # Errors
    /// A [`SceneError`] at `at` naming where the link leads.
    pub fn readable(&self, at: &str, path: &Path) -> Result<PathBuf, SceneError> {
        let resolved = self.resolve(path);
        self.record_read(&resolved);
        if self.scene.allow_outside_paths {
            return Ok(resolved);
        }
        match crate::paths::link_escape(&self.folder, &resolved) {
            None => Ok(resolved),
            Some(real) => Err(SceneError::at(
                at,
                ErrorKind::Reference,
                format!(
                    "{}: is a link to {}, outside the scene's folder; scenes read only inside \
                     their folder unless they set \"allow_outside_paths\": true",
                    resolved.display(),
                    real.display()
                ),
            )),
        }
    }

    /// The files the scene references that building it (and
    /// [`LoadedScene::instance`]) went to read so far, resolved as read, in
    /// first-read order: target, mesh, image, font and points files,
    /// including one found missing. Files a mesh names beside itself (an
    /// OBJ's `.mtl`, a glTF's buffers) lie in that file's folder. `wisp
    /// watch` re-simulates when one of them changes.
    pub fn referenced_files(&self) -> Vec<PathBuf> {
        let reads = self.reads.lock().unwrap_or_else(|e| e.into_inner());
        reads.clone()
    }

    fn record_read(&self, path: &Path) {
        // A poisoned lock only means another thread panicked mid-push.
        let mut reads = self.reads.lock().unwrap_or_else(|e| e.into_inner());
        if !reads.iter().any(|p| p == path) {
            reads.push(path.to_path_buf());
        }
    }

    /// The output settings with the cache folder resolved.
    pub fn output(&self) -> OutputSettings {
        let o = &self.scene.output;
        let dir = match &o.dir {
            Some(d) => self.resolve(d),
            None => {
                let stem = self
                    .file
                    .file_stem()
                    .map(PathBuf::from)
                    .unwrap_or_else(|| PathBuf::from("wisp-cache"));
                self.folder.join(stem)
            }
        };
        let mut attributes = o.attributes.clone();
        if o.instance.is_some() && !attributes.contains(&Attribute::Orientation) {
            attributes.push(Attribute::Orientation);
        }
        OutputSettings {
            formats: o.formats.clone(),
            dir,
            attributes,
        }
    }

    /// The mesh `output.instance` names, read: `None` without one. Errors are
    /// located at `output.instance` and name the file.
    pub fn instance(&self) -> Result<Option<InstanceGeometry>, SceneError> {
        let Some(i) = &self.scene.output.instance else {
            return Ok(None);
        };
        let (name, triangles) = if i.is_quad() {
            ("quad".to_string(), None)
        } else {
            let at = "output.instance.mesh";
            let m = crate::shapes::mesh(self, at, &i.mesh, 1.0, [0.0; 3])?;
            let corners = |t: &[u32; 3]| t.map(|k| m.positions[k as usize]);
            let name = i.mesh.file_name().unwrap_or_default().to_string_lossy();
            (
                name.into_owned(),
                Some(m.triangles.iter().map(corners).collect()),
            )
        };
        Ok(Some(InstanceGeometry {
            name,
            triangles,
            scale: i.scale,
        }))
    }

    /// Give an error found at a JSON path this scene's file name, line and column.
    pub fn locate(&self, error: SceneError) -> SceneError {
        error.locate(&self.file, &self.text)
    }

    /// Map a solver error back to the place in the scene it comes from: keyframe
    /// errors carry the keyframe's JSON path as their label. `None` for errors
    /// that are not about the scene (a failing frame sink).
    pub fn locate_sim_error(&self, error: &SimError) -> Option<SceneError> {
        let e = match error {
            SimError::Keyframe { label, message } => {
                SceneError::invalid(label.clone(), message.clone())
            }
            SimError::Timing(message) => SceneError::invalid("", message.clone()),
            // The writers refuse infinite and NaN positions: the scene
            // overflowed, most likely through the field that carries
            // particles farthest (a user error, not an internal one).
            SimError::Sink { source, .. } if source.to_string().contains("non-finite") => {
                let s = &self.scene;
                let timing = wisp_core::Timing {
                    fps: s.fps,
                    substeps: s.substeps,
                    frames: s.frames,
                };
                crate::reach::overflow_error(s, timing, &source.to_string())
            }
            SimError::Sink { .. }
            | SimError::Shard(_)
            | SimError::Checkpoint(_)
            | SimError::Stopped => return None,
        };
        Some(self.locate(e))
    }

    /// Keep a one-line warning for [`crate::build_warnings`] (once).
    pub(crate) fn note(&self, line: String) {
        // A poisoned lock only means another thread panicked mid-push.
        let mut notes = self.notes.lock().unwrap_or_else(|e| e.into_inner());
        if !notes.contains(&line) {
            notes.push(line);
        }
    }

    /// Build the simulation: see [`crate::build`].
    pub fn build(&self) -> Result<wisp_core::SimSpec, SceneError> {
        crate::build(self)
    }
}
