//! arsynth: synthetic training data for real-time 3D object detection and pose estimation
//! of unseen objects (the MobilePose setting). ARCHITECTURE.md is the map; in short, data
//! flows one way:
//!
//! ```text
//! scene/ + assets/ + lighting/  →  plan/  →  render/  →  products/  →  output/
//!   (inputs)                       (job,     (GPU)       (RGB, labels,  (frame files,
//!                                  frame specs)           targets)       manifest, Objectron)
//! ```
//!
//! `commands/` drives it (`generate`, `preview`, `bench`, `make-assets`); `composite/` is the
//! Synthetic-2D job and `check/` reads datasets back. The leaves at the bottom
//! (`conventions`, `config`, `io`, `formats`, `geometry`, `color`, `filter`, `rng`, `draw`,
//! `progress`)
//! import nothing above them.

#![warn(clippy::too_many_lines)]

pub mod assets;
pub mod check;
pub mod color;
pub mod commands;
pub mod composite;
pub mod config;
pub mod conventions;
pub mod draw;
pub mod filter;
pub mod formats;
pub mod geometry;
pub mod gpu_job;
pub mod io;
pub mod lighting;
pub mod output;
pub mod plan;
pub mod products;
pub mod progress;
pub mod render;
pub mod rng;
pub mod scene;
pub mod shard;
pub mod signals;
