//! `wisp farm status` and `wisp farm retry`: each task's state from its
//! recorded exit code, the queue and its log; a retry resubmits only what
//! did not finish.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::plan::{read_plan, write_plan, Plan, StageJob, Submission};
use super::scripts::sh_path;
use super::slurm::{live_jobs, print_submission, submit_work, Work};
use super::{absolute, user_io};
use crate::error::CliError;

/// The state of one task.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub(super) enum TaskState {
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
    pub(super) fn finished_ok(&self) -> bool {
        matches!(self, TaskState::Done)
    }
    pub(super) fn describe(&self) -> String {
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
pub(super) struct TaskReport {
    /// Shard index, render task index, or 0 for the merge.
    pub(super) task: u32,
    #[serde(flatten)]
    pub(super) state: TaskState,
    /// `JOB` or `JOB_TASK`.
    pub(super) job: Option<String>,
    pub(super) log: Option<PathBuf>,
    /// The frames of a render task.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) frames: Option<[u32; 2]>,
    /// The last line of a failed task's log.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) last_log_line: Option<String>,
}

/// Everything `status` prints.
#[derive(Debug, Serialize)]
pub(super) struct Report {
    pub(super) workdir: PathBuf,
    pub(super) scene: PathBuf,
    /// complete, running, failed.
    pub(super) state: &'static str,
    pub(super) shards: Vec<TaskReport>,
    pub(super) merge: TaskReport,
    pub(super) render: Vec<TaskReport>,
    /// The command that resubmits what did not finish.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) retry: Option<String>,
}

pub(super) fn read_exit(path: &Path) -> Option<i32> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

pub(super) fn last_line(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .rev()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with("wisp farm: exit"))
        .map(str::to_string)
}

/// The latest submission that ran task `t` of a stage: (job id, whether it is an array).
pub(super) fn latest<'a>(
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

pub(super) fn task_state(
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
pub(super) fn report(workdir: &Path, need_queue: bool) -> Result<(Plan, Report), CliError> {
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
    let shards = shard_reports(&plan, &live);
    let merge = merge_report(&plan, &live, &shards);
    let render = render_reports(&plan, &live, merge.state.finished_ok());
    let all = || shards.iter().chain(std::iter::once(&merge)).chain(&render);
    let state = if all().all(|r| r.state.finished_ok()) {
        "complete"
    } else if all().any(|r| matches!(r.state, TaskState::Queued { .. })) {
        "running"
    } else if plan.submissions.is_empty()
        && !all().any(|r| matches!(r.state, TaskState::Failed { .. }))
    {
        // A dry run's jobs, submitted by hand: no ids to ask the queue about.
        "waiting"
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

/// A failed or lost task's report gains the last line of its log.
fn with_log(mut r: TaskReport) -> TaskReport {
    if matches!(r.state, TaskState::Failed { .. } | TaskState::Lost) {
        r.last_log_line = r.log.as_deref().and_then(last_line);
    }
    r
}

fn shard_reports(plan: &Plan, live: &[(String, String, String)]) -> Vec<TaskReport> {
    let logs = plan.workdir.join("logs");
    (0..plan.shards)
        .map(|i| {
            let job = latest(plan, |s| s.shards.as_ref(), Some(i));
            let id = job.map(|j| format!("{}_{i}", j.job));
            let state = task_state(
                &plan.status_file(&format!("shard-{i}")),
                id.as_deref(),
                live,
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
        .collect()
}

fn merge_report(
    plan: &Plan,
    live: &[(String, String, String)],
    shards: &[TaskReport],
) -> TaskReport {
    let logs = plan.workdir.join("logs");
    let shards_ok = shards.iter().all(|r| r.state.finished_ok());
    let failed_shards: Vec<String> = shards
        .iter()
        .filter(|r| matches!(r.state, TaskState::Failed { .. } | TaskState::Lost))
        .map(|r| r.task.to_string())
        .collect();
    // A dependent job that left the queue without a status never started
    // because of its dependency: say which.
    let merge_job = latest(plan, |s| s.merge.as_ref(), None);
    let mut merge_state = task_state(
        &plan.status_file("merge"),
        merge_job.map(|j| j.job.as_str()),
        live,
    );
    if merge_state == TaskState::Lost && !shards_ok && !failed_shards.is_empty() {
        merge_state = TaskState::NotRun {
            because: format!("shard {} did not succeed", failed_shards.join(", ")),
        };
    }
    with_log(TaskReport {
        task: 0,
        state: merge_state,
        log: merge_job.map(|j| logs.join(format!("merge-job{}.log", j.job))),
        job: merge_job.map(|j| j.job.clone()),
        frames: None,
        last_log_line: None,
    })
}

fn render_reports(
    plan: &Plan,
    live: &[(String, String, String)],
    merge_ok: bool,
) -> Vec<TaskReport> {
    let logs = plan.workdir.join("logs");
    let Some(r) = &plan.render else {
        return Vec::new();
    };
    (0..r.tasks())
        .map(|k| {
            let job = latest(plan, |s| s.render.as_ref(), Some(k));
            let id = job.map(|j| format!("{}_{k}", j.job));
            let mut state = task_state(
                &plan.status_file(&format!("render-{k}")),
                id.as_deref(),
                live,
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
        .collect()
}

pub(super) fn summary(reports: &[TaskReport]) -> String {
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

pub(super) fn print_task(label: &str, r: &TaskReport) {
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
pub(super) fn status(workdir: &Path, json: bool) -> Result<(), CliError> {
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
    if plan.submissions.is_empty() {
        out!("note    written by --dry-run: no job ids to ask the queue about; tasks show the exit codes their scripts recorded");
    }
    if let Some(cmd) = &r.retry {
        out!("retry   {cmd}");
    }
    Ok(())
}

/// `wisp farm retry WORKDIR`: only what did not finish, in dependency order.
pub(super) fn retry(workdir: &Path, dry_run: bool) -> Result<(), CliError> {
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
