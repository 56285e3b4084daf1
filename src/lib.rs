//! arsynth: synthetic training data for real-time 3D object detection and pose estimation
//! of unseen objects (the MobilePose setting).
//!
//! Data flows one way: scene + assets → placement → render → labels → writers.
//! `check` reads datasets back: geometry, the MobilePose targets/decoder and reference
//! models (`model`) validate what the writers wrote.
//! `conventions` holds the frames, projection, box and NOCS conventions all of them share.

pub mod assets;
pub mod bench;
pub mod bundled;
pub mod camera_effects;
pub mod check;
pub mod color;
pub mod composite;
pub mod config;
pub mod conventions;
pub mod filter;
pub mod formats;
pub mod generate;
pub mod geometry;
pub mod labels;
pub mod lighting;
pub mod mobilepose;
pub mod model;
pub mod output;
pub mod placement;
pub mod preview;
pub mod render;
pub mod rng;
pub mod scene;
