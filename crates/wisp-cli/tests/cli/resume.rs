//! Interrupted runs: a run killed (SIGKILL) or stopped (Ctrl-C) mid-way
//! leaves no complete-looking cache, and `wisp run --resume` continues it
//! from its last checkpoint into a cache byte-identical to an uninterrupted
//! run — for every format that carries state across frames (pc2, pov), for
//! density keyframes, morphs and shards. Resuming with other settings or from a
//! damaged checkpoint is refused with exit 2.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{assert_same_files, ok, refused, root, run_args};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The hidden folders beside `out`.
fn partials(parent: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(parent)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .contains(".partial-")
        })
        .collect()
}

/// Starts a run and waits until it has written a checkpoint and at least
/// `frames` frame files after it began; returns the child, which the caller
/// signals and waits for.
#[allow(clippy::zombie_processes)] // returned to the caller, which waits
fn start_and_wait(args: &[&str], parent: &Path, frames: usize) -> Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_wisp"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start wisp");
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let ready = partials(parent).iter().any(|p| {
            p.join("checkpoint.wisp").exists()
                && std::fs::read_dir(p).map_or(0, |d| d.count()) > frames
        });
        if ready {
            return child;
        }
        if Instant::now() >= deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("no checkpoint appeared");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &mut Child, sig: &str) -> std::process::ExitStatus {
    let pid = child.id().to_string();
    let st = Command::new("kill").args([sig, &pid]).status().unwrap();
    assert!(st.success());
    child.wait().unwrap()
}

fn killed_then_resumed(sample: &str, formats: &str, extra: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let scene = root().join(format!("samples/{sample}.json"));
    let whole = tmp.path().join("whole");
    let mut args = run_args(&scene, &whole, &["--format", formats, "-q"]);
    args.extend(extra);
    ok(&args);

    let out = tmp.path().join("res");
    let mut args = run_args(
        &scene,
        &out,
        &[
            "--format",
            formats,
            "--checkpoint-every",
            "3",
            "--threads",
            "1",
        ],
    );
    args.extend(extra);
    let mut child = start_and_wait(&args, tmp.path(), 12);
    let status = signal(&mut child, "-KILL");
    assert!(!status.success());
    // Nothing that looks like a cache: no folder at --out, no manifest.
    assert!(!out.exists(), "a killed run left {}", out.display());
    let left = partials(tmp.path());
    assert_eq!(left.len(), 1);
    assert!(!left[0].join("manifest.json").exists());

    let mut args = run_args(&scene, &out, &["--format", formats, "--resume"]);
    args.extend(extra);
    let err = ok(&args);
    assert!(err.contains("resuming"), "{err}");
    assert!(partials(tmp.path()).is_empty());
    assert_same_files(&out, &whole, "resumed cache");
}

#[test]
fn a_killed_run_resumes_into_the_same_cache() {
    killed_then_resumed("drift_and_return", "glb,ply,pc2,pov", &[]);
}

#[test]
fn a_killed_density_run_resumes_into_the_same_cache() {
    killed_then_resumed("density_split", "glb,pc2", &[]);
}

#[test]
fn a_killed_morph_run_resumes_into_the_same_cache() {
    // The morph starts at frame 6: the checkpoint holds its temporary targets.
    killed_then_resumed("ball_to_torus", "glb,pc2", &[]);
}

#[test]
fn a_killed_shard_resumes_into_the_same_shard_cache() {
    // Routes around the ball (in the checkpoint) and a velocity keyframe.
    killed_then_resumed("obstacle", "glb", &["--shard", "1/2"]);
}

#[test]
fn a_killed_staggered_run_resumes_into_the_same_cache() {
    // The stagger starts at frame 7: the checkpoint holds each member's end.
    killed_then_resumed("wipe", "glb", &[]);
}

#[test]
fn a_killed_instanced_run_resumes_into_the_same_cache() {
    // Spinning cards written as instanced glb: the checkpoint holds the
    // orientations, spins and aims.
    killed_then_resumed("confetti", "glb", &[]);
}

#[test]
fn ctrl_c_keeps_a_hidden_resumable_folder_and_refuses_other_settings() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = root().join("samples/drift_and_return.json");
    let out = tmp.path().join("res");
    let mut child = start_and_wait(
        &run_args(
            &scene,
            &out,
            &[
                "--format",
                "glb,pc2",
                "--checkpoint-every",
                "4",
                "--threads",
                "1",
            ],
        ),
        tmp.path(),
        8,
    );
    let status = signal(&mut child, "-INT");
    assert_eq!(status.code(), Some(130));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(err.contains("--resume"), "{err}");
    assert!(!out.exists());
    assert_eq!(partials(tmp.path()).len(), 1);

    // Other formats: refused, the interrupted run left as it was.
    let e = refused(&run_args(&scene, &out, &["--format", "glb", "--resume"]));
    assert!(e.contains("other formats"), "{e}");
    assert!(!out.exists());
    assert_eq!(partials(tmp.path()).len(), 1);

    // A damaged checkpoint: refused, naming it.
    let ck = partials(tmp.path())[0].join("checkpoint.wisp");
    let mut bytes = std::fs::read(&ck).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&ck, &bytes).unwrap();
    let e = refused(&run_args(
        &scene,
        &out,
        &["--format", "glb,pc2", "--resume"],
    ));
    assert!(
        e.contains("checkpoint.wisp") && e.contains("damaged"),
        "{e}"
    );
    assert!(!out.exists());

    // Without --resume the run starts over and clears the old folder.
    ok(&run_args(&scene, &out, &["--format", "glb,pc2", "-q"]));
    assert!(partials(tmp.path()).is_empty());
    assert!(out.join("manifest.json").exists());
    // --resume with nothing to resume starts a run.
    let out2 = tmp.path().join("fresh");
    let e = ok(&run_args(
        &scene,
        &out2,
        &["--format", "glb,pc2", "--resume"],
    ));
    assert!(e.contains("no interrupted run"), "{e}");
    assert_same_files(&out2, &out, "resumed cache");
}

/// A frame written before the checkpoint and then cut short or lost (the
/// checkpoint records every frame's length, after syncing them): `--resume`
/// refuses, naming the frame, where it used to commit a damaged cache.
#[test]
fn a_frame_cut_flipped_or_lost_before_the_checkpoint_is_refused_on_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = root().join("samples/drift_and_return.json");
    let out = tmp.path().join("res");
    let args = run_args(
        &scene,
        &out,
        &[
            "--format",
            "glb",
            "--checkpoint-every",
            "3",
            "--threads",
            "1",
        ],
    );
    let mut child = start_and_wait(&args, tmp.path(), 8);
    assert!(!signal(&mut child, "-KILL").success());
    let hidden = partials(tmp.path())[0].clone();
    let resume = run_args(&scene, &out, &["--format", "glb", "--resume"]);
    let first = hidden.join("frame_0001.glb");
    let bytes = std::fs::read(&first).unwrap();
    std::fs::write(&first, &bytes[..bytes.len() - 100]).unwrap();
    let e = refused(&resume);
    assert!(
        e.contains("frame_0001.glb: holds") && e.contains("when the checkpoint was written"),
        "{e}"
    );
    assert!(e.contains("run without --resume"), "{e}");
    // The same length with one bit flipped: the CRC-32 finds it.
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x10;
    std::fs::write(&first, &flipped).unwrap();
    let e = refused(&resume);
    assert!(
        e.contains("frame_0001.glb: has CRC-32") && e.contains("when the checkpoint was written"),
        "{e}"
    );
    std::fs::write(&first, &bytes).unwrap();
    std::fs::remove_file(hidden.join("frame_0002.glb")).unwrap();
    let e = refused(&resume);
    assert!(e.contains("frame_0002.glb: is missing"), "{e}");
    assert!(!out.exists());
}

#[test]
fn a_killed_run_with_births_deaths_and_motion_resumes_into_the_same_cache() {
    // Particles born and dying every step, a swinging paddle, a rising word:
    // the checkpoint holds the population (deaths postponed by the keyframe).
    killed_then_resumed("sparks", "glb,ply", &[]);
}
