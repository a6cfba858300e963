//! `farm.json`, the work folder's plan: what was submitted (scene, shards,
//! formats, renders) and every submission's job ids, and where each stage's
//! files live in the work folder.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::args::FarmEngine;
use super::user_io;
use crate::error::CliError;

/// The work folder's plan file.
pub(super) const PLAN_FILE: &str = "farm.json";
/// Version of `farm.json`.
pub(super) const PLAN_VERSION: u32 = 1;

/// What the render jobs do.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub(super) struct RenderPlan {
    pub(super) engine: FarmEngine,
    pub(super) first: u32,
    pub(super) last: u32,
    pub(super) frames_per_task: u32,
    pub(super) size: [u32; 2],
}

impl RenderPlan {
    /// Number of render array tasks.
    pub(super) fn tasks(&self) -> u32 {
        (self.last - self.first) / self.frames_per_task + 1
    }

    /// The frames of render task `k`.
    pub(super) fn frames_of(&self, k: u32) -> (u32, u32) {
        let a = self.first + k * self.frames_per_task;
        (a, (a + self.frames_per_task - 1).min(self.last))
    }
}

/// One `sbatch` of a stage: its job id and the array tasks it ran.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub(super) struct StageJob {
    pub(super) job: String,
    /// Array task ids (empty for the merge, which is not an array).
    pub(super) tasks: Vec<u32>,
}

/// One submission: the first, or a retry.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub(super) struct Submission {
    pub(super) shards: Option<StageJob>,
    pub(super) merge: Option<StageJob>,
    pub(super) render: Option<StageJob>,
}

/// `farm.json`: enough to rewrite nothing and resubmit anything.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub(super) struct Plan {
    pub(super) farm: u32,
    pub(super) scene: PathBuf,
    pub(super) workdir: PathBuf,
    pub(super) wisp: PathBuf,
    pub(super) shards: u32,
    pub(super) formats: Vec<String>,
    pub(super) render: Option<RenderPlan>,
    pub(super) submissions: Vec<Submission>,
}

impl Plan {
    pub(super) fn script(&self, stage: &str) -> PathBuf {
        self.workdir.join("scripts").join(format!("{stage}.sbatch"))
    }
    pub(super) fn shard_dir(&self, i: u32) -> PathBuf {
        self.workdir
            .join("shards")
            .join(format!("shard-{i}-of-{}", self.shards))
    }
    pub(super) fn status_file(&self, name: &str) -> PathBuf {
        self.workdir.join("status").join(format!("{name}.exit"))
    }
    pub(super) fn cache_dir(&self) -> PathBuf {
        self.workdir.join("cache")
    }
    pub(super) fn render_dir(&self) -> PathBuf {
        self.workdir.join("render")
    }
}

/// The formats every job writes: the scene's unless given, plus what the renderer reads.
pub(super) fn resolve_formats(
    given: Option<&[String]>,
    scene: &[String],
    render: Option<FarmEngine>,
) -> Result<Vec<String>, CliError> {
    let mut formats: Vec<String> = match given {
        Some(list) => list
            .iter()
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect(),
        None => scene.to_vec(),
    };
    if formats.is_empty() {
        return Err(CliError::user("--format: at least one format is needed"));
    }
    let (needs, label): (&[&str], &str) = match render {
        Some(FarmEngine::Povray) => (&["pov", "pov-blob", "pov-smoke"], "pov"),
        Some(FarmEngine::Blender) => (&["glb"], "glb"),
        None => (&[], ""),
    };
    if !needs.is_empty() && !formats.iter().any(|f| needs.contains(&f.as_str())) {
        if given.is_some() {
            return Err(CliError::user(format!(
                "--format {}: --render {} needs {label} frames; add {label} to --format",
                formats.join(","),
                render.map(FarmEngine::name).unwrap_or_default()
            )));
        }
        formats.push(label.to_string());
    }
    Ok(formats)
}

pub(super) fn read_plan(workdir: &Path) -> Result<Plan, CliError> {
    let path = workdir.join(PLAN_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            CliError::user(format!(
                "{}: no {PLAN_FILE}: not the work folder of a wisp farm submission",
                workdir.display()
            ))
        } else {
            user_io(&path, e)
        }
    })?;
    let plan: Plan = serde_json::from_str(&text)
        .map_err(|e| CliError::user(format!("{}: {e}", path.display())))?;
    if plan.farm != PLAN_VERSION {
        return Err(CliError::user(format!(
            "{}: farm: version {} is not supported (expected {PLAN_VERSION})",
            path.display(),
            plan.farm
        )));
    }
    Ok(plan)
}

pub(super) fn write_plan(plan: &Plan) -> Result<(), CliError> {
    let path = plan.workdir.join(PLAN_FILE);
    let tmp = plan.workdir.join(format!(".{PLAN_FILE}.tmp"));
    let text = serde_json::to_string_pretty(plan)
        .map_err(|e| CliError::internal(format!("serialising {PLAN_FILE}: {e}")))?;
    // Errors name the temporary file, or the plan when the rename fails.
    let mut file =
        wisp_io::AtomicFile::with_temp(&path, tmp).map_err(|e| CliError::user(e.to_string()))?;
    file.write_all((text + "\n").as_bytes())
        .map_err(|e| CliError::user(e.to_string()))?;
    file.commit(wisp_io::Durability::Rename)
        .map_err(|e| CliError::user(e.to_string()))
}
