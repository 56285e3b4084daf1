//! The Synthetic-3D commands on top of the pipeline: `generate` (the dataset), `inspect`
//! (meshes before a run), `preview` (contact sheets), `bench` (timings), `make-assets` (the bundled scene and shoe) and the
//! Objectron import and export, the WebDataset and the BOP exports. Each has an options struct and
//! `command(&options) -> Result<String>`: it may print progress as it goes, and returns the
//! summary the CLI prints last. (`composite::command` and `check::command` are the other jobs'.)

pub mod bench;
pub mod bop;
pub mod generate;
pub mod inspect;
pub mod make_assets;
pub mod merge;
pub mod objectron;
pub mod preview;
pub mod webdataset;
