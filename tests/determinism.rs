//! The same config and seed give byte-identical datasets with 1 thread and with all threads.

mod common;
use common::*;
use std::collections::BTreeMap;
use std::path::Path;

fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    files_under(dir).into_iter().map(|p| (p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap())).collect()
}

#[test]
fn one_thread_and_all_threads_write_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_text(
        r#"
        seed = 11
        [sequences]
        per_scene = 2
        frames = 5
        objects = [2, 3]
        "#,
    );
    let out = dir.path().join("out");
    let a = dir.path().join("a");
    generate(&dir.path().join("cfg"), &cfg, &out, &["--threads", "1"]);
    std::fs::rename(&out, &a).unwrap();
    // Four threads, not the machine's count (on a one-core runner that would be 1 again).
    generate(&dir.path().join("cfg"), &cfg, &out, &["--threads", "4"]);
    let (ta, tb) = (tree(&a), tree(&out));
    assert_eq!(ta.keys().collect::<Vec<_>>(), tb.keys().collect::<Vec<_>>());
    assert!(ta.len() > 40, "{} files", ta.len());
    for (name, bytes) in &ta {
        assert!(bytes == &tb[name], "{name} differs between 1 thread and 4");
    }
    // A different seed gives a different dataset.
    let c = dir.path().join("c");
    generate(&dir.path().join("other"), &cfg, &c, &["--seed", "12"]);
    let tc = tree(&c);
    assert!(ta.iter().any(|(k, v)| tc.get(k) != Some(v)));
}
