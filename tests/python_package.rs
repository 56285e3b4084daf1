//! The Python package's tests (python/tests, pytest) as part of the README's test command:
//! they run in the virtual environment `.ci/run` builds (target/python-venv, the package
//! installed with `pip install ./python`, torch, Pillow, OpenEXR), against this build's CLI.

use std::path::{Path, PathBuf};
use std::process::Command;

fn venv_python() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/python-venv/bin/python")
}

/// The newest modification time of the files below `dir` with extension `ext`.
fn newest(dir: &Path, ext: &str) -> std::time::SystemTime {
    let mut newest = std::time::UNIX_EPOCH;
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            newest = newest.max(self::newest(&path, ext));
        } else if path.extension().is_some_and(|e| e == ext) {
            newest = newest.max(entry.metadata().and_then(|m| m.modified()).unwrap_or(std::time::UNIX_EPOCH));
        }
    }
    newest
}

#[test]
#[ignore = "needs the Python package's virtual environment (target/python-venv, built by .ci/run)"]
fn python_package_tests_pass() {
    let python = venv_python();
    let install =
        "python3 -m venv target/python-venv && target/python-venv/bin/pip install ./python[torch,test] pillow OpenEXR (see .ci/run)";
    assert!(python.exists(), "no {}: {install}", python.display());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // The installed package is the one these sources build (not an older install).
    let native = Command::new(&python).args(["-c", "import arsynth._native as n; print(n.__file__)"]).output().unwrap();
    assert!(native.status.success(), "the venv has no arsynth package: {install}\n{}", String::from_utf8_lossy(&native.stderr));
    let native = PathBuf::from(String::from_utf8_lossy(&native.stdout).trim());
    let built = std::fs::metadata(&native).and_then(|m| m.modified()).unwrap();
    let sources =
        newest(&root.join("src"), "rs").max(newest(&root.join("python/src"), "rs")).max(newest(&root.join("python/arsynth"), "py"));
    assert!(built >= sources, "{} is older than the sources: reinstall it (target/python-venv/bin/pip install ./python)", native.display());
    let r = Command::new(&python)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "python/tests"])
        .current_dir(root)
        .env("ARSYNTH_BIN", env!("CARGO_BIN_EXE_arsynth"))
        .output()
        .unwrap();
    let out = format!("{}{}", String::from_utf8_lossy(&r.stdout), String::from_utf8_lossy(&r.stderr));
    assert!(r.status.success(), "pytest python/tests failed:\n{out}");
    // pytest's summary: every test passed, none skipped.
    let summary = out.lines().rev().find(|l| l.contains(" passed")).unwrap_or_default().to_string();
    assert!(!summary.contains("skipped") && !summary.contains("failed"), "{summary}");
    eprintln!("{summary}");
}
