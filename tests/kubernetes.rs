//! The Kubernetes recipe (`deploy/kubernetes/`), run as its Indexed Job would run it: the
//! manifests are read (python3 with PyYAML), every pod's command runs with the environment
//! Kubernetes gives it (JOB_COMPLETION_INDEX) and the manifest's own ARSYNTH_SHARDS, the
//! volume mapped to a folder here, then the merge Job's command; the result is byte for byte
//! what one process writes. No cluster is needed, so nothing about the recipe goes untried.

mod common;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The documents of a YAML file, as JSON.
fn yaml_documents(path: &Path) -> Vec<Value> {
    let script = "import json, sys, yaml\nprint(json.dumps(list(yaml.safe_load_all(open(sys.argv[1])))))";
    let o = Command::new("python3").args(["-c", script]).arg(path).output().expect("running python3");
    assert!(o.status.success(), "reading {}: {}", path.display(), String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn manifest(name: &str) -> Value {
    let docs = yaml_documents(&root().join("deploy/kubernetes").join(name));
    assert_eq!(docs.len(), 1, "{name} holds one object");
    docs.into_iter().next().unwrap()
}

fn container(job: &Value) -> &Value {
    &job["spec"]["template"]["spec"]["containers"][0]
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array().unwrap().iter().map(|s| s.as_str().unwrap().to_string()).collect()
}

/// The container's path for `volume` (by name).
fn mount_path(job: &Value, volume: &str) -> String {
    let mounts = container(job)["volumeMounts"].as_array().unwrap();
    mounts.iter().find(|m| m["name"] == volume).unwrap_or_else(|| panic!("no mount of {volume}"))["mountPath"].as_str().unwrap().to_string()
}

/// `args` with the container's paths under `from` moved to `to`.
fn mapped(args: &[String], from: &str, to: &Path) -> Vec<String> {
    args.iter().map(|a| a.strip_prefix(from).map(|rest| format!("{}{rest}", to.display())).unwrap_or_else(|| a.clone())).collect()
}

#[test]
#[ignore = "needs python3 with PyYAML (.ci/run installs it)"]
fn the_indexed_job_and_its_merge_write_what_one_process_writes() {
    require_python("yaml", "pip install pyyaml");
    let (shards, merge, volume) = (manifest("shards-job.yaml"), manifest("merge-job.yaml"), manifest("dataset-volume.yaml"));
    assert_eq!(shards["spec"]["completionMode"], "Indexed");
    let completions = shards["spec"]["completions"].as_u64().unwrap();
    let env = container(&shards)["env"].as_array().unwrap();
    let count = env.iter().find(|e| e["name"] == "ARSYNTH_SHARDS").expect("ARSYNTH_SHARDS is set")["value"].as_str().unwrap();
    let cache = env.iter().find(|e| e["name"] == "ARSYNTH_CACHE_DIR").expect("the mesh cache is on the volume")["value"].as_str().unwrap();
    let merge_env = container(&merge)["env"].as_array().unwrap();
    assert!(merge_env.iter().any(|e| e["name"] == "ARSYNTH_CACHE_DIR" && e["value"] == cache), "the merge reads the shards' cache");
    assert_eq!(count, completions.to_string(), "ARSYNTH_SHARDS must equal completions");
    // Both Jobs mount the one claim the volume manifest makes, at the same path.
    let claim = volume["metadata"]["name"].as_str().unwrap();
    for job in [&shards, &merge] {
        let volumes = job["spec"]["template"]["spec"]["volumes"].as_array().unwrap();
        assert!(volumes.iter().any(|v| v["name"] == "dataset" && v["persistentVolumeClaim"]["claimName"] == claim));
    }
    let data = mount_path(&shards, "dataset");
    assert_eq!(data, mount_path(&merge, "dataset"));
    assert!(volume["spec"]["accessModes"].as_array().unwrap().iter().any(|m| m == "ReadWriteMany"));

    let dir = tempfile::tempdir().unwrap();
    let (volume_dir, config_dir) = (dir.path().join("volume"), dir.path().join("config"));
    let pod_args = mapped(&mapped(&strings(&container(&shards)["args"]), &data, &volume_dir), &mount_path(&shards, "config"), &config_dir);
    let config = PathBuf::from(&pod_args[pod_args.iter().position(|a| a == "--config").unwrap() + 1]);
    // More sequences than pods, not a multiple of their number: some pods get one more.
    write(
        &config,
        &config_text(
            r#"
        seed = 41
        [sequences]
        per_scene = 19
        frames = 2
        objects = [1, 1]
        "#,
        ),
    );
    let single = dir.path().join("single");
    assert_ok(&run_generate(&config, &single, &[]));

    let cache_dir = PathBuf::from(&mapped(&[cache.to_string()], &data, &volume_dir)[0]);
    assert!(cache_dir.starts_with(&volume_dir), "{cache} is not on the volume {data}");
    for index in 0..completions {
        let o = Command::new(env!("CARGO_BIN_EXE_arsynth"))
            .args(&pod_args)
            .env("JOB_COMPLETION_INDEX", index.to_string())
            .env("ARSYNTH_SHARDS", count)
            .env("ARSYNTH_CACHE_DIR", &cache_dir)
            .output()
            .unwrap();
        assert_ok(&o);
        let said = stderr(&o);
        assert!(said.contains(&format!("shard {index}/{completions} (JOB_COMPLETION_INDEX")), "pod {index} said: {said}");
    }
    let merge_args = mapped(&strings(&container(&merge)["args"]), &data, &volume_dir);
    assert_ok(&Command::new(env!("CARGO_BIN_EXE_arsynth")).args(&merge_args).env("ARSYNTH_CACHE_DIR", &cache_dir).output().unwrap());
    let dataset = PathBuf::from(merge_args.last().unwrap());
    assert_same_dataset(&single, &dataset);
    // The pods shared one cache beside the dataset, never inside it: the mesh's summary and
    // levels of detail, derived once.
    assert!(!cache_dir.starts_with(&dataset));
    let entries: Vec<String> = files_under(&cache_dir).iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(entries.iter().filter(|e| e.starts_with("summary-")).count(), 1, "{entries:?}");
    assert_eq!(entries.iter().filter(|e| e.starts_with("detail-")).count(), 1, "{entries:?}");
}
