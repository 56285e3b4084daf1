//! How a Synthetic-3D run identifies itself to the dataset folder's journals (`io::prior`):
//! its config and what it read, as the journal header records them; the files only the merge
//! writes.

use crate::config::Config;
use crate::io::layout::{MANIFEST_FILE, OBJECTRON_DIR, WEBDATASET_DIR};
use crate::output::manifest::RunInputs;
use crate::plan::load::Inputs;
use anyhow::{Context, Result};
use serde_json::Value;

/// The dataset-wide files of a Synthetic-3D dataset: written by the merge only.
pub const MERGED: [&str; 3] = [MANIFEST_FILE, OBJECTRON_DIR, WEBDATASET_DIR];

/// The config as journals record it (and compare it).
pub fn config_value(config: &Config) -> Result<Value> {
    serde_json::to_value(config).context("recording the config in the journal (is every path in it valid UTF-8?)")
}

/// What the run reads, as journals compare it (the adapter is known only once rendering starts).
pub fn read_inputs(config: &Config, inputs: &Inputs) -> Result<Value> {
    serde_json::to_value(RunInputs::read(config, &inputs.scenes, &inputs.meshes, &inputs.warnings))
        .context("recording the inputs in the journal (is every path valid UTF-8?)")
}
