//! Files on disk, shared by every writer and reader: the dataset layout (names), pixel
//! codecs, atomic writes. A leaf: it imports nothing of the crate but the config's format enums.

pub mod codec;
pub mod fs;
pub mod layout;
