//! The arsynth command line: parse, call the library, print.

#![warn(clippy::too_many_lines)]

use anyhow::Result;
use arsynth::commands::{bench, bop, generate, inspect, make_assets, merge, objectron, preview, webdataset};
use arsynth::config::TargetsKind;
use arsynth::{check, composite, scene};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "arsynth", version, about = "Synthetic training data for real-time 3D object detection and pose estimation")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate a labelled Synthetic-3D dataset (bundled defaults without --config).
    Generate {
        /// TOML config; every field has a default (see README).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Dataset folder (overrides the config's `out`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Master seed (overrides the config's `seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// Encoder threads, 0 = all cores (outputs do not depend on it).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Also write training targets (overrides the config's `output.targets`).
        #[arg(long, value_enum)]
        targets: Option<TargetsKind>,
        /// Also export Objectron annotations and TFRecords (sets `output.objectron.export`).
        #[arg(long)]
        objectron: bool,
        /// Also export the dataset in the BOP-scenewise layout (sets `output.bop`).
        #[arg(long)]
        bop: bool,
        #[command(flatten)]
        batch: BatchArgs,
    },
    /// Import an Objectron AR session (geometry.pbdata + extracted video frames) as a scene.
    ImportObjectron {
        /// The session's `geometry.pbdata` (length-prefixed ARFrame records).
        #[arg(long)]
        geometry: PathBuf,
        /// Folder of the video's frames, one image per record, in order (by number when the names are numbers)
        /// (`ffmpeg -i video.MOV -start_number 0 -q:v 2 DIR/%06d.jpg`).
        #[arg(long)]
        frames: PathBuf,
        /// Scene folder to write (scene.json + frames/).
        #[arg(long)]
        out: PathBuf,
        /// Scene name (default: the folder's name).
        #[arg(long)]
        name: Option<String>,
        /// Keep every N-th record.
        #[arg(long, default_value_t = 1)]
        every: usize,
        /// How the stored frames are turned from the sensor's image (default: detected).
        #[arg(long, value_enum)]
        rotate: Option<arsynth::conventions::ImageRotation>,
    },
    /// Write Objectron annotations (one Sequence per sequence) and sharded tf.Example
    /// TFRecords for a finished dataset, into DATASET/objectron/.
    ExportObjectron {
        /// Dataset folder written by `generate`.
        dataset: PathBuf,
        /// Frames per TFRecord shard.
        #[arg(long, default_value_t = 500)]
        shard_frames: usize,
        /// Also write one tf.train.SequenceExample per sequence, into DATASET/objectron/sequences/.
        #[arg(long)]
        sequence_examples: bool,
        /// Replace an export the dataset already holds.
        #[arg(long)]
        overwrite: bool,
    },
    /// Write a finished dataset as WebDataset tar shards (one sample per frame, every file
    /// of the frame), into DATASET/webdataset/.
    ExportWebdataset {
        /// Dataset folder written by `generate`.
        dataset: PathBuf,
        /// Frames (samples) per tar shard.
        #[arg(long, default_value_t = 1000)]
        shard_frames: usize,
        /// Replace an export the dataset already holds.
        #[arg(long)]
        overwrite: bool,
    },
    /// Write a finished dataset in the BOP-scenewise layout (models in mm, poses in OpenCV
    /// camera axes, depth, full and visible masks, COCO), into DATASET/bop/.
    ExportBop {
        /// Dataset folder written by `generate`.
        dataset: PathBuf,
        /// Replace an export the dataset already holds.
        #[arg(long)]
        overwrite: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Check a dataset's labels: self-consistency, EPnP round trip, and agreement with a
    /// reference model. Exits non-zero when a self-consistency check fails.
    Check {
        /// Dataset folder written by `generate`.
        dataset: PathBuf,
        /// Reference model: MediaPipe's two-stage .tflite, or a one-stage MobilePose .onnx.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Report folder (report.json, report.html, thumbs/); default DATASET/check.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Objects with fewer visible pixels are not given to the model.
        #[arg(long, default_value_t = 100)]
        min_pixels: u32,
        /// One-stage decoder: heatmap peak threshold.
        #[arg(long, default_value_t = 0.6)]
        heatmap_threshold: f32,
        /// One-stage decoder: a peak is the maximum within this many cells.
        #[arg(long, default_value_t = 2)]
        local_max_distance: usize,
        /// Worker threads, 0 = all cores (results do not depend on it).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        #[arg(long)]
        quiet: bool,
    },
    /// Synthetic-2D: paste alpha-cut photos onto backgrounds; COCO instances with RLE masks.
    Composite {
        /// Folder of cut-outs (PNG/WebP with alpha), searched recursively; a cut-out's folder is its category.
        #[arg(long)]
        cutouts: PathBuf,
        /// Folder of background photos (JPEG/PNG/WebP), searched recursively.
        #[arg(long)]
        backgrounds: PathBuf,
        /// Cut-outs of other categories pasted as unlabelled distractors.
        #[arg(long)]
        distractors: Option<PathBuf>,
        /// Composites (layouts) to make (overrides the config's `count`).
        #[arg(long)]
        count: Option<usize>,
        #[arg(long, default_value = "composites")]
        out: PathBuf,
        /// TOML config; every field has a default (see README).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        seed: Option<u64>,
        /// Blending mode (overrides the config's `blend`); `all` renders each layout once per mode.
        #[arg(long, value_enum)]
        blend: Option<composite::config::Blend>,
        /// Worker threads, 0 = all cores (outputs do not depend on it).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        #[arg(long)]
        quiet: bool,
        #[command(flatten)]
        batch: BatchArgs,
    },
    /// Once every shard has finished: check that each unit is there exactly once, from one
    /// config and tool version, then write the manifest (and exports, or COCO for composites).
    Merge {
        /// The dataset folder the shards wrote into.
        dataset: PathBuf,
        /// Also check every file's contents against the BLAKE3 hash its journal recorded.
        #[arg(long)]
        verify_hashes: bool,
    },
    /// Show what arsynth makes of meshes before a long run: canonical frame with the source of
    /// each choice, metric size, triangles, closedness, resting poses, warnings; and a picture
    /// per mesh (front, side and top views in the canonical frame, axes and 3D box)
    Inspect {
        /// Mesh files (.obj, .gltf, .glb); their sidecars apply.
        meshes: Vec<PathBuf>,
        /// Also every mesh a config names (folders and globs expanded), with its settings.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Folder for the pictures (MESH_ID.inspect.png).
        #[arg(long, default_value = "inspect")]
        out: PathBuf,
    },
    /// Render a few frames of one scene into a contact sheet (no dataset written).
    Preview {
        /// A scene name from the config, or a scene folder.
        #[arg(long)]
        scene: String,
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value = "preview")]
        out: PathBuf,
        /// Frames on the sheet.
        #[arg(long, default_value_t = 4)]
        frames: usize,
        #[arg(long)]
        seed: Option<u64>,
        /// Instead: a sheet of the same frames with realism off (left) and on (right).
        #[arg(long)]
        compare_realism: bool,
        /// Light the scene with this equirectangular HDR environment (sets lighting.environment).
        #[arg(long)]
        environment: Option<PathBuf>,
    },
    /// Time the generate pipeline: frames/s and per-stage milliseconds.
    Bench {
        #[arg(long, default_value_t = 120)]
        frames: usize,
        /// Shoes per frame.
        #[arg(long, default_value_t = 3)]
        objects: usize,
        /// Mesh to use for the objects (default: the bundled ~23k-triangle shoe).
        #[arg(long)]
        mesh: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        threads: usize,
        #[arg(long)]
        config: Option<PathBuf>,
        /// Then time `check` on the frames written (self-consistency frames/s).
        #[arg(long)]
        check: bool,
        /// With --check: also time the reference model (crops/s).
        #[arg(long, requires = "check")]
        model: Option<PathBuf>,
    },
    /// Regenerate the bundled procedural shoe and AR scene.
    MakeAssets {
        /// Render the scene along this ARKit trajectory instead of a generated handheld path.
        #[arg(long)]
        trajectory: Option<PathBuf>,
        /// First pose of the trajectory to use.
        #[arg(long, default_value_t = 300)]
        start: usize,
        /// Use every N-th pose (the ARKit logs are ~60 Hz).
        #[arg(long, default_value_t = 2)]
        step: usize,
        #[arg(long, default_value_t = 60)]
        frames: usize,
        #[arg(long, default_value = make_assets::DEFAULT_SCENE_DIR)]
        scene_dir: PathBuf,
        /// Scene name (default: the scene folder's name).
        #[arg(long)]
        name: Option<String>,
        #[arg(long, default_value = make_assets::DEFAULT_MESH_DIR)]
        mesh_dir: PathBuf,
        /// Only the scene, not the shoe.
        #[arg(long)]
        scene_only: bool,
        /// Frame size WIDTHxHEIGHT (default 640x480; 480x640 along a trajectory).
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
    },
}

/// `WIDTHxHEIGHT`, e.g. `1920x1440`.
fn parse_size(text: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = text.split_once(['x', '×']).ok_or_else(|| format!("{text:?}: expected WIDTHxHEIGHT, e.g. 1920x1440"))?;
    let number = |s: &str| s.trim().parse::<u32>().map_err(|e| format!("{text:?}: {e}"));
    Ok((number(w)?, number(h)?))
}

/// Running one shard of a dataset, resuming, overwriting (see README: Running at scale).
#[derive(clap::Args)]
struct BatchArgs {
    /// This process's shard, INDEX/COUNT (e.g. 3/8). Without it the shard comes from the
    /// array job's environment (Slurm, Kubernetes, AWS Batch, Google Batch), else the whole dataset.
    #[arg(long)]
    shard: Option<arsynth::shard::Shard>,
    /// The shard count, where the engine gives only an index (a Kubernetes Indexed Job's
    /// JOB_COMPLETION_INDEX, a Slurm task resubmitted alone); or set ARSYNTH_SHARDS. It wins
    /// over the engine's count, and the array task's index is then the shard index.
    #[arg(long)]
    shards: Option<usize>,
    /// Only print how many units and frames the dataset and this shard have.
    #[arg(long)]
    dry_run: bool,
    /// Replace a dataset made with another config, other inputs or another tool version in
    /// the folder (only in a run without shards).
    #[arg(long)]
    overwrite: bool,
}

fn main() {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match run(Cli::parse()) {
        Ok(report) => println!("{report}"),
        Err(e) => {
            eprintln!("error: {e:#}");
            // Stopped by SIGTERM/SIGINT: the shell's status for it, so a batch system requeues.
            let code = e.chain().find_map(|c| c.downcast_ref::<arsynth::signals::Stopped>()).map_or(1, |s| s.exit_code());
            std::process::exit(code);
        }
    }
}

/// The imports and exports of other tools' formats.
fn run_format(command: Command) -> Result<String> {
    match command {
        Command::ImportObjectron { geometry, frames, out, name, every, rotate } => {
            objectron::import_command(&scene::objectron::ImportOptions { geometry, frames, out, name, every, rotation: rotate })
        }
        Command::ExportObjectron { dataset, shard_frames, sequence_examples, overwrite } => {
            let settings = arsynth::config::ObjectronExportConfig { export: true, shard_frames, sequence_examples };
            objectron::export_command(&objectron::ExportOptions { dataset, settings, overwrite })
        }
        Command::ExportWebdataset { dataset, shard_frames, overwrite } => {
            let settings = arsynth::config::WebDatasetConfig { shard_frames };
            webdataset::export_command(&webdataset::ExportOptions { dataset, settings, overwrite })
        }
        Command::ExportBop { dataset, overwrite, quiet } => {
            bop::export_command(&bop::ExportOptions { dataset, overwrite, progress: !quiet })
        }
        _ => unreachable!("run_format is called with the format commands"),
    }
}

/// Dispatches to the command; what it returns is printed on stdout.
fn run(cli: Cli) -> Result<String> {
    Ok(match cli.command {
        Command::Generate { config, out, seed, threads, quiet, targets, objectron, bop, batch } => {
            let BatchArgs { shard, shards, dry_run, overwrite } = batch;
            generate::command(&generate::GenerateOptions {
                config,
                out,
                seed,
                threads,
                targets,
                objectron,
                bop,
                progress: !quiet,
                shard,
                shards,
                dry_run,
                overwrite,
            })?
        }
        command @ (Command::ImportObjectron { .. }
        | Command::ExportObjectron { .. }
        | Command::ExportWebdataset { .. }
        | Command::ExportBop { .. }) => run_format(command)?,
        Command::Check { dataset, model, report, min_pixels, heatmap_threshold, local_max_distance, threads, quiet } => {
            let progress = !quiet;
            check::command(&check::CommandOptions {
                dataset,
                model,
                report,
                min_pixels,
                heatmap_threshold,
                local_max_distance,
                threads,
                progress,
            })?
        }
        Command::Composite { cutouts, backgrounds, distractors, count, out, config, seed, blend, threads, quiet, batch } => {
            let BatchArgs { shard, shards, dry_run, overwrite } = batch;
            let opts = composite::CommandOptions {
                cutouts,
                backgrounds,
                distractors,
                count,
                out,
                config,
                seed,
                blend,
                threads,
                progress: !quiet,
                shard,
                shards,
                dry_run,
                overwrite,
            };
            composite::command(&opts)?
        }
        Command::Merge { dataset, verify_hashes } => merge::command(&merge::MergeOptions { dataset, verify_hashes })?,
        Command::Inspect { meshes, config, out } => inspect::command(&inspect::InspectOptions { meshes, config, out })?,
        Command::Preview { scene, config, out, frames, seed, compare_realism, environment } => {
            preview::command(&preview::PreviewOptions { scene, config, out, frames, seed, compare_realism, environment })?
        }
        Command::Bench { frames, objects, mesh, threads, config, check, model } => {
            bench::command(&bench::BenchOptions { frames, objects, mesh, threads, config, check, model })?
        }
        Command::MakeAssets { trajectory, start, step, frames, scene_dir, name, mesh_dir, scene_only, size } => {
            let opts = make_assets::MakeAssetsOptions { trajectory, start, step, frames, scene_dir, name, mesh_dir, scene_only, size };
            make_assets::command(&opts)?
        }
    })
}
