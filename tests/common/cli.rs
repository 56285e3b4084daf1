//! Running arsynth as a user would, and the assertions on what it printed.

use super::read::files_and_bytes;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared` beside the project. Tests that need it are `#[ignore = "needs ../shared"]`, so
/// `cargo test` reports them as ignored; run with `-- --include-ignored` (as CI does), they
/// fail here when it is missing instead of passing without checking anything.
pub fn shared() -> PathBuf {
    let p = root().join("../shared");
    assert!(p.join("assets").exists(), "{} is missing: this test needs the real assets in ../shared", p.display());
    p
}

pub fn arsynth(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_arsynth")).args(args).output().expect("running arsynth")
}

pub fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "arsynth failed\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

pub fn write(path: &Path, text: &str) {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::write(path, text).unwrap();
}

/// `arsynth generate --quiet --config CONFIG --out OUT EXTRA…`, as it ran (success or not).
pub fn run_generate(config: &Path, out: &Path, extra_args: &[&str]) -> Output {
    let mut args = vec!["generate", "--quiet", "--config", config.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra_args);
    arsynth(&args)
}

/// Runs `generate` with `config` (TOML written to `dir/config.toml`) into `out`, panicking
/// with the CLI's output on failure; what it printed.
pub fn generate(dir: &Path, config: &str, out: &Path, extra_args: &[&str]) -> String {
    let cfg = dir.join("config.toml");
    write(&cfg, config);
    let result = run_generate(&cfg, out, extra_args);
    assert_ok(&result);
    String::from_utf8_lossy(&result.stdout).into_owned()
}

/// What every export must do with a dataset it cannot read whole: with `lost` (one of a frame's
/// files) removed, `arsynth EXPORT DATASET --overwrite EXTRA…` fails naming that file, leaves
/// the earlier export (folder `export` of the dataset) as it was and nothing staged; without the
/// manifest, the dataset is refused as unfinished.
pub fn assert_damaged_and_unfinished_refused(out: &Path, export: &str, lost: &Path, command: &str, extra: &[&str]) {
    let before = files_and_bytes(&out.join(export));
    assert!(!before.is_empty(), "an earlier export to keep");
    std::fs::remove_file(lost).unwrap();
    let args: Vec<&str> = [command, out.to_str().unwrap(), "--overwrite"].into_iter().chain(extra.iter().copied()).collect();
    let failed = arsynth(&args);
    assert!(!failed.status.success() && stderr(&failed).contains(&lost.display().to_string()), "{}", stderr(&failed));
    assert!(files_and_bytes(&out.join(export)) == before, "the earlier export is untouched");
    assert!(!out.join(".arsynth/staging").exists(), "nothing staged is left");
    std::fs::remove_file(out.join("manifest.json")).unwrap();
    let unfinished = arsynth(&args);
    assert!(!unfinished.status.success() && stderr(&unfinished).contains("did not finish"), "{}", stderr(&unfinished));
}
