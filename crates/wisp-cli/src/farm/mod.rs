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
//! | `cache/` | the merged cache (as `wisp run` would write it); for a usd-only run, the stage referencing the shards' stages |
//! | `usd/` | with usd among other formats: the stage referencing the shards' stages |
//! | `render/frame_NNNN.png` | rendered frames |
//! | `logs/` | one log per task: `shard-I-job<id>.log`, `merge-job<id>.log`, `render-K-job<id>.log` |
//! | `status/` | one exit code per finished task: `shard-I.exit`, `merge.exit`, `render-K.exit` |

mod args;
mod plan;
mod scripts;
mod slurm;
mod status;

use std::path::{Path, PathBuf};

pub use args::{FarmAction, FarmArgs, FarmEngine, SubmitArgs};
use plan::{read_plan, resolve_formats, write_plan, Plan, RenderPlan, PLAN_FILE, PLAN_VERSION};
use scripts::{check_directive_path, check_job_options, scripts, JobOptions};
use slurm::{need_tool, print_submission, submit_work, Work};

use crate::error::CliError;

/// Examples shown by `wisp farm --help`.
pub const EXAMPLES: &str = "Examples:
  wisp farm samples/letter_s.json --shards 8 --dry-run
  wisp farm /shared/shot.json --shards 64 --partition sim --time 02:00:00 --cpus 8
  wisp farm /shared/shot.json --shards 16 --render povray --frames 1..240 --sbatch-arg=--mem=16G
  wisp farm status /shared/shot.farm
  wisp farm retry /shared/shot.farm";

/// `wisp farm ...`.
pub fn run(args: &FarmArgs) -> Result<(), CliError> {
    match &args.action {
        Some(FarmAction::Status { workdir, json }) => status::status(workdir, *json),
        Some(FarmAction::Retry { workdir, dry_run }) => status::retry(workdir, *dry_run),
        None => submit(&args.submit),
    }
}

pub(super) fn user_io(path: &Path, e: std::io::Error) -> CliError {
    CliError::user(format!("{}: {e}", path.display()))
}

/// An absolute path without requiring it to exist.
pub(super) fn absolute(path: &Path) -> Result<PathBuf, CliError> {
    std::path::absolute(path).map_err(|e| user_io(path, e))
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
    let mut plan = new_plan(a, scene, shards)?;
    let sbatch = if a.dry_run {
        None
    } else {
        Some(need_tool("sbatch")?)
    };
    write_scripts(&plan, &options, a.dry_run)?;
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
        // No job ids: `status` reads the exit codes the scripts record, and
        // `retry` resubmits what did not finish.
        write_plan(&plan)?;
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

/// The plan of a new submission, nothing submitted yet. The scene is checked
/// here, before anything is written or submitted, so a typo costs one line
/// rather than a farm of failed tasks.
fn new_plan(a: &SubmitArgs, scene: &Path, shards: u32) -> Result<Plan, CliError> {
    let loaded = wisp_scene::load(scene).map_err(|e| CliError::user(e.to_string()))?;
    let scene = std::fs::canonicalize(scene).map_err(|e| user_io(scene, e))?;
    let output = loaded.output();
    let scene_formats: Vec<String> = output
        .formats
        .iter()
        .map(|f| f.as_str().to_string())
        .collect();
    let formats = resolve_formats(a.format.as_deref(), &scene_formats, a.render)?;
    let render = render_plan(a, &scene, loaded.scene.frames)?;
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
    // A dry run's plan (nothing submitted) may be replaced.
    if workdir.join(PLAN_FILE).exists() && !read_plan(&workdir)?.submissions.is_empty() {
        return Err(CliError::user(format!(
            "{}: already holds a farm submission; see wisp farm status / retry, or pass another --workdir",
            workdir.display()
        )));
    }
    Ok(Plan {
        farm: PLAN_VERSION,
        scene,
        workdir,
        wisp,
        shards,
        formats,
        render,
        submissions: Vec::new(),
    })
}

/// The render jobs of `--render`, over `--frames` (default: all `frames`).
fn render_plan(a: &SubmitArgs, scene: &Path, frames: u32) -> Result<Option<RenderPlan>, CliError> {
    let Some(engine) = a.render else {
        return Ok(None);
    };
    let (first, last) = a.frames.unwrap_or((1, frames));
    if first < 1 || last > frames {
        return Err(CliError::user(format!(
            "--frames {first}..{last}: {} has frames 1..{frames}",
            scene.display()
        )));
    }
    Ok(Some(RenderPlan {
        engine,
        first,
        last,
        frames_per_task: a.frames_per_task,
        size: [a.size.0, a.size.1],
    }))
}

/// The work folder's subfolders and the batch scripts (printed too on a dry run).
fn write_scripts(plan: &Plan, options: &JobOptions, dry_run: bool) -> Result<(), CliError> {
    for sub in ["scripts", "logs", "status", "shards"] {
        let d = plan.workdir.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| user_io(&d, e))?;
    }
    for (stage, text) in scripts(plan, options) {
        let path = plan.script(stage);
        std::fs::write(&path, &text).map_err(|e| user_io(&path, e))?;
        if dry_run {
            out!("# ---- {}\n{text}", path.display());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::plan::*;
    use super::scripts::*;
    use super::slurm::*;
    use super::status::*;
    use super::*;
    use std::path::Path;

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
    fn a_usd_run_merges_into_a_referencing_stage() {
        let shards = "/shared/shot.farm/shards/shard-0-of-3 /shared/shot.farm/shards/shard-1-of-3 /shared/shot.farm/shards/shard-2-of-3";
        let mut p = plan(None);
        p.formats = vec!["usd".into()];
        let merge = &scripts(&p, &options())[1].1;
        let want = format!(
            "/opt/wisp/bin/wisp merge --format usd {shards} --out /shared/shot.farm/cache\n"
        );
        assert!(merge.contains(&want), "{merge}");
        p.formats = vec!["glb".into(), "usd".into()];
        let merge = &scripts(&p, &options())[1].1;
        let want = format!(
            "/opt/wisp/bin/wisp merge {shards} --out /shared/shot.farm/cache && /opt/wisp/bin/wisp merge --format usd {shards} --out /shared/shot.farm/usd\n"
        );
        assert!(merge.contains(&want), "{merge}");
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
