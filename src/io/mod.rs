//! Files on disk, shared by every writer and reader: the dataset layout (names and the
//! format version), pixel codecs, atomic writes, the journals of sharded and resumable runs
//! and the ledger that reads them together, what earlier runs left in a folder. A leaf: it
//! imports nothing of the crate but the shard type.

pub(crate) mod codec;
pub(crate) mod dataset_files;
pub(crate) mod earlier_runs;
pub(crate) mod fs;
pub(crate) mod journal;
pub(crate) mod json_diff;
pub(crate) mod layout;
pub(crate) mod ledger;
pub(crate) mod manifest_file;
