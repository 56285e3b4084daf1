//! Files on disk, shared by every writer and reader: the dataset layout (names), pixel
//! codecs, atomic writes, the journals of sharded and resumable runs. A leaf: it imports
//! nothing of the crate but the config's format enums and the shard type.

pub mod codec;
pub mod fs;
pub mod journal;
pub mod layout;
pub mod prior;
