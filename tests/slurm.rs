//! The Slurm recipe against a real cluster (`deploy/slurm/one-node-cluster.sh start`, which
//! `.ci/run` does): a 4-task job array and its dependent merge give the bytes one process
//! writes; a task killed mid-run and resubmitted gives them too. Without a cluster these
//! tests are ignored by default, and fail when asked for.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn require_slurm() {
    let up = Command::new("sinfo").args(["-h", "-o", "%T"]).output().map(|o| o.status.success() && !o.stdout.is_empty()).unwrap_or(false);
    assert!(up, "no Slurm cluster answers (sinfo): start one with `deploy/slurm/one-node-cluster.sh start` (as root)");
}

fn slurm_script(name: &str) -> PathBuf {
    root().join("deploy/slurm").join(name)
}

fn run(cmd: &mut Command) -> Output {
    let o = cmd.env("ARSYNTH", env!("CARGO_BIN_EXE_arsynth")).output().unwrap();
    assert!(
        o.status.success(),
        "{:?} failed\nstdout: {}\nstderr: {}",
        cmd,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Twelve sequences of `frames` frames: twelve units, three per task of a 4-task array.
fn config(dir: &Path, frames: usize) -> PathBuf {
    let cfg = dir.join("config.toml");
    write(
        &cfg,
        &config_text(&format!(
            r#"
        seed = 31
        [sequences]
        per_scene = 12
        frames = {frames}
        objects = [1, 2]
        "#
        )),
    );
    cfg
}

fn sbatch_flags(dir: &Path) -> String {
    format!("--chdir={} --output={}/slurm-%j.out", dir.display(), dir.display())
}

#[test]
#[ignore = "needs a Slurm cluster (deploy/slurm/one-node-cluster.sh start; CI starts one)"]
fn an_array_job_and_its_merge_write_what_one_process_writes() {
    require_slurm();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), 4);
    let single = dir.path().join("single");
    assert_ok(&run_generate(&cfg, &single, &[]));
    let out = dir.path().join("sharded");
    let o = run(Command::new(slurm_script("submit.sh"))
        .env("SBATCH_FLAGS", sbatch_flags(dir.path()))
        .env_remove("ARSYNTH_CACHE_DIR")
        .args(["--wait", "4", out.to_str().unwrap(), "--", "generate", "--config", cfg.to_str().unwrap()]));
    assert!(String::from_utf8_lossy(&o.stdout).contains("merge job"), "{}", String::from_utf8_lossy(&o.stdout));
    let journals: Vec<String> =
        std::fs::read_dir(out.join(".arsynth/journal")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(journals.len(), 4, "one journal per array task: {journals:?}");
    assert_same_dataset(&single, &out);
    // The tasks shared the mesh cache beside the dataset: one summary, one set of levels.
    let entries: Vec<String> =
        files_under(&dir.path().join("arsynth-cache")).iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(entries.iter().filter(|e| e.starts_with("summary-") || e.starts_with("detail-")).count(), 2, "{entries:?}");
}

/// The lines of shard `index`'s journal beyond its header (0 before it exists).
fn units_journaled(out: &Path, index: usize) -> usize {
    std::fs::read_to_string(out.join(format!(".arsynth/journal/shard-{index:05}-of-00004.jsonl")))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

/// What the one task of an array job submitted with `--parsable` wrote
/// (`--output=DIR/slurm-%j.out`: a one-task array's task has the array's job id).
fn task_output(dir: &Path, submitted: &Output) -> String {
    let job = String::from_utf8_lossy(&submitted.stdout).trim().split(';').next().unwrap().to_string();
    let path = dir.join(format!("slurm-{job}.out"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| format!("(no {}: {e})", path.display()))
}

fn job_gone(job: &str) -> bool {
    Command::new("squeue").args(["-h", "-j", job]).output().map(|o| o.stdout.is_empty()).unwrap_or(true)
}

#[test]
#[ignore = "needs a Slurm cluster (deploy/slurm/one-node-cluster.sh start; CI starts one)"]
fn a_task_killed_mid_run_and_resubmitted_gives_the_same_bytes() {
    require_slurm();
    let dir = tempfile::tempdir().unwrap();
    // Sequences long enough (about a second each with the array's tasks side by side) that
    // the kill below lands before task 1's last one: with 4 frames a fast task finished
    // between seeing its first journal line and the kill.
    let cfg = config(dir.path(), 24);
    let single = dir.path().join("single");
    assert_ok(&run_generate(&cfg, &single, &[]));
    let out = dir.path().join("sharded");
    let shard_args = ["generate", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
    let flags: Vec<String> = sbatch_flags(dir.path()).split(' ').map(String::from).collect();
    let o = run(Command::new("sbatch")
        .env("ARSYNTH_SHARDS", "4")
        .arg("--parsable")
        .args(&flags)
        .arg("--array=0-3")
        .arg(slurm_script("shard.sbatch"))
        .args(shard_args));
    let job = String::from_utf8_lossy(&o.stdout).trim().split(';').next().unwrap().to_string();
    // Task 1 has written a sequence and is on the next: kill its process outright.
    let t = Instant::now();
    while units_journaled(&out, 1) == 0 {
        assert!(t.elapsed() < Duration::from_secs(300), "task 1 never journaled a sequence");
        std::thread::sleep(Duration::from_millis(50));
    }
    run(Command::new("scancel").args(["--signal=KILL", "--full", &format!("{job}_1")]));
    let t = Instant::now();
    while !job_gone(&job) {
        assert!(t.elapsed() < Duration::from_secs(300), "the array did not finish");
        std::thread::sleep(Duration::from_millis(200));
    }
    let before = units_journaled(&out, 1);
    assert!(before < 3, "task 1 was killed before its last sequence ({before} journaled)");
    let merge = Command::new(env!("CARGO_BIN_EXE_arsynth")).args(["merge", out.to_str().unwrap()]).output().unwrap();
    assert!(!merge.status.success() && stderr(&merge).contains("re-run shard 1 of 4"), "{}", stderr(&merge));
    // Resubmitted alone without the shard count, the task is an array of one: refused, not
    // run as the whole dataset.
    let alone = Command::new("sbatch")
        .env_remove("ARSYNTH_SHARDS")
        .env("ARSYNTH", env!("CARGO_BIN_EXE_arsynth"))
        .args(["--wait", "--parsable"])
        .args(&flags)
        .arg("--array=1")
        .arg(slurm_script("shard.sbatch"))
        .args(shard_args)
        .output()
        .unwrap();
    assert!(!alone.status.success(), "a lone task without ARSYNTH_SHARDS must fail");
    let said = task_output(dir.path(), &alone);
    assert!(said.contains("array of one task") && said.contains("ARSYNTH_SHARDS"), "{said}");
    assert_eq!(units_journaled(&out, 1), before, "the refused task wrote nothing");
    // With the count (as submit.sh passes it), it is shard 1 of 4 again: it resumes; then the merge.
    let again = run(Command::new("sbatch")
        .env("ARSYNTH_SHARDS", "4")
        .args(["--wait", "--parsable"])
        .args(&flags)
        .arg("--array=1")
        .arg(slurm_script("shard.sbatch"))
        .args(shard_args));
    let said = task_output(dir.path(), &again);
    assert!(said.contains("shard 1/4 (Slurm array task 1, the count from ARSYNTH_SHARDS=4)"), "{said}");
    assert_eq!(units_journaled(&out, 1), 3, "shard 1 finished its three sequences");
    run(Command::new("sbatch").arg("--wait").args(&flags).arg(slurm_script("merge.sbatch")).arg(&out));
    assert_same_dataset(&single, &out);
}
