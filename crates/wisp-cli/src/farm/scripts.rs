//! The batch scripts: `#SBATCH` headers, the shell body that records each
//! task's exit code, and bash quoting.

use std::fmt::Write as _;
use std::path::Path;

use super::plan::{Plan, RenderPlan};
use crate::error::CliError;

/// Quote for bash: single quotes, with embedded ones closed and escaped.
pub(super) fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"/._-+=:,@".contains(&b))
    {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

pub(super) fn sh_path(p: &Path) -> String {
    sh_quote(&p.to_string_lossy())
}

/// `#SBATCH` lines are split on whitespace and their paths expand `%`
/// patterns: a work folder must avoid both.
pub(super) fn check_directive_path(p: &Path) -> Result<(), CliError> {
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

/// The lines every job shares: name, log, limits, partition, extras.
pub(super) fn header(
    plan_args: &JobOptions,
    name: &str,
    log: &Path,
    array: Option<&str>,
) -> String {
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
pub(super) fn body(status_dir: &Path, status_name: &str, setup: &str, command: &str) -> String {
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
pub(super) struct JobOptions {
    pub(super) time: String,
    pub(super) cpus: u32,
    pub(super) partition: Option<String>,
    pub(super) sbatch_args: Vec<String>,
}

pub(super) fn check_job_options(o: &JobOptions) -> Result<(), CliError> {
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
pub(super) fn scripts(plan: &Plan, o: &JobOptions) -> Vec<(&'static str, String)> {
    let mut out = vec![
        ("shards", shard_script(plan, o)),
        ("merge", merge_script(plan, o)),
    ];
    if let Some(r) = &plan.render {
        out.push(("render", render_script(plan, r, o)));
    }
    out
}

/// The shard job array: task `i` runs `wisp run --shard i/N --resume`.
fn shard_script(plan: &Plan, o: &JobOptions) -> String {
    let w = &plan.workdir;
    let wisp = sh_path(&plan.wisp);
    let n = plan.shards;
    let formats = plan.formats.join(",");
    let mut shards = header(
        o,
        "wisp-shards",
        &w.join("logs").join("shard-%a-job%A.log"),
        Some(&format!("0-{}", n - 1)),
    );
    shards.push_str(&format!(
        "# wisp farm: shard $SLURM_ARRAY_TASK_ID of {n} of {}\n",
        plan.scene.display()
    ));
    shards.push_str(&body(
        &w.join("status"),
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
    shards
}

/// The merge job's command. With usd asked for, the shards have their own
/// stages: a usd-only run gets just the referencing stage in `cache/` (no
/// copy of the points); with other formats too, the full merge into `cache/`
/// is followed by the referencing stage in `usd/`.
fn merge_command(plan: &Plan) -> String {
    let wisp = sh_path(&plan.wisp);
    let inputs: Vec<String> = (0..plan.shards)
        .map(|i| sh_path(&plan.shard_dir(i)))
        .collect();
    let inputs = inputs.join(" ");
    let cache = sh_path(&plan.cache_dir());
    let reference = |out: &str| format!("{wisp} merge --format usd {inputs} --out {out}");
    if plan.formats.iter().all(|f| f == "usd") {
        return reference(&cache);
    }
    let full = format!("{wisp} merge {inputs} --out {cache}");
    if plan.formats.iter().any(|f| f == "usd") {
        format!(
            "{full} && {}",
            reference(&sh_path(&plan.workdir.join("usd")))
        )
    } else {
        full
    }
}

/// The merge job: `wisp merge` of every shard into the cache.
fn merge_script(plan: &Plan, o: &JobOptions) -> String {
    let w = &plan.workdir;
    let n = plan.shards;
    let mut merge = header(
        o,
        "wisp-merge",
        &w.join("logs").join("merge-job%j.log"),
        None,
    );
    merge.push_str(&format!(
        "# wisp farm: merge the {n} shards of {}\n",
        plan.scene.display()
    ));
    merge.push_str(&body(&w.join("status"), "merge", "", &merge_command(plan)));
    merge
}

/// The render job array: task `k` renders its frame range.
fn render_script(plan: &Plan, r: &RenderPlan, o: &JobOptions) -> String {
    let w = &plan.workdir;
    let mut render = header(
        o,
        "wisp-render",
        &w.join("logs").join("render-%a-job%A.log"),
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
        &w.join("status"),
        "render-$task",
        &setup,
        &format!(
            "{} render {} --engine {} --frames \"$first..$last\" --size {}x{} --out {}",
            sh_path(&plan.wisp),
            sh_path(&plan.cache_dir()),
            r.engine.name(),
            r.size[0],
            r.size[1],
            sh_path(&plan.render_dir())
        ),
    ));
    render
}
