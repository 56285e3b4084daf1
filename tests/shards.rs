//! Dataset-scale runs as a user runs them: shards from `--shard` and from array-job
//! environments, merged, byte for byte what one process writes; resume after `kill -9` and
//! after SIGTERM; another config refused; merge refusing missing units, mixed configs or
//! versions and units made twice with different bytes; corrupt journals; empty shards.

mod common;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Four sequences of two frames: four units.
fn small_config(dir: &Path) -> PathBuf {
    let cfg = dir.join("config.toml");
    write(
        &cfg,
        &config_text(
            r#"
        seed = 21
        [sequences]
        per_scene = 4
        frames = 2
        objects = [1, 2]
        "#,
        ),
    );
    cfg
}

/// Six sequences of four frames: long enough to stop midway.
fn longer_config(dir: &Path) -> PathBuf {
    let cfg = dir.join("longer.toml");
    write(
        &cfg,
        &config_text(
            r#"
        seed = 22
        [sequences]
        per_scene = 6
        frames = 4
        objects = [1, 2]
        "#,
        ),
    );
    cfg
}

fn generate_args<'a>(cfg: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["generate", "--quiet", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    args
}

fn journal_lines(out: &Path) -> usize {
    let dir = out.join(".arsynth/journal");
    std::fs::read_dir(&dir)
        .map(|entries| {
            entries.flatten().map(|e| std::fs::read_to_string(e.path()).unwrap_or_default().lines().count().saturating_sub(1)).sum()
        })
        .unwrap_or(0)
}

/// Starts `arsynth args…` and waits until its journals record at least one unit.
fn start_and_wait_for_a_unit(args: &[&str], out: &Path) -> Child {
    let child = Command::new(env!("CARGO_BIN_EXE_arsynth")).args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let t = Instant::now();
    while journal_lines(out) == 0 {
        assert!(t.elapsed() < Duration::from_secs(120), "no unit was journaled");
        std::thread::sleep(Duration::from_millis(50));
    }
    child
}

#[test]
fn generate_shards_merged_are_one_process_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_config(dir.path());
    let single = dir.path().join("single");
    assert_ok(&arsynth(&generate_args(&cfg, &single, &[])));
    for n in [3usize, 7] {
        let out = dir.path().join(format!("shards-{n}"));
        for i in 0..n {
            let shard = format!("{i}/{n}");
            let r = arsynth(&generate_args(&cfg, &out, &["--shard", &shard]));
            assert_ok(&r);
            if i >= 4 {
                assert!(stderr(&r).contains("has no units"), "an empty shard says so: {}", stderr(&r));
            }
        }
        assert!(!out.join("manifest.json").exists(), "shards do not merge by themselves");
        let m = arsynth(&["merge", out.to_str().unwrap()]);
        assert_ok(&m);
        assert_same_dataset(&single, &out);
        // Merging again changes nothing, bookkeeping included.
        let before: Vec<(PathBuf, Vec<u8>)> = files_under(&out).into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect();
        assert_ok(&arsynth(&["merge", out.to_str().unwrap(), "--verify-hashes"]));
        let after: Vec<(PathBuf, Vec<u8>)> = files_under(&out).into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect();
        assert!(before == after, "a second merge changed the dataset");
    }
    let manifest: Value = serde_json::from_slice(&std::fs::read(single.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["counts"]["sequences"], 4);
    assert_eq!(manifest["config"]["out"], ".", "the manifest names the dataset by itself, so it can move");
}

#[test]
fn shards_started_together_into_one_folder_match_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_config(dir.path());
    let single = dir.path().join("single");
    assert_ok(&arsynth(&generate_args(&cfg, &single, &[])));
    let out = dir.path().join("together");
    let shards: Vec<String> = (0..3).map(|i| format!("{i}/3")).collect();
    let children: Vec<Child> = shards
        .iter()
        .map(|s| {
            Command::new(env!("CARGO_BIN_EXE_arsynth"))
                .args(generate_args(&cfg, &out, &["--shard", s]))
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "a shard failed beside the others: {}", String::from_utf8_lossy(&o.stderr));
    }
    assert_ok(&arsynth(&["merge", out.to_str().unwrap()]));
    assert_same_dataset(&single, &out);
    assert!(files_under(&out).iter().all(|p| !p.to_string_lossy().contains(".arsynth-write-test")), "a probe was left");
}

#[test]
fn array_job_environments_give_the_shard() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_config(dir.path());
    let single = dir.path().join("single");
    assert_ok(&arsynth(&generate_args(&cfg, &single, &[])));
    // A Kubernetes Indexed Job: the index from JOB_COMPLETION_INDEX, the count from --shards
    // or ARSYNTH_SHARDS; Slurm, AWS and Google Batch from their own variables.
    let envs: [&[(&str, &str)]; 4] = [
        &[("JOB_COMPLETION_INDEX", "0")],
        &[("JOB_COMPLETION_INDEX", "1"), ("ARSYNTH_SHARDS", "4")],
        &[("SLURM_ARRAY_TASK_ID", "12"), ("SLURM_ARRAY_TASK_MIN", "10"), ("SLURM_ARRAY_TASK_MAX", "13")],
        &[("AWS_BATCH_JOB_ARRAY_INDEX", "3"), ("AWS_BATCH_JOB_ARRAY_SIZE", "4")],
    ];
    let out = dir.path().join("k8s");
    for (i, env) in envs.iter().enumerate() {
        let mut args = generate_args(&cfg, &out, &[]);
        if i == 0 {
            args.extend(["--shards", "4"]);
        }
        let r = Command::new(env!("CARGO_BIN_EXE_arsynth")).args(&args).envs(env.iter().copied()).output().unwrap();
        assert_ok(&r);
        let said = stderr(&r);
        assert!(said.contains(&format!("shard {i}/4")), "{said}");
    }
    assert_ok(&arsynth(&["merge", out.to_str().unwrap()]));
    assert_same_dataset(&single, &out);
    // An index without a count is an error naming both ways to give it.
    let r =
        Command::new(env!("CARGO_BIN_EXE_arsynth")).args(generate_args(&cfg, &out, &[])).env("JOB_COMPLETION_INDEX", "2").output().unwrap();
    assert!(!r.status.success() && stderr(&r).contains("--shards") && stderr(&r).contains("ARSYNTH_SHARDS"), "{}", stderr(&r));
}

#[test]
fn resume_after_kill_9_is_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = longer_config(dir.path());
    let single = dir.path().join("single");
    assert_ok(&arsynth(&generate_args(&cfg, &single, &[])));
    let out = dir.path().join("killed");
    let args = generate_args(&cfg, &out, &[]);
    // Killed three times mid-run: once after a sequence is journaled, then twice more at a
    // random moment from start-up on (the delays are printed when something differs). A kill
    // that comes once every sequence is journaled is not mid-run: the whole try starts again
    // with shorter delays, and the test fails if no try gets its three kills in mid-run.
    let mut random = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos() as u64;
    let mut next_delay = |range_ms: u64| {
        random = random.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        Duration::from_millis((random >> 33) % range_ms.max(1))
    };
    let mut range_ms = [800, 2500];
    let delays = (0..5)
        .find_map(|_| {
            let _ = std::fs::remove_dir_all(&out);
            let mut delays = Vec::new();
            for round in 0..3 {
                let mut child = if round == 0 {
                    start_and_wait_for_a_unit(&args, &out)
                } else {
                    Command::new(env!("CARGO_BIN_EXE_arsynth")).args(&args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap()
                };
                let delay = next_delay(range_ms[(round > 0) as usize]);
                std::thread::sleep(delay);
                delays.push(delay);
                let finished = child.try_wait().unwrap().is_some();
                child.kill().unwrap();
                child.wait().unwrap();
                // Mid-run: not finished, no manifest, not every sequence journaled.
                if finished || out.join("manifest.json").exists() || journal_lines(&out) >= 6 {
                    range_ms = range_ms.map(|r| r / 2);
                    return None;
                }
            }
            Some(delays)
        })
        .expect("no try of three kills landed mid-run: every run finished before its kill");
    let r = arsynth(&args);
    assert_ok(&r);
    // The resumed run skipped what was done, and made the rest.
    let said = String::from_utf8_lossy(&r.stdout).to_string();
    let done = journal_lines(&out);
    assert!(said.contains("already finished and checked, so skipped") && !said.contains("6 sequences were already"), "{said}");
    assert_eq!(done, 6, "{said}");
    // Every file, stale temporary files included, is what one uninterrupted process writes.
    let same = std::panic::catch_unwind(|| assert_same_dataset(&single, &out));
    assert!(same.is_ok(), "after kill -9 at {delays:?} the resumed dataset differs");
}

#[test]
fn sigterm_ends_cleanly_exits_nonzero_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = longer_config(dir.path());
    let single = dir.path().join("single");
    assert_ok(&arsynth(&generate_args(&cfg, &single, &[])));
    let out = dir.path().join("term");
    let args = generate_args(&cfg, &out, &[]);
    let child = start_and_wait_for_a_unit(&args, &out);
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(143), "SIGTERM gives the shell's status for it: {}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("stopped by SIGTERM") && err.contains("resumes"), "{err}");
    let lines = journal_lines(&out);
    assert!(lines >= 1, "the journal keeps what was finished");
    assert_ok(&arsynth(&args));
    assert_same_dataset(&single, &out);
}

#[test]
fn composite_shards_and_resume_match_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let (cut, dis, bg) = composite_inputs(dir.path());
    let cfg = dir.path().join("composite.toml");
    write(
        &cfg,
        r#"
        count = 20
        unit_composites = 4
        blend = "all"
        distractors = [0, 1]
        "#,
    );
    let args = |out: &Path, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = ["composite", "--quiet", "--cutouts", cut.to_str().unwrap(), "--backgrounds", bg.to_str().unwrap()]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.extend(
            ["--distractors", dis.to_str().unwrap(), "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()].map(String::from),
        );
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let run = |a: Vec<String>| Command::new(env!("CARGO_BIN_EXE_arsynth")).args(a).output().unwrap();
    let single = dir.path().join("single");
    assert_ok(&run(args(&single, &[])));
    for n in [3usize, 7] {
        let out = dir.path().join(format!("shards-{n}"));
        for i in 0..n {
            assert_ok(&run(args(&out, &["--shard", &format!("{i}/{n}")])));
        }
        assert_ok(&arsynth(&["merge", out.to_str().unwrap()]));
        assert_same_dataset(&single, &out);
    }
    // A unit's files half gone (as after a kill): it is redone, the rest skipped.
    let resumed = dir.path().join("resumed");
    assert_ok(&run(args(&resumed, &[])));
    std::fs::remove_file(resumed.join("000005.mask.png")).unwrap();
    std::fs::remove_file(resumed.join("coco.json")).unwrap();
    let r = run(args(&resumed, &[]));
    assert_ok(&r);
    let said = String::from_utf8_lossy(&r.stdout);
    assert!(said.contains("wrote 4 composites") && said.contains("4 units were already finished"), "{said}");
    assert_same_dataset(&single, &resumed);
    // The inputs were judged once: later runs take the verdicts from the dataset's cache.
    let dry = run(args(&resumed, &["--dry-run"]));
    assert_ok(&dry);
    let said = String::from_utf8_lossy(&dry.stdout);
    assert!(said.contains("5 units of up to 4 composites") && said.contains("6 verdicts from the cache"), "{said}");
    // Another cut-out among the inputs: the composites' picks would change, so the folder's
    // dataset is another run's, refused by name; with --overwrite, a fresh run's bytes.
    write_cutout(&cut.join("sneakers/d.png"), 100, 100, [120, 20, 220]);
    let r = run(args(&resumed, &[]));
    assert!(!r.status.success(), "a run on changed inputs resumed");
    let err = stderr(&r);
    assert!(err.contains("other inputs") && err.contains("cutouts: 3 → 4") && err.contains("listing"), "{err}");
    assert_ok(&run(args(&resumed, &["--overwrite"])));
    let fresh = dir.path().join("fresh");
    assert_ok(&run(args(&fresh, &[])));
    assert_same_dataset(&fresh, &resumed);
}

#[test]
fn another_config_is_refused_by_name_unless_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_config(dir.path());
    let out = dir.path().join("out");
    assert_ok(&arsynth(&generate_args(&cfg, &out, &[])));
    let r = arsynth(&generate_args(&cfg, &out, &["--seed", "99"]));
    assert!(!r.status.success());
    let err = stderr(&r);
    assert!(err.contains("seed: 21 → 99") && err.contains("--overwrite"), "{err}");
    assert!(out.join("manifest.json").exists(), "a refused run changes nothing");
    assert_ok(&arsynth(&generate_args(&cfg, &out, &["--seed", "99", "--overwrite"])));
    let fresh = dir.path().join("fresh");
    assert_ok(&arsynth(&generate_args(&cfg, &fresh, &["--seed", "99"])));
    assert_same_dataset(&fresh, &out);
    // The same command again: nothing to do, nothing changed; --overwrite of the same run
    // keeps it.
    let before = std::fs::read(out.join("manifest.json")).unwrap();
    assert_ok(&arsynth(&generate_args(&cfg, &out, &["--seed", "99"])));
    let r = arsynth(&generate_args(&cfg, &out, &["--seed", "99", "--overwrite"]));
    assert_ok(&r);
    assert!(stderr(&r).contains("this same run") && String::from_utf8_lossy(&r.stdout).contains("4 sequences were already finished"));
    assert_eq!(before, std::fs::read(out.join("manifest.json")).unwrap());
    // --overwrite with shards would let each delete the others' work: refused, nothing lost.
    let r = arsynth(&generate_args(&cfg, &out, &["--seed", "5", "--overwrite", "--shard", "0/2"]));
    assert!(!r.status.success() && stderr(&r).contains("without shards") && stderr(&r).contains("seed: 99 → 5"), "{}", stderr(&r));
    assert_same_dataset(&fresh, &out);
}

/// Edits the first line (the header) of a journal.
fn edit_header(journal: &Path, f: impl FnOnce(&mut Value)) {
    let text = std::fs::read_to_string(journal).unwrap();
    let (first, rest) = text.split_once('\n').unwrap();
    let mut header: Value = serde_json::from_str(first).unwrap();
    f(&mut header);
    std::fs::write(journal, format!("{header}\n{rest}")).unwrap();
}

#[test]
fn merge_refuses_missing_mixed_and_conflicting_units() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_config(dir.path());
    let out = dir.path().join("out");
    for i in [0, 2] {
        assert_ok(&arsynth(&generate_args(&cfg, &out, &["--shard", &format!("{i}/3")])));
    }
    let r = arsynth(&["merge", out.to_str().unwrap()]);
    assert!(!r.status.success());
    let err = stderr(&r);
    assert!(err.contains("1 of 4 units is missing (units 1)") && err.contains("re-run shard 1 of 3"), "{err}");
    assert!(!out.join("manifest.json").exists());
    assert_ok(&arsynth(&generate_args(&cfg, &out, &["--shard", "1/3"])));
    let journals = out.join(".arsynth/journal");
    let j0 = journals.join("shard-00000-of-00003.jsonl");
    let keep = std::fs::read(&j0).unwrap();
    // Another tool version, another config: refused, naming what differs.
    edit_header(&j0, |h| h["version"] = "0.0.1".into());
    let r = arsynth(&["merge", out.to_str().unwrap()]);
    assert!(!r.status.success() && stderr(&r).contains("arsynth 0.0.1"), "{}", stderr(&r));
    std::fs::write(&j0, &keep).unwrap();
    edit_header(&j0, |h| h["config"]["placement"]["margin_m"] = 0.5.into());
    let r = arsynth(&["merge", out.to_str().unwrap()]);
    assert!(!r.status.success() && stderr(&r).contains("placement.margin_m: 0.01 → 0.5"), "{}", stderr(&r));
    std::fs::write(&j0, &keep).unwrap();
    // A unit in two journals with different bytes.
    let text = String::from_utf8(keep.clone()).unwrap();
    let (header, units) = text.split_once('\n').unwrap();
    let first_unit = units.lines().next().unwrap().replacen("\"blake3\":\"", "\"blake3\":\"00", 1);
    let twin = journals.join("shard-00000-of-00009.jsonl");
    std::fs::write(&twin, format!("{}\n{first_unit}\n", header.replace("\"count\":3", "\"count\":9"))).unwrap();
    let r = arsynth(&["merge", out.to_str().unwrap()]);
    assert!(!r.status.success() && stderr(&r).contains("made twice with different bytes"), "{}", stderr(&r));
    std::fs::remove_file(&twin).unwrap();
    assert_ok(&arsynth(&["merge", out.to_str().unwrap()]));
    // A file changed after it was journaled: found by --verify-hashes.
    let some_nocs = files_under(&out).into_iter().find(|p| p.to_string_lossy().ends_with(".nocs.exr")).unwrap();
    let mut bytes = std::fs::read(&some_nocs).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&some_nocs, bytes).unwrap();
    let r = arsynth(&["merge", out.to_str().unwrap(), "--verify-hashes"]);
    assert!(!r.status.success() && stderr(&r).contains("has changed since it was written"), "{}", stderr(&r));
}

#[test]
fn a_torn_journal_counts_its_last_unit_as_not_done() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_config(dir.path());
    let single = dir.path().join("single");
    assert_ok(&arsynth(&generate_args(&cfg, &single, &[])));
    let out = dir.path().join("out");
    assert_ok(&arsynth(&generate_args(&cfg, &out, &[])));
    let journal = out.join(".arsynth/journal/shard-00000-of-00001.jsonl");
    let text = std::fs::read(&journal).unwrap();
    std::fs::write(&journal, &text[..text.len() - 40]).unwrap();
    let r = arsynth(&generate_args(&cfg, &out, &[]));
    assert_ok(&r);
    assert!(stderr(&r).contains("not terminated"), "the torn line is named: {}", stderr(&r));
    assert!(String::from_utf8_lossy(&r.stdout).contains("wrote 2 frames (1 sequence)"), "{}", String::from_utf8_lossy(&r.stdout));
    assert_same_dataset(&single, &out);
    assert!(std::fs::read(&journal).unwrap() == text, "the journal ends as an uninterrupted run's");
}

#[test]
fn bad_shard_flags_and_dry_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_config(dir.path());
    let out = dir.path().join("out");
    for (flag, why) in [("4/4", "out of range"), ("0/0", "at least one shard"), ("x", "INDEX/COUNT"), ("1/two", "not a number")] {
        let r = arsynth(&generate_args(&cfg, &out, &["--shard", flag]));
        assert!(!r.status.success() && stderr(&r).contains(why), "--shard {flag}: {}", stderr(&r));
    }
    assert!(!out.exists(), "a refused run writes nothing");
    let r = arsynth(&generate_args(&cfg, &out, &["--dry-run", "--shard", "1/3"]));
    assert_ok(&r);
    let said = String::from_utf8_lossy(&r.stdout);
    assert!(said.contains("4 units") && said.contains("8 frames") && said.contains("shard 1/3: 1 unit, 2 frames"), "{said}");
    assert!(!out.exists(), "a dry run writes nothing");
}

/// A tmpfs mounted for one test, unmounted however it ends.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(at: &Path, size: &str) -> Tmpfs {
        std::fs::create_dir_all(at).unwrap();
        let ok =
            Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs", at.to_str().unwrap()]).status().unwrap();
        assert!(ok.success(), "mounting a tmpfs needs root");
        Tmpfs(at.to_path_buf())
    }

    fn resize(&self, size: &str) {
        let ok = Command::new("mount").args(["-o", &format!("remount,size={size}"), self.0.to_str().unwrap()]).status().unwrap();
        assert!(ok.success());
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
#[ignore = "needs root: mounts a small tmpfs to fill (CI runs it)"]
fn a_full_disk_stops_clearly_and_resumes_once_space_is_freed() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = longer_config(dir.path());
    let single = dir.path().join("single");
    assert_ok(&arsynth(&generate_args(&cfg, &single, &[])));
    let disk = Tmpfs::mount(&dir.path().join("disk"), "3m");
    let out = disk.0.join("out");
    let args = generate_args(&cfg, &out, &[]);
    let r = arsynth(&args);
    assert!(!r.status.success());
    let err = stderr(&r);
    assert!(err.contains("No space left on device") && err.contains("resumes"), "{err}");
    assert!(!out.join("manifest.json").exists());
    disk.resize("200m");
    assert_ok(&arsynth(&args));
    assert_same_dataset(&single, &out);
}
