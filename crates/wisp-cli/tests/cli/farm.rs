//! `wisp farm` on Slurm.
//!
//! The first tests need no Slurm: the scripts a dry run writes, and the
//! one-line errors (no sbatch, a failing sbatch, bad arguments, a folder that
//! is not a farm). The end-to-end test starts a private one-node cluster
//! (scripts/slurm/cluster.sh: Debian's slurm-wlm and munge, installed by
//! scripts/slurm/install.sh when missing), farms `samples/letter_s.json` in
//! 3 shards with POV-Ray rendering, compares the merged cache with a local
//! `wisp run` byte for byte and looks at the pictures; then it makes one
//! shard fail, checks that the merge and render did not run and that
//! `wisp farm status` names the shard, retries, and checks the cache again.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{root, stderr, wisp_env};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn scene() -> PathBuf {
    std::fs::canonicalize(root().join("samples/letter_s.json")).unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Exit 2 and exactly one line on stderr that contains `needle`.
fn assert_user_error(o: &Output, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "one line expected: {err}"
    );
    assert!(err.contains(needle), "{needle:?} not in {err:?}");
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn dry_run_writes_the_three_scripts_and_submits_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("w");
    // No sbatch on PATH: a dry run does not need one.
    let o = wisp_env(
        &[
            "farm",
            p(&scene()),
            "--shards",
            "4",
            "--render",
            "povray",
            "--frames",
            "10..30",
            "--frames-per-task",
            "8",
            "--workdir",
            p(&work),
            "--partition",
            "sim",
            "--time",
            "00:30:00",
            "--sbatch-arg=--mem=2G",
            "--dry-run",
        ],
        &[("PATH", p(tmp.path()))],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let shards = std::fs::read_to_string(work.join("scripts/shards.sbatch")).unwrap();
    let merge = std::fs::read_to_string(work.join("scripts/merge.sbatch")).unwrap();
    let render = std::fs::read_to_string(work.join("scripts/render.sbatch")).unwrap();
    let w = p(&work);
    for line in [
        "#SBATCH --array=0-3".to_string(),
        "#SBATCH --partition=sim".into(),
        "#SBATCH --time=00:30:00".into(),
        "#SBATCH --mem=2G".into(),
        format!("#SBATCH --output={w}/logs/shard-%a-job%A.log"),
    ] {
        assert!(shards.lines().any(|l| l == line), "{line} not in\n{shards}");
    }
    assert!(shards.contains("--shard \"$task/4\""));
    assert!(shards.contains("--format glb,pov"), "pov added for POV-Ray");
    assert!(merge.contains(&format!(
        "merge {w}/shards/shard-0-of-4 {w}/shards/shard-1-of-4 {w}/shards/shard-2-of-4 {w}/shards/shard-3-of-4 --out {w}/cache"
    )));
    // Frames 10..30 by 8: 10..17, 18..25, 26..30.
    assert!(render.contains("#SBATCH --array=0-2"), "{render}");
    assert!(render.contains("first=$(( 10 + task * 8 ))"));
    assert!(render.contains("if [ \"$last\" -gt 30 ]; then last=30; fi"));
    assert!(out.contains(&format!(
        "MERGE=$(sbatch --parsable --dependency=afterok:$SHARDS --kill-on-invalid-dep=yes {w}/scripts/merge.sbatch)"
    )), "{out}");
    assert!(out.contains("--dependency=afterok:$MERGE"));
    dry_run_plan_serves_status_and_retry(&work, &[("PATH", p(tmp.path()))]);

    // The render task arithmetic, run by bash as Slurm would.
    for (task, want) in [(0, "10 17"), (2, "26 30")] {
        let o = Command::new("bash")
            .arg("-c")
            .arg(
                render
                    .lines()
                    .filter(|l| {
                        l.starts_with("first=") || l.starts_with("last=") || l.starts_with("if ")
                    })
                    .chain(std::iter::once("echo $first $last"))
                    .collect::<Vec<_>>()
                    .join("\n"),
            )
            .env("task", task.to_string())
            .output()
            .unwrap();
        assert_eq!(stdout(&o).trim(), want);
    }
}

/// A dry run writes `farm.json` without job ids (issue 22): `status` shows
/// the exit codes of jobs submitted by hand without asking a queue, `retry
/// --dry-run` lists what did not finish, and a new dry run may replace it.
fn dry_run_plan_serves_status_and_retry(work: &Path, no_slurm: &[(&str, &str)]) {
    let plan: serde_json::Value =
        serde_json::from_slice(&std::fs::read(work.join("farm.json")).unwrap()).unwrap();
    assert_eq!(plan["shards"], 4);
    assert_eq!(
        plan["submissions"],
        serde_json::json!([]),
        "nothing submitted"
    );
    for i in 0..4 {
        std::fs::write(work.join(format!("status/shard-{i}.exit")), "0\n").unwrap();
    }
    let o = wisp_env(&["farm", "status", p(work)], no_slurm);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("shards  4 done"), "{out}");
    assert!(out.contains("merge      not submitted"), "{out}");
    assert!(out.contains("state   waiting"), "{out}");
    std::fs::write(work.join("status/shard-2.exit"), "2\n").unwrap();
    let o = wisp_env(&["farm", "status", p(work), "--json"], no_slurm);
    let st: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(st["state"], "failed", "{st:#}");
    assert_eq!(st["shards"][2]["exit"], 2, "{st:#}");
    let o = wisp_env(&["farm", "retry", p(work), "--dry-run"], no_slurm);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("SHARDS=$(sbatch --parsable --array=2 "),
        "{}",
        stdout(&o)
    );
    let scene = scene();
    let again = [
        "farm",
        p(&scene),
        "--shards",
        "2",
        "--workdir",
        p(work),
        "--dry-run",
    ];
    let o = wisp_env(&again, no_slurm);
    assert!(
        o.status.success(),
        "a dry run's plan is replaced: {}",
        stderr(&o)
    );
}

#[test]
fn bad_requests_are_one_line_and_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let s = scene();
    let work = tmp.path().join("w");
    let no_path = [("PATH", p(tmp.path()))];
    let base = ["farm", p(&s), "--shards", "3", "--workdir", p(&work)];

    let o = wisp_env(&base, &no_path);
    assert_user_error(&o, "sbatch not found on PATH");
    assert!(!work.exists(), "nothing written without sbatch");

    let mut args = base.to_vec();
    args.extend(["--render", "povray", "--frames", "90..120", "--dry-run"]);
    assert_user_error(&wisp_env(&args, &[]), "has frames 1..97");

    let mut args = base.to_vec();
    args.extend(["--render", "povray", "--format", "ply", "--dry-run"]);
    assert_user_error(&wisp_env(&args, &[]), "--render povray needs pov frames");

    let o = wisp_env(&["farm", p(&s), "--shards", "0", "--dry-run"], &[]);
    assert_user_error(&o, "--shards must be at least 1");

    let o = wisp_env(&["farm", p(&s), "--shards", "2", "--frames", "1..4"], &[]);
    assert_eq!(o.status.code(), Some(2), "--frames without --render");

    let missing = tmp.path().join("nope.json");
    let o = wisp_env(&["farm", p(&missing), "--shards", "2", "--dry-run"], &[]);
    assert_user_error(&o, "nope.json");

    let o = wisp_env(&["farm", "status", p(tmp.path())], &[]);
    assert_user_error(&o, "not the work folder of a wisp farm submission");

    // An sbatch that refuses the job: its message, exit 2, no farm.json.
    let bin = tmp.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let fake = bin.join("sbatch");
    std::fs::write(
        &fake,
        "#!/bin/sh\necho 'sbatch: error: invalid partition specified: gpu' >&2\nexit 1\n",
    )
    .unwrap();
    Command::new("chmod").arg("+x").arg(&fake).status().unwrap();
    let path = format!("{}:/usr/bin:/bin", p(&bin));
    let o = wisp_env(&base, &[("PATH", &path)]);
    assert_user_error(&o, "invalid partition specified: gpu");
    assert!(!work.join("farm.json").exists());
}

fn write_tool(path: &Path, script: &str) {
    std::fs::write(path, script).unwrap();
    let o = Command::new("chmod").arg("+x").arg(path).status().unwrap();
    assert!(o.success());
}

/// The stand-in `sbatch` in `bin`: it numbers jobs from 101 up (the last id
/// in `counter`), logs its arguments to `calls` and answers like a cluster.
fn write_stand_in_sbatch(bin: &Path, calls: &Path, counter: &Path) {
    write_tool(
        &bin.join("sbatch"),
        &format!(
            "#!/bin/sh\nn=$(/bin/cat {c} 2>/dev/null || echo 100)\nn=$((n + 1))\necho $n > {c}\necho \"$*\" >> {calls}\necho \"$n;cluster\"\n",
            c = counter.display(),
            calls = calls.display()
        ),
    );
}

/// The first submission: three sbatch calls chained by dependencies, the
/// job ids printed, and a second submission into the same folder refused.
fn submit_three_shards_with_render(work: &Path, env: &[(&str, &str)], calls: &Path) {
    let o = wisp_env(
        &[
            "farm",
            p(&scene()),
            "--shards",
            "3",
            "--render",
            "povray",
            "--frames",
            "1..20",
            "--workdir",
            p(work),
        ],
        env,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let submitted = std::fs::read_to_string(calls).unwrap();
    let lines: Vec<&str> = submitted.lines().collect();
    assert_eq!(lines.len(), 3, "{submitted}");
    assert!(
        lines[0].starts_with("--parsable --array=0-2 "),
        "{submitted}"
    );
    assert!(lines[1].starts_with("--parsable --dependency=afterok:101 --kill-on-invalid-dep=yes "));
    assert!(lines[2].starts_with("--parsable --array=0-1 --dependency=afterok:102 "));
    let out = stdout(&o);
    assert!(
        out.contains("shards  job 101 ") && out.contains("render  job 103 "),
        "{out}"
    );
    // Submitting into the same folder again is refused.
    let again = wisp_env(
        &["farm", p(&scene()), "--shards", "3", "--workdir", p(work)],
        env,
    );
    assert_user_error(&again, "already holds a farm submission");
}

/// Shard 0 succeeded, shard 1 failed with a message, shard 2 vanished; with
/// no squeue, status still reads the folder (with a warning) and retry refuses.
fn status_without_squeue(work: &Path, env: &[(&str, &str)]) {
    std::fs::write(work.join("status/shard-0.exit"), "0\n").unwrap();
    std::fs::write(work.join("status/shard-1.exit"), "1\n").unwrap();
    std::fs::write(
        work.join("logs/shard-1-job101.log"),
        "wisp farm: start\nwisp: disk quota exceeded\nwisp farm: exit 1\n",
    )
    .unwrap();

    let o = wisp_env(&["farm", "status", p(work), "--json"], env);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("squeue not found"), "{}", stderr(&o));
    let st: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(st["state"], "failed");
    assert_eq!(st["shards"][0]["state"], "done");
    assert_eq!(st["shards"][1]["exit"], 1);
    assert_eq!(
        st["shards"][1]["last_log_line"],
        "wisp: disk quota exceeded"
    );
    assert_eq!(st["shards"][2]["state"], "lost");
    assert_eq!(st["merge"]["because"], "shard 1, 2 did not succeed");
    assert_eq!(st["render"][1]["frames"], serde_json::json!([11, 20]));
    assert_user_error(
        &wisp_env(&["farm", "retry", p(work)], env),
        "squeue not found",
    );
}

/// Shard 2 still running (a stand-in squeue prints `queue`): status says
/// so, retry waits.
fn status_while_shard_2_runs(work: &Path, env: &[(&str, &str)], queue: &Path) {
    std::fs::write(queue, "101_2|RUNNING|None\n102|PENDING|Dependency\n").unwrap();
    let o = wisp_env(&["farm", "status", p(work)], env);
    let text = stdout(&o);
    assert!(text.contains("shard 2    running  job 101_2"), "{text}");
    assert!(
        text.contains("merge      pending (Dependency)  job 102"),
        "{text}"
    );
    assert!(text.contains("state   running"), "{text}");
    assert_user_error(
        &wisp_env(&["farm", "retry", p(work)], env),
        "still queued or running (101_2, 102)",
    );
}

/// Shard 2 ended without an exit code: retry reruns shards 1 and 2, the
/// merge after them and every render task after the merge.
fn retry_reruns_failed_and_lost_shards(
    work: &Path,
    env: &[(&str, &str)],
    queue: &Path,
    calls: &Path,
) {
    std::fs::write(queue, "").unwrap();
    let o = wisp_env(&["farm", "retry", p(work), "--dry-run"], env);
    assert!(
        stdout(&o).contains("SHARDS=$(sbatch --parsable --array=1-2 "),
        "{}",
        stdout(&o)
    );
    let o = wisp_env(&["farm", "retry", p(work)], env);
    assert!(o.status.success(), "{}", stderr(&o));
    let submitted = std::fs::read_to_string(calls).unwrap();
    let retry: Vec<&str> = submitted.lines().skip(3).collect();
    assert_eq!(retry.len(), 3, "{submitted}");
    assert!(
        retry[0].starts_with("--parsable --array=1-2 "),
        "{submitted}"
    );
    assert!(retry[1].starts_with("--parsable --dependency=afterok:104 "));
    assert!(retry[2].starts_with("--parsable --array=0-1 --dependency=afterok:105 "));
    assert!(
        !work.join("status/shard-1.exit").exists(),
        "stale exit code removed"
    );
    assert!(work.join("status/shard-0.exit").exists(), "done shard kept");
}

/// Everything recorded 0: complete, nothing to retry, no further sbatch call.
fn complete_leaves_nothing_to_retry(work: &Path, env: &[(&str, &str)], calls: &Path) {
    for f in ["shard-1", "shard-2", "merge", "render-0", "render-1"] {
        std::fs::write(work.join(format!("status/{f}.exit")), "0\n").unwrap();
    }
    let st: serde_json::Value =
        serde_json::from_slice(&wisp_env(&["farm", "status", p(work), "--json"], env).stdout)
            .unwrap();
    assert_eq!(st["state"], "complete", "{st:#}");
    assert_eq!(st["shards"][1]["job"], "104_1", "the retry's job");
    let o = wisp_env(&["farm", "retry", p(work)], env);
    assert!(stdout(&o).contains("nothing to retry"));
    assert_eq!(std::fs::read_to_string(calls).unwrap().lines().count(), 6);
}

/// Status and retry read exit codes, logs and the queue. Here sbatch and
/// squeue are stand-ins that log their arguments and print what a
/// cluster would, so every branch runs without Slurm.
#[test]
fn status_and_retry_from_exit_codes_and_the_queue() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = tmp.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let calls = tmp.path().join("sbatch.calls");
    let counter = tmp.path().join("next_id");
    write_stand_in_sbatch(&bin, &calls, &counter);
    // Only the stand-ins on PATH (they call tools by absolute path), so an
    // installed Slurm cannot answer in their place.
    let env = [("PATH", p(&bin))];
    let work = tmp.path().join("w");
    submit_three_shards_with_render(&work, &env, &calls);
    status_without_squeue(&work, &env);

    let queue = tmp.path().join("queue");
    write_tool(
        &bin.join("squeue"),
        &format!("#!/bin/sh\n/bin/cat {}\n", queue.display()),
    );
    status_while_shard_2_runs(&work, &env, &queue);
    retry_reruns_failed_and_lost_shards(&work, &env, &queue, &calls);
    complete_leaves_nothing_to_retry(&work, &env, &calls);
}

// ---------------------------------------------------------------- Slurm

/// The private cluster; stopped on drop, also when an assertion fails.
struct Cluster {
    dir: PathBuf,
    conf: String,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        let o = Command::new("bash")
            .arg(root().join("scripts/slurm/cluster.sh"))
            .args(["start", p(dir)])
            .output()
            .unwrap();
        assert!(o.status.success(), "cluster start: {}", stderr(&o));
        let conf = stdout(&o)
            .lines()
            .find_map(|l| l.strip_prefix("export SLURM_CONF="))
            .expect("SLURM_CONF printed")
            .to_string();
        Cluster {
            dir: dir.to_path_buf(),
            conf,
        }
    }

    fn env(&self) -> [(&str, &str); 1] {
        [("SLURM_CONF", self.conf.as_str())]
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(root().join("scripts/slurm/cluster.sh"))
            .args(["stop", p(&self.dir)])
            .status();
    }
}

fn status_json(work: &Path, cluster: &Cluster) -> serde_json::Value {
    let o = wisp_env(&["farm", "status", p(work), "--json"], &cluster.env());
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Polls until nothing is queued or running. The deadline only keeps a
/// broken cluster from hanging the suite; it measures nothing.
fn wait(work: &Path, cluster: &Cluster) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let s = status_json(work, cluster);
        if s["state"] != "running" {
            return s;
        }
        assert!(
            Instant::now() < deadline,
            "jobs still running after 10 minutes: {s}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// Every file under `dir`, relative path -> bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(base: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let e = e.unwrap();
            let path = e.path();
            if path.is_dir() {
                walk(base, &path, out);
            } else {
                out.insert(
                    path.strip_prefix(base).unwrap().to_path_buf(),
                    std::fs::read(&path).unwrap(),
                );
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn assert_same_cache(merged: &Path, local: &Path) {
    let a = tree(merged);
    let b = tree(local);
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "same files"
    );
    assert!(
        a.len() > 97,
        "a frame file per frame and format: {}",
        a.len()
    );
    for (name, bytes) in &a {
        assert!(
            bytes == &b[name],
            "{} differs from the local run",
            name.display()
        );
    }
}

/// Fraction of pixels unlike the corner (background), and the luminance variance.
fn picture_stats(png: &Path) -> (f64, f64) {
    let img = image::open(png)
        .unwrap_or_else(|e| panic!("{}: {e}", png.display()))
        .to_rgb8();
    let bg = *img.get_pixel(0, 0);
    let n = (img.width() * img.height()) as f64;
    let lum: Vec<f64> = img
        .pixels()
        .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
        .collect();
    let mean = lum.iter().sum::<f64>() / n;
    let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / n;
    let differs = img
        .pixels()
        .filter(|p| p.0.iter().zip(bg.0).any(|(a, b)| a.abs_diff(b) > 12))
        .count() as f64
        / n;
    (differs, var)
}

/// A Slurm client command against the test cluster; must succeed.
fn slurm(cluster: &Cluster, tool: &str, args: &[&str]) {
    let o = Command::new(tool)
        .args(args)
        .env("SLURM_CONF", &cluster.conf)
        .output()
        .unwrap();
    assert!(o.status.success(), "{tool} {args:?}: {}", stderr(&o));
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| stdout(&o).trim() == "0")
        .unwrap_or(false)
}

/// Whether the end-to-end test can run: root (slurmd must run as root to
/// start jobs), Slurm installed (install.sh installs it when missing) and
/// POV-Ray present. Prints a SKIPPED line when not root.
fn slurm_and_povray_ready() -> bool {
    if !is_root() {
        eprintln!(
            "SKIPPED slurm_end_to_end: needs root (slurmd must run as root to start jobs); CI runs as root"
        );
        return false;
    }
    let install = Command::new("bash")
        .arg(root().join("scripts/slurm/install.sh"))
        .output()
        .unwrap();
    assert!(install.status.success(), "{}", stderr(&install));
    if Command::new("povray").arg("--version").output().is_err() {
        panic!("povray is missing: scripts/install-vdb-deps.sh installs it");
    }
    true
}

/// The reference: the same scene and formats run on this machine into `local`.
fn run_locally(s: &Path, local: &Path) {
    let o = wisp_env(
        &["run", p(s), "--out", p(local), "--format", "glb,pov", "-q"],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

/// `wisp farm` of `s` in 3 shards with a POV-Ray render of frames 61..64
/// (2 frames a task) into `work`.
fn farm_with_render(s: &Path, work: &Path, cluster: &Cluster) -> Output {
    wisp_env(
        &[
            "farm",
            p(s),
            "--shards",
            "3",
            "--render",
            "povray",
            "--frames",
            "61..64",
            "--frames-per-task",
            "2",
            "--size",
            "160x90",
            "--format",
            "glb,pov",
            "--workdir",
            p(work),
        ],
        &cluster.env(),
    )
}

/// The farm's record of its submissions, `work/farm.json`.
fn farm_plan(work: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(work.join("farm.json")).unwrap()).unwrap()
}

/// Frames 61..64 rendered to pictures that show particles (neither empty
/// nor flat), and no frame outside the range.
fn assert_rendered_pictures(work: &Path) {
    for f in 61..=64 {
        let png = work.join(format!("render/frame_{f:04}.png"));
        let (cover, var) = picture_stats(&png);
        assert!(
            cover > 0.01 && cover < 0.9,
            "{}: {cover} of the pixels show particles",
            png.display()
        );
        assert!(
            var > 10.0,
            "{}: flat picture (variance {var})",
            png.display()
        );
    }
    assert!(!work.join("render/frame_0060.png").exists());
    assert!(!work.join("render/frame_0065.png").exists());
}

/// Step 1: Everything succeeds: the three stages submitted, the merged cache equal
/// to the local run, the pictures rendered and every shard log ending in exit 0.
fn farm_succeeds(s: &Path, w1: &Path, local: &Path, cluster: &Cluster) {
    let o = farm_with_render(s, w1, cluster);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for stage in ["shards  job ", "merge   job ", "render  job "] {
        assert!(out.contains(stage), "{stage} not in {out}");
    }
    let plan = farm_plan(w1);
    let shard_job = plan["submissions"][0]["shards"]["job"].as_str().unwrap();
    assert!(out.contains(&format!("shards  job {shard_job} ")), "{out}");
    let st = wait(w1, cluster);
    assert_eq!(st["state"], "complete", "{st:#}");
    assert_same_cache(&w1.join("cache"), local);
    assert_rendered_pictures(w1);
    for i in 0..3 {
        let log = w1.join(format!("logs/shard-{i}-job{shard_job}.log"));
        let text = std::fs::read_to_string(&log).unwrap();
        assert!(
            text.contains("wisp farm: exit 0"),
            "{}: {text}",
            log.display()
        );
    }
}

/// Step 2: Shard 1 fails: its output folder (`blocker`) is taken by something
/// that is not a cache, which wisp refuses to replace (exit 2, a real user
/// error). The merge and render do not run, and status says why.
fn farm_with_failing_shard(s: &Path, w2: &Path, blocker: &Path, cluster: &Cluster) {
    std::fs::create_dir_all(blocker).unwrap();
    std::fs::write(blocker.join("notes.txt"), "not a cache").unwrap();
    let o = farm_with_render(s, w2, cluster);
    assert!(o.status.success(), "{}", stderr(&o));
    let st = wait(w2, cluster);
    assert_eq!(st["state"], "failed", "{st:#}");
    let shards = st["shards"].as_array().unwrap();
    assert_eq!(shards[0]["state"], "done");
    assert_eq!(shards[1]["state"], "failed");
    assert_eq!(shards[1]["exit"], 2);
    assert!(
        shards[1]["last_log_line"]
            .as_str()
            .unwrap()
            .contains("is not a wisp cache"),
        "{st:#}"
    );
    assert_eq!(shards[2]["state"], "done");
    assert_eq!(st["merge"]["state"], "not_run", "{st:#}");
    assert_eq!(st["merge"]["because"], "shard 1 did not succeed");
    for r in st["render"].as_array().unwrap() {
        assert_eq!(r["state"], "not_run", "{st:#}");
    }
    assert!(!w2.join("cache").exists(), "the merge must not have run");
    assert!(!w2.join("status/merge.exit").exists());
    assert!(!w2.join("render").join("frame_0061.png").exists());
    assert_merge_cancelled(&st, cluster);
    assert_status_names_failed_shard(w2, shards[1]["job"].as_str().unwrap(), cluster);
}

/// The dependents of a failed shard were cancelled by Slurm, not left pending.
fn assert_merge_cancelled(st: &serde_json::Value, cluster: &Cluster) {
    let merge_job = st["merge"]["job"].as_str().unwrap().to_string();
    let o = Command::new("scontrol")
        .args(["show", "job", &merge_job])
        .env("SLURM_CONF", &cluster.conf)
        .output()
        .unwrap();
    let show = stdout(&o);
    assert!(show.contains("JobState=CANCELLED"), "{show}");
}

/// The text status names the failed shard 1 (its job `shard_job`, exit code
/// and log), why the merge did not run, and the retry command.
fn assert_status_names_failed_shard(w2: &Path, shard_job: &str, cluster: &Cluster) {
    let o = wisp_env(&["farm", "status", p(w2)], &cluster.env());
    let text = stdout(&o);
    assert!(o.status.success());
    assert!(
        text.contains(&format!("shard 1    failed (exit 2)  job {shard_job}")),
        "{text}"
    );
    assert!(text.contains("logs/shard-1-job"), "{text}");
    assert!(
        text.contains("merge      not run: shard 1 did not succeed"),
        "{text}"
    );
    assert!(
        text.contains(&format!("retry   wisp farm retry {}", p(w2))),
        "{text}"
    );
}

/// Step 3: Fix the cause, retry: only shard 1, then the merge and the render;
/// after that there is nothing to retry.
fn retry_after_fix(w2: &Path, blocker: &Path, local: &Path, cluster: &Cluster) {
    std::fs::remove_dir_all(blocker).unwrap();
    let o = wisp_env(&["farm", "retry", p(w2)], &cluster.env());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("(1 tasks: 1)"), "{}", stdout(&o));
    let plan = farm_plan(w2);
    let retry = &plan["submissions"][1];
    assert_eq!(retry["shards"]["tasks"], serde_json::json!([1]));
    assert_eq!(retry["render"]["tasks"], serde_json::json!([0, 1]));
    let st = wait(w2, cluster);
    assert_eq!(st["state"], "complete", "{st:#}");
    assert_same_cache(&w2.join("cache"), local);
    for f in 61..=64 {
        assert!(w2.join(format!("render/frame_{f:04}.png")).exists());
    }
    let o = wisp_env(&["farm", "retry", p(w2)], &cluster.env());
    assert!(stdout(&o).contains("nothing to retry"), "{}", stdout(&o));
}

/// Step 4: A shard killed before it recorded anything (here: cancelled while
/// held, so no race with the scheduler). Status calls it lost, the merge
/// is cancelled; retry reruns only that shard.
fn lost_shard_and_retry(s: &Path, w3: &Path, local: &Path, cluster: &Cluster) {
    let o = wisp_env(
        &[
            "farm",
            p(s),
            "--shards",
            "3",
            "--format",
            "glb,pov",
            "--workdir",
            p(w3),
            "--sbatch-arg=--hold",
        ],
        &cluster.env(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let plan = farm_plan(w3);
    let shards_job = plan["submissions"][0]["shards"]["job"].as_str().unwrap();
    let merge_job = plan["submissions"][0]["merge"]["job"].as_str().unwrap();
    let st = status_json(w3, cluster);
    assert_eq!(st["state"], "running");
    assert!(
        st["shards"][0]["reason"].as_str().unwrap().contains("Held"),
        "{st:#}"
    );
    slurm(cluster, "scancel", &[&format!("{shards_job}_1")]);
    slurm(cluster, "scontrol", &["release", shards_job, merge_job]);
    let st = wait(w3, cluster);
    assert_eq!(st["state"], "failed", "{st:#}");
    assert_eq!(st["shards"][1]["state"], "lost", "{st:#}");
    assert_eq!(st["shards"][0]["state"], "done");
    assert_eq!(st["merge"]["state"], "not_run", "{st:#}");
    assert!(!w3.join("cache").exists());
    let o = wisp_env(&["farm", "retry", p(w3)], &cluster.env());
    assert!(o.status.success(), "{}", stderr(&o));
    let plan = farm_plan(w3);
    let retry = &plan["submissions"][1];
    assert_eq!(retry["shards"]["tasks"], serde_json::json!([1]));
    // The scripts still say --hold: release the retry as well.
    let ids = [
        retry["shards"]["job"].as_str().unwrap(),
        retry["merge"]["job"].as_str().unwrap(),
    ];
    slurm(cluster, "scontrol", &["release", ids[0], ids[1]]);
    let st = wait(w3, cluster);
    assert_eq!(st["state"], "complete", "{st:#}");
    assert_same_cache(&w3.join("cache"), local);
}

/// Stops the cluster; the daemons the test started are gone after it.
fn stop_and_assert_daemons_gone(cluster: Cluster) {
    let pids: Vec<String> = ["slurmctld", "slurmd", "munged"]
        .iter()
        .map(|d| std::fs::read_to_string(cluster.dir.join(format!("{d}.pid"))).unwrap())
        .collect();
    drop(cluster);
    for pid in pids {
        assert!(
            !Path::new(&format!("/proc/{}", pid.trim())).exists(),
            "daemon {pid} still runs"
        );
    }
}

#[test]
fn slurm_end_to_end_shards_merge_render_fail_and_retry() {
    if !slurm_and_povray_ready() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let cluster = Cluster::start(&tmp.path().join("cluster"));
    let s = scene();
    let local = tmp.path().join("local");
    run_locally(&s, &local);

    farm_succeeds(&s, &tmp.path().join("w1"), &local, &cluster);
    let w2 = tmp.path().join("w2");
    let blocker = w2.join("shards/shard-1-of-3");
    farm_with_failing_shard(&s, &w2, &blocker, &cluster);
    retry_after_fix(&w2, &blocker, &local, &cluster);
    lost_shard_and_retry(&s, &tmp.path().join("w3"), &local, &cluster);
    stop_and_assert_daemons_gone(cluster);
}
