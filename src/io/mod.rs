//! Files on disk, shared by every writer and reader: the dataset layout (names and the
//! format version), pixel codecs, atomic writes, the journals of sharded and resumable runs
//! and the ledger that reads them together, what earlier runs left in a folder. A leaf: it
//! imports nothing of the crate but the shard type.

pub mod codec;
pub mod earlier_runs;
pub mod fs;
pub mod journal;
pub mod json_diff;
pub mod layout;
pub mod ledger;
pub mod manifest_file;
