//! The arguments of `wisp farm`: a new submission, or `status` / `retry`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::args::{parse_frames, parse_render_size};

/// Arguments of `wisp farm`: a submission, or one of its subcommands.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct FarmArgs {
    /// `status` or `retry` of an earlier submission.
    #[command(subcommand)]
    pub action: Option<FarmAction>,
    /// A new submission.
    #[command(flatten)]
    pub submit: SubmitArgs,
}

/// Subcommands of `wisp farm`.
#[derive(clap::Subcommand)]
pub enum FarmAction {
    /// What ran, what failed (exit code, log) and what waits.
    #[command(after_help = "Example:\n  wisp farm status samples/letter_s.farm")]
    Status {
        /// The work folder of a `wisp farm` submission.
        workdir: PathBuf,
        /// Print the status as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Resubmit only the tasks that did not finish, then the merge and render after them.
    #[command(after_help = "Example:\n  wisp farm retry samples/letter_s.farm")]
    Retry {
        /// The work folder of a `wisp farm` submission.
        workdir: PathBuf,
        /// Print the sbatch commands instead of running them.
        #[arg(long)]
        dry_run: bool,
    },
}

/// Which renderer the render jobs run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FarmEngine {
    /// POV-Ray on the cache's pov frames (adds `pov` to the formats).
    Povray,
    /// Blender's Cycles through the wisp addon (needs `glb` frames).
    Blender,
}

impl FarmEngine {
    pub(super) fn name(self) -> &'static str {
        match self {
            FarmEngine::Povray => "povray",
            FarmEngine::Blender => "blender",
        }
    }
}

/// Options of a new submission.
#[derive(clap::Args)]
pub struct SubmitArgs {
    /// The scene file (JSON), on the shared filesystem.
    #[arg(required = true)]
    pub scene: Option<PathBuf>,
    /// Number of shards (array tasks), at least 1.
    #[arg(long, required = true)]
    pub shards: Option<u32>,
    /// Also render the merged cache on the farm.
    #[arg(long, value_enum)]
    pub render: Option<FarmEngine>,
    /// Frames to render, a..b or n (default: all).
    #[arg(long, value_parser = parse_frames, requires = "render")]
    pub frames: Option<(u32, u32)>,
    /// Frames per render task.
    #[arg(long, default_value_t = 10, requires = "render")]
    pub frames_per_task: u32,
    /// Picture size WxH of the render jobs.
    #[arg(long, value_parser = parse_render_size, default_value = "960x540")]
    pub size: (u32, u32),
    /// Write and print the scripts and sbatch commands; submit nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Work folder on the shared filesystem (default: SCENE's name with .farm, beside it).
    #[arg(long)]
    pub workdir: Option<PathBuf>,
    /// Slurm partition (default: the cluster's default).
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit of each task, as sbatch takes it (HH:MM:SS, D-HH:MM:SS, minutes).
    #[arg(long, default_value = "04:00:00")]
    pub time: String,
    /// CPUs per task; each task runs wisp with this many threads (output is identical for any).
    #[arg(long, default_value_t = 1)]
    pub cpus: u32,
    /// An extra sbatch option for every job, e.g. --sbatch-arg=--mem=8G (repeatable).
    #[arg(long = "sbatch-arg", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
    /// The wisp binary as the compute nodes see it (default: this one).
    #[arg(long)]
    pub wisp: Option<PathBuf>,
    /// Comma-separated formats of the cache (default: the scene's output.formats).
    #[arg(long, value_delimiter = ',')]
    pub format: Option<Vec<String>>,
}
