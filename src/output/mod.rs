//! Writers: a frame's files ([`frame_writer`]), the dataset's `manifest.json` written last
//! ([`manifest`]), and the Objectron export read back from the written dataset
//! ([`objectron`]). Names come from `io::layout`, encodings from `io::codec`.

pub mod frame_writer;
pub mod manifest;
pub mod objectron;
