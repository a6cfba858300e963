//! Talking to Slurm: `sbatch --parsable` submissions chained by
//! `afterok` dependencies, `scancel` of a half-submitted chain, and the
//! live queue from `squeue`.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::plan::{Plan, StageJob, Submission};
use super::scripts::{sh_path, sh_quote};
use crate::error::CliError;
use crate::tools::find_on_path;

pub(super) fn need_tool(name: &str) -> Result<PathBuf, CliError> {
    find_on_path(name).ok_or_else(|| {
        CliError::user(format!(
            "{name} not found on PATH: run wisp farm on a Slurm submit host (Debian: apt-get install slurm-client), or use --dry-run"
        ))
    })
}

/// One `sbatch --parsable` call.
pub(super) struct Sbatch {
    pub(super) args: Vec<String>,
    pub(super) script: PathBuf,
}

impl Sbatch {
    /// The call as a shell line; `$NAME` job ids of a dry run stay unquoted.
    pub(super) fn command_line(&self) -> String {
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
    pub(super) fn run(&self, sbatch: &Path) -> Result<String, CliError> {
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
pub(super) fn array_list(tasks: &[u32]) -> String {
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
pub(super) struct Work {
    pub(super) shards: Vec<u32>,
    pub(super) merge: bool,
    pub(super) render: Vec<u32>,
}

/// Submits `work` as dependent jobs, or prints the commands with `dry_run`.
/// On a failed sbatch the jobs already submitted are cancelled.
pub(super) fn submit_work(plan: &Plan, work: &Work, dry_run: bool) -> Result<Submission, CliError> {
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
pub(super) fn cancel(jobs: &[String]) {
    if jobs.is_empty() {
        return;
    }
    if let Some(scancel) = find_on_path("scancel") {
        let _ = Command::new(scancel).args(jobs).output();
    }
}

pub(super) fn print_submission(plan: &Plan, sub: &Submission) {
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

/// Live jobs from squeue: `JOB` or `JOB_TASK` -> (state, reason).
pub(super) fn live_jobs(plan: &Plan) -> Result<Vec<(String, String, String)>, CliError> {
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
