//! Every command of the CLI, each with its options typed once (a `clap::Args` struct, its
//! doc comments the help) and `command(&options) -> Result<String>`: it may print progress as
//! it goes, and returns the summary the CLI prints last. `shard_run` is the lifecycle of the
//! jobs that write datasets in units (`generate`, `composite`); `choices` the command line's
//! names for the library's enums.

pub mod bench;
pub mod bop;
pub mod cache_args;
pub mod capture;
pub mod check;
pub mod choices;
pub mod composite;
pub mod generate;
pub mod inspect;
pub mod make_assets;
pub mod merge;
pub mod objectron;
pub mod preview;
pub mod shard_run;
pub mod stats;
pub mod webdataset;
