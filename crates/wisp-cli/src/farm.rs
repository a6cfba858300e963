//! `wisp farm`: a scene run as Slurm jobs, with status and retry.
//!
//! wisp schedules nothing itself. It writes three batch scripts into a work
//! folder on the shared filesystem and submits them with `sbatch`: a job array
//! with one task per shard (`wisp run --shard i/n`), a merge job that runs
//! after every shard succeeded (`afterok`, `wisp merge`), and optionally a
//! render job array over frame ranges after the merge (`wisp render`).
//! Dependents are submitted with `--kill-on-invalid-dep=yes`, so a failed
//! shard cancels the merge and render instead of leaving them pending forever.
//!
//! Each task records its own exit code in `WORK/status/` (so no Slurm
//! accounting is needed), `squeue` gives the live state, and `farm.json`
//! holds the plan and every submission's job ids: `wisp farm status` reads the
//! three together, and `wisp farm retry` resubmits only what did not finish.
//!
//! Work folder layout (all paths absolute, since jobs run on other machines):
//!
//! | path | what |
//! |---|---|
//! | `farm.json` | the plan and the job ids of every submission |
//! | `scripts/{shards,merge,render}.sbatch` | the batch scripts |
//! | `shards/shard-I-of-N/` | shard caches |
//! | `cache/` | the merged cache (as `wisp run` would write it) |
//! | `render/frame_NNNN.png` | rendered frames |
//! | `logs/` | one log per task: `shard-I-job<id>.log`, `merge-job<id>.log`, `render-K-job<id>.log` |
//! | `status/` | one exit code per finished task: `shard-I.exit`, `merge.exit`, `render-K.exit` |

use crate::error::CliError;
use crate::render::{parse_frames, parse_size};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The work folder's plan file.
const PLAN_FILE: &str = "farm.json";
/// Version of `farm.json`.
const PLAN_VERSION: u32 = 1;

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
    fn name(self) -> &'static str {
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
    #[arg(long, value_parser = parse_size, default_value = "960x540")]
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

/// Examples shown by `wisp farm --help`.
pub const EXAMPLES: &str = "Examples:
  wisp farm samples/letter_s.json --shards 8 --dry-run
  wisp farm /shared/shot.json --shards 64 --partition sim --time 02:00:00 --cpus 8
  wisp farm /shared/shot.json --shards 16 --render povray --frames 1..240 --sbatch-arg=--mem=16G
  wisp farm status /shared/shot.farm
  wisp farm retry /shared/shot.farm";

/// What the render jobs do.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct RenderPlan {
    engine: FarmEngine,
    first: u32,
    last: u32,
    frames_per_task: u32,
    size: [u32; 2],
}

impl RenderPlan {
    /// Number of render array tasks.
    fn tasks(&self) -> u32 {
        (self.last - self.first) / self.frames_per_task + 1
    }

    /// The frames of render task `k`.
    fn frames_of(&self, k: u32) -> (u32, u32) {
        let a = self.first + k * self.frames_per_task;
        (a, (a + self.frames_per_task - 1).min(self.last))
    }
}

/// One `sbatch` of a stage: its job id and the array tasks it ran.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct StageJob {
    job: String,
    /// Array task ids (empty for the merge, which is not an array).
    tasks: Vec<u32>,
}

/// One submission: the first, or a retry.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
struct Submission {
    shards: Option<StageJob>,
    merge: Option<StageJob>,
    render: Option<StageJob>,
}

/// `farm.json`: enough to rewrite nothing and resubmit anything.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct Plan {
    farm: u32,
    scene: PathBuf,
    workdir: PathBuf,
    wisp: PathBuf,
    shards: u32,
    formats: Vec<String>,
    render: Option<RenderPlan>,
    submissions: Vec<Submission>,
}

impl Plan {
    fn script(&self, stage: &str) -> PathBuf {
        self.workdir.join("scripts").join(format!("{stage}.sbatch"))
    }
    fn shard_dir(&self, i: u32) -> PathBuf {
        self.workdir
            .join("shards")
            .join(format!("shard-{i}-of-{}", self.shards))
    }
    fn status_file(&self, name: &str) -> PathBuf {
        self.workdir.join("status").join(format!("{name}.exit"))
    }
    fn cache_dir(&self) -> PathBuf {
        self.workdir.join("cache")
    }
    fn render_dir(&self) -> PathBuf {
        self.workdir.join("render")
    }
}

/// `wisp farm ...`.
pub fn farm(args: &FarmArgs) -> Result<(), CliError> {
    match &args.action {
        Some(FarmAction::Status { workdir, json }) => status(workdir, *json),
        Some(FarmAction::Retry { workdir, dry_run }) => retry(workdir, *dry_run),
        None => submit(&args.submit),
    }
}

fn user_io(path: &Path, e: std::io::Error) -> CliError {
    CliError::user(format!("{}: {e}", path.display()))
}

/// An absolute path without requiring it to exist.
fn absolute(path: &Path) -> Result<PathBuf, CliError> {
    std::path::absolute(path).map_err(|e| user_io(path, e))
}

/// Quote for bash: single quotes, with embedded ones closed and escaped.
fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"/._-+=:,@".contains(&b))
    {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn sh_path(p: &Path) -> String {
    sh_quote(&p.to_string_lossy())
}

/// `#SBATCH` lines are split on whitespace and their paths expand `%`
/// patterns: a work folder must avoid both.
fn check_directive_path(p: &Path) -> Result<(), CliError> {
    let s = p.to_string_lossy();
    if s.chars()
        .any(|c| c.is_whitespace() || c == '%' || c == '\\')
    {
        return Err(CliError::user(format!(
            "--workdir {s}: Slurm's #SBATCH lines cannot hold spaces, % or \\ in paths; choose another work folder"
        )));
    }
    Ok(())
}

fn find_on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

fn need_tool(name: &str) -> Result<PathBuf, CliError> {
    find_on_path(name).ok_or_else(|| {
        CliError::user(format!(
            "{name} not found on PATH: run wisp farm on a Slurm submit host (Debian: apt-get install slurm-client), or use --dry-run"
        ))
    })
}

/// The formats every job writes: the scene's unless given, plus what the renderer reads.
fn resolve_formats(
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

/// The lines every job shares: name, log, limits, partition, extras.
fn header(plan_args: &JobOptions, name: &str, log: &Path, array: Option<&str>) -> String {
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(s, "#SBATCH --job-name={name}");
    if let Some(a) = array {
        let _ = writeln!(s, "#SBATCH --array={a}");
    }
    let _ = writeln!(s, "#SBATCH --output={}", log.display());
    let _ = writeln!(s, "#SBATCH --time={}", plan_args.time);
    let _ = writeln!(s, "#SBATCH --cpus-per-task={}", plan_args.cpus);
    if let Some(p) = &plan_args.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    for a in &plan_args.sbatch_args {
        let _ = writeln!(s, "#SBATCH {a}");
    }
    s
}

/// The shell that runs one command and records its exit code for `wisp farm status`.
fn body(status_dir: &Path, status_name: &str, setup: &str, command: &str) -> String {
    let status = format!("{}/{status_name}.exit", sh_path(status_dir));
    format!(
        r#"set -u
# Slurm signals the whole job on scancel or at the time limit: trap SIGTERM so
# this shell outlives wisp (which stops cleanly, exit 130) and records it.
trap 'echo "wisp farm: SIGTERM received" >&2' TERM
{setup}echo "wisp farm: $(date -u +%FT%TZ) on $(hostname): {status_name}"
{command}
rc=$?
status={status}
printf '%s\n' "$rc" > "$status.tmp" && mv -f "$status.tmp" "$status"
echo "wisp farm: exit $rc"
exit "$rc"
"#,
    )
}

/// sbatch options of the jobs, kept apart from the plan (they only shape scripts).
struct JobOptions {
    time: String,
    cpus: u32,
    partition: Option<String>,
    sbatch_args: Vec<String>,
}

fn check_job_options(o: &JobOptions) -> Result<(), CliError> {
    let bad = |s: &str| s.is_empty() || s.contains(['\n', '\r']);
    if bad(&o.time) || o.time.contains(char::is_whitespace) {
        return Err(CliError::user(format!(
            "--time {:?}: expected HH:MM:SS",
            o.time
        )));
    }
    if o.cpus == 0 {
        return Err(CliError::user("--cpus must be at least 1"));
    }
    if let Some(p) = &o.partition {
        if bad(p) || p.contains(char::is_whitespace) {
            return Err(CliError::user(format!(
                "--partition {p:?}: not a partition name"
            )));
        }
    }
    for a in &o.sbatch_args {
        if bad(a) || !a.starts_with('-') {
            return Err(CliError::user(format!(
                "--sbatch-arg {a:?}: expected an sbatch option such as --mem=8G"
            )));
        }
    }
    Ok(())
}

/// The three scripts: (stage, text).
fn scripts(plan: &Plan, o: &JobOptions) -> Vec<(&'static str, String)> {
    let w = &plan.workdir;
    let logs = w.join("logs");
    let status_dir = w.join("status");
    let wisp = sh_path(&plan.wisp);
    let n = plan.shards;
    let formats = plan.formats.join(",");

    let mut shards = header(
        o,
        "wisp-shards",
        &logs.join("shard-%a-job%A.log"),
        Some(&format!("0-{}", n - 1)),
    );
    shards.push_str(&format!(
        "# wisp farm: shard $SLURM_ARRAY_TASK_ID of {n} of {}\n",
        plan.scene.display()
    ));
    shards.push_str(&body(
        &status_dir,
        "shard-$task",
        "task=${SLURM_ARRAY_TASK_ID:?run this script as a Slurm array task}\n",
        &format!(
            // --resume: a task retried after a kill, a time limit or a
            // preemption continues from its shard's last checkpoint.
            "{wisp} run {} --shard \"$task/{n}\" --out {}/\"shard-$task-of-{n}\" --format {formats} --threads {} --resume -q",
            sh_path(&plan.scene),
            sh_path(&w.join("shards")),
            o.cpus
        ),
    ));

    let mut merge = header(o, "wisp-merge", &logs.join("merge-job%j.log"), None);
    merge.push_str(&format!(
        "# wisp farm: merge the {n} shards of {}\n",
        plan.scene.display()
    ));
    let inputs: Vec<String> = (0..n).map(|i| sh_path(&plan.shard_dir(i))).collect();
    merge.push_str(&body(
        &status_dir,
        "merge",
        "",
        &format!(
            "{wisp} merge {} --out {}",
            inputs.join(" "),
            sh_path(&plan.cache_dir())
        ),
    ));

    let mut out = vec![("shards", shards), ("merge", merge)];
    if let Some(r) = &plan.render {
        let mut render = header(
            o,
            "wisp-render",
            &logs.join("render-%a-job%A.log"),
            Some(&format!("0-{}", r.tasks() - 1)),
        );
        render.push_str(&format!(
            "# wisp farm: render frames {}..{} of {}, {} per task\n",
            r.first,
            r.last,
            plan.cache_dir().display(),
            r.frames_per_task
        ));
        let setup = format!(
            "task=${{SLURM_ARRAY_TASK_ID:?run this script as a Slurm array task}}\n\
             first=$(( {} + task * {} ))\n\
             last=$(( first + {} ))\n\
             if [ \"$last\" -gt {} ]; then last={}; fi\n",
            r.first,
            r.frames_per_task,
            r.frames_per_task - 1,
            r.last,
            r.last
        );
        render.push_str(&body(
            &status_dir,
            "render-$task",
            &setup,
            &format!(
                "{wisp} render {} --engine {} --frames \"$first..$last\" --size {}x{} --out {}",
                sh_path(&plan.cache_dir()),
                r.engine.name(),
                r.size[0],
                r.size[1],
                sh_path(&plan.render_dir())
            ),
        ));
        out.push(("render", render));
    }
    out
}

fn read_plan(workdir: &Path) -> Result<Plan, CliError> {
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

fn write_plan(plan: &Plan) -> Result<(), CliError> {
    let path = plan.workdir.join(PLAN_FILE);
    let tmp = plan.workdir.join(format!(".{PLAN_FILE}.tmp"));
    let text = serde_json::to_string_pretty(plan)
        .map_err(|e| CliError::internal(format!("serialising {PLAN_FILE}: {e}")))?;
    std::fs::write(&tmp, text + "\n").map_err(|e| user_io(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| user_io(&path, e))
}

/// One `sbatch --parsable` call.
struct Sbatch {
    args: Vec<String>,
    script: PathBuf,
}

impl Sbatch {
    /// The call as a shell line; `$NAME` job ids of a dry run stay unquoted.
    fn command_line(&self) -> String {
        let mut s = String::from("sbatch --parsable");
        for a in &self.args {
            s.push(' ');
            if a.starts_with("--dependency=afterok:$") {
                s.push_str(a);
            } else {
                s.push_str(&sh_quote(a));
            }
        }
        s.push(' ');
        s.push_str(&sh_path(&self.script));
        s
    }

    /// Submits; returns the job id.
    fn run(&self, sbatch: &Path) -> Result<String, CliError> {
        let out = Command::new(sbatch)
            .arg("--parsable")
            .args(&self.args)
            .arg(&self.script)
            .output()
            .map_err(|e| CliError::user(format!("running {}: {e}", sbatch.display())))?;
        let stdout = String::from_utf8_lossy(&out.stdout);
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            let line = err
                .lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("no message");
            return Err(CliError::user(format!(
                "sbatch {} failed: {}",
                self.script.display(),
                line.trim()
            )));
        }
        // --parsable prints "id" or "id;cluster".
        let id = stdout.trim().split(';').next().unwrap_or("").to_string();
        if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
            return Err(CliError::user(format!(
                "sbatch {}: expected a job id, got {:?}",
                self.script.display(),
                stdout.trim()
            )));
        }
        Ok(id)
    }
}

/// Task ids as sbatch's --array takes them: `0-2`, `1,4-6`.
fn array_list(tasks: &[u32]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < tasks.len() {
        let mut j = i;
        while j + 1 < tasks.len() && tasks[j + 1] == tasks[j] + 1 {
            j += 1;
        }
        parts.push(if j > i {
            format!("{}-{}", tasks[i], tasks[j])
        } else {
            tasks[i].to_string()
        });
        i = j + 1;
    }
    parts.join(",")
}

/// What one submission (first or retry) runs.
struct Work {
    shards: Vec<u32>,
    merge: bool,
    render: Vec<u32>,
}

/// Submits `work` as dependent jobs, or prints the commands with `dry_run`.
/// On a failed sbatch the jobs already submitted are cancelled.
fn submit_work(plan: &Plan, work: &Work, dry_run: bool) -> Result<Submission, CliError> {
    let sbatch = if dry_run {
        None
    } else {
        Some(need_tool("sbatch")?)
    };
    let mut sub = Submission::default();
    let mut submitted: Vec<String> = Vec::new();
    let mut previous: Option<String> = None;
    let stages: [(&str, bool, Vec<u32>, bool); 3] = [
        ("shards", !work.shards.is_empty(), work.shards.clone(), true),
        ("merge", work.merge, Vec::new(), false),
        ("render", !work.render.is_empty(), work.render.clone(), true),
    ];
    for (stage, run, tasks, is_array) in stages {
        if !run {
            continue;
        }
        let mut args = Vec::new();
        if is_array {
            args.push(format!("--array={}", array_list(&tasks)));
        }
        if let Some(dep) = &previous {
            args.push(format!("--dependency=afterok:{dep}"));
            args.push("--kill-on-invalid-dep=yes".into());
        }
        let call = Sbatch {
            args,
            script: plan.script(stage),
        };
        let id = match &sbatch {
            None => {
                let var = stage.to_uppercase();
                out!("{var}=$({})", call.command_line());
                format!("${var}")
            }
            Some(sbatch) => match call.run(sbatch) {
                Ok(id) => id,
                Err(e) => {
                    cancel(&submitted);
                    return Err(e);
                }
            },
        };
        let job = Some(StageJob {
            job: id.clone(),
            tasks,
        });
        match stage {
            "shards" => sub.shards = job,
            "merge" => sub.merge = job,
            _ => sub.render = job,
        }
        submitted.push(id.clone());
        previous = Some(id);
    }
    Ok(sub)
}

/// Best effort: a half-submitted chain must not run.
fn cancel(jobs: &[String]) {
    if jobs.is_empty() {
        return;
    }
    if let Some(scancel) = find_on_path("scancel") {
        let _ = Command::new(scancel).args(jobs).output();
    }
}

fn print_submission(plan: &Plan, sub: &Submission) {
    let logs = plan.workdir.join("logs");
    if let Some(s) = &sub.shards {
        out!(
            "shards  job {}  ({} tasks: {})  logs {}/shard-I-job{}.log",
            s.job,
            s.tasks.len(),
            array_list(&s.tasks),
            logs.display(),
            s.job
        );
    }
    if let Some(m) = &sub.merge {
        let after = if sub.shards.is_some() {
            "after the shards"
        } else {
            "the shards are done"
        };
        out!(
            "merge   job {}  ({after})  -> {}",
            m.job,
            plan.cache_dir().display()
        );
    }
    if let Some(r) = &sub.render {
        let after = if sub.merge.is_some() {
            "after the merge"
        } else {
            "the merge is done"
        };
        out!(
            "render  job {}  ({} tasks, {after})  -> {}",
            r.job,
            r.tasks.len(),
            plan.render_dir().display()
        );
    }
    out!("status  wisp farm status {}", sh_path(&plan.workdir));
}

/// `wisp farm SCENE --shards N ...`.
fn submit(a: &SubmitArgs) -> Result<(), CliError> {
    let (Some(scene), Some(shards)) = (&a.scene, a.shards) else {
        return Err(CliError::user("wisp farm needs SCENE and --shards N"));
    };
    if shards == 0 {
        return Err(CliError::user("--shards must be at least 1"));
    }
    if a.frames_per_task == 0 {
        return Err(CliError::user("--frames-per-task must be at least 1"));
    }
    let options = JobOptions {
        time: a.time.clone(),
        cpus: a.cpus,
        partition: a.partition.clone(),
        sbatch_args: a.sbatch_args.clone(),
    };
    check_job_options(&options)?;
    // The scene is checked here, before anything is written or submitted, so
    // a typo costs one line rather than a farm of failed tasks.
    let loaded = wisp_scene::load(scene).map_err(|e| CliError::user(e.to_string()))?;
    let scene = std::fs::canonicalize(scene).map_err(|e| user_io(scene, e))?;
    let frames = loaded.scene.frames;
    let output = loaded.output();
    let scene_formats: Vec<String> = output
        .formats
        .iter()
        .map(|f| f.as_str().to_string())
        .collect();
    let formats = resolve_formats(a.format.as_deref(), &scene_formats, a.render)?;
    let render = match a.render {
        None => None,
        Some(engine) => {
            let (first, last) = a.frames.unwrap_or((1, frames));
            if first < 1 || last > frames {
                return Err(CliError::user(format!(
                    "--frames {first}..{last}: {} has frames 1..{frames}",
                    scene.display()
                )));
            }
            Some(RenderPlan {
                engine,
                first,
                last,
                frames_per_task: a.frames_per_task,
                size: [a.size.0, a.size.1],
            })
        }
    };
    let workdir = match &a.workdir {
        Some(w) => absolute(w)?,
        None => {
            let stem = scene
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "wisp".into());
            scene
                .parent()
                .unwrap_or(Path::new("/"))
                .join(format!("{stem}.farm"))
        }
    };
    check_directive_path(&workdir)?;
    let wisp = match &a.wisp {
        // A bare name is looked up on the nodes' PATH.
        Some(p) if p.components().count() == 1 => p.clone(),
        Some(p) => absolute(p)?,
        None => std::env::current_exe()
            .and_then(std::fs::canonicalize)
            .map_err(|e| CliError::internal(format!("locating the wisp binary: {e}")))?,
    };
    if workdir.join(PLAN_FILE).exists() {
        return Err(CliError::user(format!(
            "{}: already holds a farm submission; see wisp farm status / retry, or pass another --workdir",
            workdir.display()
        )));
    }
    let sbatch = if a.dry_run {
        None
    } else {
        Some(need_tool("sbatch")?)
    };
    let mut plan = Plan {
        farm: PLAN_VERSION,
        scene,
        workdir,
        wisp,
        shards,
        formats,
        render,
        submissions: Vec::new(),
    };
    for sub in ["scripts", "logs", "status", "shards"] {
        let d = plan.workdir.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| user_io(&d, e))?;
    }
    for (stage, text) in scripts(&plan, &options) {
        let path = plan.script(stage);
        std::fs::write(&path, &text).map_err(|e| user_io(&path, e))?;
        if a.dry_run {
            out!("# ---- {}\n{text}", path.display());
        }
    }
    let work = Work {
        shards: (0..shards).collect(),
        merge: true,
        render: plan
            .render
            .as_ref()
            .map(|r| (0..r.tasks()).collect())
            .unwrap_or_default(),
    };
    if sbatch.is_none() {
        out!("# ---- submit: each job id feeds the next job's --dependency");
        submit_work(&plan, &work, true)?;
        return Ok(());
    }
    let sub = submit_work(&plan, &work, false)?;
    plan.submissions.push(sub.clone());
    write_plan(&plan)?;
    out!(
        "wisp farm: submitted {} ({shards} shards) from {}",
        plan.scene.display(),
        plan.workdir.display()
    );
    print_submission(&plan, &sub);
    Ok(())
}

/// The state of one task.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
enum TaskState {
    /// Recorded exit 0.
    Done,
    /// Recorded a non-zero exit code.
    Failed { exit: i32 },
    /// In the queue (squeue's state and reason).
    Queued { slurm: String, reason: String },
    /// Not queued and never recorded an exit: killed, timed out, cancelled.
    Lost,
    /// Cancelled or never started because a job it depends on did not succeed.
    NotRun { because: String },
    /// Never submitted (a retry that was not run).
    Unsubmitted,
}

impl TaskState {
    fn finished_ok(&self) -> bool {
        matches!(self, TaskState::Done)
    }
    fn describe(&self) -> String {
        match self {
            TaskState::Done => "done".into(),
            TaskState::Failed { exit } => format!("failed (exit {exit})"),
            TaskState::Queued { slurm, reason } if reason == "None" || reason.is_empty() => {
                slurm.to_lowercase()
            }
            TaskState::Queued { slurm, reason } => format!("{} ({reason})", slurm.to_lowercase()),
            TaskState::Lost => {
                "ended without an exit status (killed, timed out, cancelled or its node failed)"
                    .into()
            }
            TaskState::NotRun { because } => format!("not run: {because}"),
            TaskState::Unsubmitted => "not submitted".into(),
        }
    }
}

/// One task's report.
#[derive(Debug, Clone, Serialize)]
struct TaskReport {
    /// Shard index, render task index, or 0 for the merge.
    task: u32,
    #[serde(flatten)]
    state: TaskState,
    /// `JOB` or `JOB_TASK`.
    job: Option<String>,
    log: Option<PathBuf>,
    /// The frames of a render task.
    #[serde(skip_serializing_if = "Option::is_none")]
    frames: Option<[u32; 2]>,
    /// The last line of a failed task's log.
    #[serde(skip_serializing_if = "Option::is_none")]
    last_log_line: Option<String>,
}

/// Everything `status` prints.
#[derive(Debug, Serialize)]
struct Report {
    workdir: PathBuf,
    scene: PathBuf,
    /// complete, running, failed.
    state: &'static str,
    shards: Vec<TaskReport>,
    merge: TaskReport,
    render: Vec<TaskReport>,
    /// The command that resubmits what did not finish.
    #[serde(skip_serializing_if = "Option::is_none")]
    retry: Option<String>,
}

/// Live jobs from squeue: `JOB` or `JOB_TASK` -> (state, reason).
fn live_jobs(plan: &Plan) -> Result<Vec<(String, String, String)>, CliError> {
    let mut ids: Vec<String> = Vec::new();
    for s in &plan.submissions {
        for j in [&s.shards, &s.merge, &s.render].into_iter().flatten() {
            ids.push(j.job.clone());
        }
    }
    if ids.is_empty() {
        return Ok(Vec::new());
    }
    let squeue = need_tool("squeue")?;
    let out = Command::new(squeue)
        .args(["-h", "-r", "-o", "%i|%T|%r", "-j"])
        .arg(ids.join(","))
        .output()
        .map_err(|e| CliError::user(format!("running squeue: {e}")))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        // Every id has left the controller's memory: nothing is live.
        if err.contains("Invalid job id") {
            return Ok(Vec::new());
        }
        return Err(CliError::user(format!(
            "squeue failed: {}",
            err.lines().next().unwrap_or("no message").trim()
        )));
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let mut parts = l.trim().splitn(3, '|');
            Some((
                parts.next()?.to_string(),
                parts.next()?.to_string(),
                parts.next().unwrap_or("").to_string(),
            ))
        })
        .collect())
}

fn read_exit(path: &Path) -> Option<i32> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

fn last_line(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .rev()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with("wisp farm: exit"))
        .map(str::to_string)
}

/// The latest submission that ran task `t` of a stage: (job id, whether it is an array).
fn latest<'a>(
    plan: &'a Plan,
    pick: impl Fn(&'a Submission) -> Option<&'a StageJob>,
    t: Option<u32>,
) -> Option<&'a StageJob> {
    plan.submissions
        .iter()
        .rev()
        .filter_map(pick)
        .find(|j| t.is_none_or(|t| j.tasks.contains(&t)))
}

fn task_state(
    exit_file: &Path,
    live_id: Option<&str>,
    live: &[(String, String, String)],
) -> TaskState {
    if let Some(rc) = read_exit(exit_file) {
        return if rc == 0 {
            TaskState::Done
        } else {
            TaskState::Failed { exit: rc }
        };
    }
    let Some(id) = live_id else {
        return TaskState::Unsubmitted;
    };
    if let Some((_, st, reason)) = live.iter().find(|(i, _, _)| i == id) {
        return TaskState::Queued {
            slurm: st.clone(),
            reason: reason.clone(),
        };
    }
    TaskState::Lost
}

/// Reads farm.json, the status files, the logs and squeue.
/// With `need_queue` false (status), an unreachable queue is a warning:
/// the exit codes in the work folder still tell what finished.
fn report(workdir: &Path, need_queue: bool) -> Result<(Plan, Report), CliError> {
    let workdir = absolute(workdir)?;
    let plan = read_plan(&workdir)?;
    let live = match live_jobs(&plan) {
        Ok(live) => live,
        Err(e) if !need_queue => {
            say!(
                "wisp: {e}; without the queue, tasks with no recorded exit code show as lost though they may still be queued"
            );
            Vec::new()
        }
        Err(e) => return Err(e),
    };
    let logs = plan.workdir.join("logs");

    let with_log = |mut r: TaskReport| {
        if matches!(r.state, TaskState::Failed { .. } | TaskState::Lost) {
            r.last_log_line = r.log.as_deref().and_then(last_line);
        }
        r
    };

    let shards: Vec<TaskReport> = (0..plan.shards)
        .map(|i| {
            let job = latest(&plan, |s| s.shards.as_ref(), Some(i));
            let id = job.map(|j| format!("{}_{i}", j.job));
            let state = task_state(
                &plan.status_file(&format!("shard-{i}")),
                id.as_deref(),
                &live,
            );
            with_log(TaskReport {
                task: i,
                state,
                log: job.map(|j| logs.join(format!("shard-{i}-job{}.log", j.job))),
                job: id,
                frames: None,
                last_log_line: None,
            })
        })
        .collect();
    let shards_ok = shards.iter().all(|r| r.state.finished_ok());
    let failed_shards: Vec<String> = shards
        .iter()
        .filter(|r| matches!(r.state, TaskState::Failed { .. } | TaskState::Lost))
        .map(|r| r.task.to_string())
        .collect();

    // A dependent job that left the queue without a status never started
    // because of its dependency: say which.
    let merge_job = latest(&plan, |s| s.merge.as_ref(), None);
    let mut merge_state = task_state(
        &plan.status_file("merge"),
        merge_job.map(|j| j.job.as_str()),
        &live,
    );
    if merge_state == TaskState::Lost && !shards_ok && !failed_shards.is_empty() {
        merge_state = TaskState::NotRun {
            because: format!("shard {} did not succeed", failed_shards.join(", ")),
        };
    }
    let merge = with_log(TaskReport {
        task: 0,
        state: merge_state,
        log: merge_job.map(|j| logs.join(format!("merge-job{}.log", j.job))),
        job: merge_job.map(|j| j.job.clone()),
        frames: None,
        last_log_line: None,
    });
    let merge_ok = merge.state.finished_ok();

    let render: Vec<TaskReport> = match &plan.render {
        None => Vec::new(),
        Some(r) => (0..r.tasks())
            .map(|k| {
                let job = latest(&plan, |s| s.render.as_ref(), Some(k));
                let id = job.map(|j| format!("{}_{k}", j.job));
                let mut state = task_state(
                    &plan.status_file(&format!("render-{k}")),
                    id.as_deref(),
                    &live,
                );
                if state == TaskState::Lost && !merge_ok {
                    state = TaskState::NotRun {
                        because: "the merge did not succeed".into(),
                    };
                }
                let (a, b) = r.frames_of(k);
                with_log(TaskReport {
                    task: k,
                    state,
                    log: job.map(|j| logs.join(format!("render-{k}-job{}.log", j.job))),
                    job: id,
                    frames: Some([a, b]),
                    last_log_line: None,
                })
            })
            .collect(),
    };

    let all = || shards.iter().chain(std::iter::once(&merge)).chain(&render);
    let state = if all().all(|r| r.state.finished_ok()) {
        "complete"
    } else if all().any(|r| matches!(r.state, TaskState::Queued { .. })) {
        "running"
    } else {
        "failed"
    };
    let retry = (state == "failed").then(|| format!("wisp farm retry {}", sh_path(&plan.workdir)));
    let report = Report {
        workdir: plan.workdir.clone(),
        scene: plan.scene.clone(),
        state,
        shards,
        merge,
        render,
        retry,
    };
    Ok((plan, report))
}

fn summary(reports: &[TaskReport]) -> String {
    let mut counts: Vec<(String, usize)> = Vec::new();
    for r in reports {
        let key = match &r.state {
            TaskState::Done => "done".to_string(),
            TaskState::Failed { .. } => "failed".into(),
            TaskState::Queued { slurm, .. } => slurm.to_lowercase(),
            TaskState::Lost => "lost".into(),
            TaskState::NotRun { .. } => "not run".into(),
            TaskState::Unsubmitted => "not submitted".into(),
        };
        match counts.iter_mut().find(|(k, _)| *k == key) {
            Some((_, n)) => *n += 1,
            None => counts.push((key, 1)),
        }
    }
    counts
        .iter()
        .map(|(k, n)| format!("{n} {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn print_task(label: &str, r: &TaskReport) {
    let mut line = format!("  {label:<10} {}", r.state.describe());
    if let Some(f) = r.frames {
        let _ = write!(line, "  frames {}..{}", f[0], f[1]);
    }
    if let Some(j) = &r.job {
        let _ = write!(line, "  job {j}");
    }
    out!("{line}");
    // Logs of tasks that never started do not exist: show only useful ones.
    let started = match &r.state {
        TaskState::Failed { .. } | TaskState::Lost => true,
        TaskState::Queued { slurm, .. } => slurm != "PENDING",
        _ => false,
    };
    if started {
        if let Some(log) = &r.log {
            out!("             log {}", log.display());
        }
    }
    if let Some(l) = &r.last_log_line {
        out!("             {l}");
    }
}

/// `wisp farm status WORKDIR`.
fn status(workdir: &Path, json: bool) -> Result<(), CliError> {
    let (plan, r) = report(workdir, false)?;
    if json {
        let text = serde_json::to_string_pretty(&r)
            .map_err(|e| CliError::internal(format!("serialising the status: {e}")))?;
        out!("{text}");
        return Ok(());
    }
    out!("farm    {}", r.workdir.display());
    out!("scene   {} ({} shards)", r.scene.display(), plan.shards);
    out!("shards  {}", summary(&r.shards));
    for s in r.shards.iter().filter(|s| !s.state.finished_ok()) {
        print_task(&format!("shard {}", s.task), s);
    }
    print_task("merge", &r.merge);
    if r.merge.state.finished_ok() {
        out!("             cache {}", plan.cache_dir().display());
    }
    if !r.render.is_empty() {
        out!("render  {}", summary(&r.render));
        for t in r.render.iter().filter(|t| !t.state.finished_ok()) {
            print_task(&format!("render {}", t.task), t);
        }
        if r.render.iter().all(|t| t.state.finished_ok()) {
            out!("             frames in {}", plan.render_dir().display());
        }
    }
    out!("state   {}", r.state);
    if let Some(cmd) = &r.retry {
        out!("retry   {cmd}");
    }
    Ok(())
}

/// `wisp farm retry WORKDIR`: only what did not finish, in dependency order.
fn retry(workdir: &Path, dry_run: bool) -> Result<(), CliError> {
    let (mut plan, r) = report(workdir, true)?;
    let queued: Vec<String> = r
        .shards
        .iter()
        .chain(std::iter::once(&r.merge))
        .chain(&r.render)
        .filter(|t| matches!(t.state, TaskState::Queued { .. }))
        .filter_map(|t| t.job.clone())
        .collect();
    if !queued.is_empty() {
        return Err(CliError::user(format!(
            "{}: jobs are still queued or running ({}); wait for them, or scancel them, then retry",
            plan.workdir.display(),
            queued.join(", ")
        )));
    }
    let shards: Vec<u32> = r
        .shards
        .iter()
        .filter(|t| !t.state.finished_ok())
        .map(|t| t.task)
        .collect();
    let merge = !shards.is_empty() || !r.merge.state.finished_ok();
    let render: Vec<u32> = r
        .render
        .iter()
        .filter(|t| merge || !t.state.finished_ok())
        .map(|t| t.task)
        .collect();
    if !merge && render.is_empty() {
        out!(
            "wisp farm: {} is complete; nothing to retry",
            plan.workdir.display()
        );
        return Ok(());
    }
    let work = Work {
        shards,
        merge,
        render,
    };
    if dry_run {
        submit_work(&plan, &work, true)?;
        return Ok(());
    }
    // The tasks that rerun must not show their old exit codes meanwhile.
    let mut stale: Vec<PathBuf> = work
        .shards
        .iter()
        .map(|i| plan.status_file(&format!("shard-{i}")))
        .collect();
    if work.merge {
        stale.push(plan.status_file("merge"));
    }
    stale.extend(
        work.render
            .iter()
            .map(|k| plan.status_file(&format!("render-{k}"))),
    );
    for f in &stale {
        match std::fs::remove_file(f) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(user_io(f, e)),
        }
    }
    let sub = submit_work(&plan, &work, false)?;
    plan.submissions.push(sub.clone());
    write_plan(&plan)?;
    out!("wisp farm: resubmitted from {}", plan.workdir.display());
    print_submission(&plan, &sub);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(render: Option<RenderPlan>) -> Plan {
        Plan {
            farm: PLAN_VERSION,
            scene: "/shared/shot.json".into(),
            workdir: "/shared/shot.farm".into(),
            wisp: "/opt/wisp/bin/wisp".into(),
            shards: 3,
            formats: vec!["glb".into(), "pov".into()],
            render,
            submissions: Vec::new(),
        }
    }

    fn options() -> JobOptions {
        JobOptions {
            time: "01:00:00".into(),
            cpus: 2,
            partition: Some("sim".into()),
            sbatch_args: vec!["--mem=8G".into()],
        }
    }

    #[test]
    fn render_tasks_cover_the_frames_once() {
        let r = RenderPlan {
            engine: FarmEngine::Povray,
            first: 5,
            last: 27,
            frames_per_task: 10,
            size: [64, 36],
        };
        assert_eq!(r.tasks(), 3);
        assert_eq!(r.frames_of(0), (5, 14));
        assert_eq!(r.frames_of(1), (15, 24));
        assert_eq!(r.frames_of(2), (25, 27));
        let one = RenderPlan {
            first: 7,
            last: 7,
            ..r
        };
        assert_eq!(one.tasks(), 1);
        assert_eq!(one.frames_of(0), (7, 7));
    }

    #[test]
    fn shard_script_runs_its_array_task_and_records_the_exit() {
        let s = scripts(&plan(None), &options());
        assert_eq!(s.len(), 2);
        let shards = &s[0].1;
        for line in [
            "#SBATCH --array=0-2",
            "#SBATCH --output=/shared/shot.farm/logs/shard-%a-job%A.log",
            "#SBATCH --time=01:00:00",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --partition=sim",
            "#SBATCH --mem=8G",
            "/opt/wisp/bin/wisp run /shared/shot.json --shard \"$task/3\" --out /shared/shot.farm/shards/\"shard-$task-of-3\" --format glb,pov --threads 2 --resume -q",
            "status=/shared/shot.farm/status/shard-$task.exit",
        ] {
            assert!(shards.lines().any(|l| l == line), "{line} not in\n{shards}");
        }
        let merge = &s[1].1;
        assert!(merge.contains(
            "/opt/wisp/bin/wisp merge /shared/shot.farm/shards/shard-0-of-3 /shared/shot.farm/shards/shard-1-of-3 /shared/shot.farm/shards/shard-2-of-3 --out /shared/shot.farm/cache\n"
        ));
        assert!(!merge.contains("--array"));
    }

    #[test]
    fn array_lists_compress_runs() {
        assert_eq!(array_list(&[0, 1, 2]), "0-2");
        assert_eq!(array_list(&[1, 4, 5, 6, 9]), "1,4-6,9");
        assert_eq!(array_list(&[3]), "3");
    }

    #[test]
    fn quoting_survives_odd_paths() {
        assert_eq!(sh_quote("/a/b-c_d.json"), "/a/b-c_d.json");
        assert_eq!(sh_quote("/a b/it's"), r"'/a b/it'\''s'");
        assert_eq!(sh_quote(""), "''");
        assert!(check_directive_path(Path::new("/a b")).is_err());
        assert!(check_directive_path(Path::new("/a%j")).is_err());
        assert!(check_directive_path(Path::new("/shared/x.farm")).is_ok());
    }

    #[test]
    fn formats_gain_what_the_renderer_reads() {
        let scene = vec!["glb".to_string()];
        assert_eq!(
            resolve_formats(None, &scene, Some(FarmEngine::Povray)).unwrap(),
            ["glb", "pov"]
        );
        assert_eq!(
            resolve_formats(None, &scene, Some(FarmEngine::Blender)).unwrap(),
            ["glb"]
        );
        let given = vec!["ply".to_string()];
        let e = resolve_formats(Some(&given), &scene, Some(FarmEngine::Povray)).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let smoke = vec!["glb".to_string(), "pov-smoke".to_string()];
        assert_eq!(
            resolve_formats(Some(&smoke), &scene, Some(FarmEngine::Povray)).unwrap(),
            ["glb", "pov-smoke"]
        );
    }

    #[test]
    fn exit_files_and_the_queue_decide_a_task_state() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("shard-1.exit");
        let live = vec![(
            "12_1".to_string(),
            "PENDING".to_string(),
            "Priority".to_string(),
        )];
        assert_eq!(
            task_state(&f, Some("12_1"), &live),
            TaskState::Queued {
                slurm: "PENDING".into(),
                reason: "Priority".into()
            }
        );
        assert_eq!(task_state(&f, Some("12_2"), &live), TaskState::Lost);
        assert_eq!(task_state(&f, None, &live), TaskState::Unsubmitted);
        std::fs::write(&f, "2\n").unwrap();
        assert_eq!(
            task_state(&f, Some("12_1"), &live),
            TaskState::Failed { exit: 2 }
        );
        std::fs::write(&f, "0\n").unwrap();
        assert_eq!(task_state(&f, Some("12_1"), &live), TaskState::Done);
    }
}
