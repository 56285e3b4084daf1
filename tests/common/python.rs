//! The Python clients the tests read exports with (CI installs them; see `.ci/run`).

use std::path::Path;
use std::process::Command;

/// Fails unless `python3` can import `modules` (comma-separated). Tests that need a Python
/// client are `#[ignore]`d by default (see [`shared`]); `.ci/run` installs the clients.
pub fn require_python(modules: &str, install: &str) {
    let ok = Command::new("python3").args(["-c", &format!("import {modules}")]).output().map(|o| o.status.success()).unwrap_or(false);
    assert!(ok, "this test needs python3 with {modules} ({install})");
}

/// Runs `python3 script args…`, panicking with its output on failure.
pub fn python(script: &Path, args: &[&str]) -> String {
    let o = Command::new("python3").arg(script).args(args).output().expect("running python3");
    assert!(
        o.status.success(),
        "{} failed\nstdout: {}\nstderr: {}",
        script.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}
