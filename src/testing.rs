//! What the crate's own tests share (compiled only for them).

use std::path::PathBuf;

/// `../shared` beside the repository: the real assets. A test that needs it is marked
/// `#[ignore = "needs ../shared"]` and fails here, naming what is missing, when it is absent.
pub(crate) fn shared() -> PathBuf {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    assert!(p.join("assets").exists(), "{} is missing: this test needs the real assets in ../shared", p.display());
    p
}
