//! arsynth: synthetic training data for real-time 3D object detection and pose estimation
//! of unseen objects (the MobilePose setting). ARCHITECTURE.md is the map of the modules
//! below: where each step of the data flow lives, and what may import what.
//!
//! The public facade is what the CLI (and the Python package) call: [`commands`] (every
//! command, its options and its run), [`dataset`] (reading a dataset's files back), and the
//! shared contracts [`conventions`], [`geometry`] and [`formats`]. Everything else is private
//! to the crate.

#![warn(clippy::too_many_lines)]
#![warn(unreachable_pub)]

mod assets;
mod capture;
mod check;
mod color;
pub mod commands;
mod composite;
mod config;
pub mod conventions;
mod cpu_time;
mod draw;
mod filter;
pub mod formats;
pub mod geometry;
mod gpu_job;
mod io;
mod lighting;
mod output;
mod plan;
mod products;
mod progress;
mod reader;
mod render;
mod rng;
mod scene;
mod shard;
mod signals;
mod stats;
#[cfg(test)]
mod testing;
mod words;

pub use config::set_bundled_root;
pub use render::gpu::{skip_window_system_probe, NoAdapter};
pub use shard::Shard;
pub use signals::{StopFlag, Stopped, SIGINT};

/// Reading a dataset back: a frame's files as arrays and its labels, the MobilePose targets'
/// decoder, and the config a dataset records.
pub mod dataset {
    pub use crate::config::Config;
    pub use crate::io::codec::{read_depth, read_mask, read_nocs};
    pub use crate::output::frame_arrays::{Frame, FrameTargets};
    pub use crate::products::labels::{CameraInfo, FrameInfo, FrameLabels, ImageInfo, ObjectLabel, PlaneInfo};
    pub use crate::products::mobilepose::{decode, DecoderConfig, Detection, Heads};
    pub use crate::reader::Dataset;
}
