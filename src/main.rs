//! The arsynth command line: parse, call the library, print. Each command's options are typed
//! once, as a `clap::Args` struct beside the command (`arsynth::commands`).

use anyhow::Result;
use arsynth::commands::{
    bench, bop, capture, check, composite, generate, inspect, make_assets, merge, objectron, preview, stats, webdataset,
};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "arsynth", version, about = "Synthetic training data for real-time 3D object detection and pose estimation")]
// A flag given twice takes its last value: batch recipes append their own (`--quiet`).
#[command(args_override_self = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate a labelled Synthetic-3D dataset (bundled defaults without --config).
    Generate(generate::GenerateOptions),
    /// Once every shard has finished: check that each unit is there exactly once, from one
    /// config and tool version, then write the manifest (and exports, or COCO for composites).
    Merge(merge::MergeOptions),
    /// Render a few frames of one scene into a contact sheet (no dataset written).
    Preview(preview::PreviewOptions),
    /// Check a dataset's labels: self-consistency, EPnP round trip, and agreement with a
    /// reference model. Exits non-zero when a self-consistency check fails.
    Check(check::CheckCommandOptions),
    /// How a dataset's objects are distributed (distance, on-screen size, viewpoint,
    /// visibility, truncation, per frame and per mesh), from its labels: stats.json and a sheet.
    Stats(stats::StatsOptions),
    /// Synthetic-2D: paste alpha-cut photos onto backgrounds; COCO instances with RLE masks.
    Composite(composite::CompositeOptions),
    /// Import a capture recorded with a phone app (3D Scanner App, Record3D, Stray Scanner,
    /// ARKitScenes, transforms.json) as a scene: planes found in its depth or images, light
    /// estimated from its frames, no location data.
    ImportCapture(capture::ImportCaptureOptions),
    /// Import an Objectron AR session (geometry.pbdata + extracted video frames) as a scene.
    ImportObjectron(objectron::ImportObjectronOptions),
    /// Write Objectron annotations (one Sequence per sequence) and sharded tf.Example
    /// TFRecords for a finished dataset, into DATASET/objectron/.
    ExportObjectron(objectron::ExportObjectronOptions),
    /// Write a finished dataset as WebDataset tar shards (one sample per frame, every file
    /// of the frame), into DATASET/webdataset/.
    ExportWebdataset(webdataset::ExportWebdatasetOptions),
    /// Write a finished dataset in the BOP-scenewise layout (models in mm, poses in OpenCV
    /// camera axes, depth, full and visible masks, COCO), into DATASET/bop/.
    ExportBop(bop::ExportBopOptions),
    /// Show what arsynth makes of meshes before a long run: canonical frame with the source of
    /// each choice, metric size, triangles, closedness, resting poses, warnings; and a picture
    /// per mesh (front, side and top views in the canonical frame, axes and 3D box).
    Inspect(inspect::InspectOptions),
    /// Time the generate pipeline: frames/s and per-stage milliseconds.
    Bench(bench::BenchOptions),
    /// Regenerate the bundled procedural shoe and AR scene.
    MakeAssets(make_assets::MakeAssetsOptions),
}

fn main() {
    // Before any thread starts: it sets an environment variable (see its comment).
    arsynth::skip_window_system_probe();
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match run(Cli::parse().command) {
        Ok(report) => println!("{report}"),
        Err(e) => {
            eprintln!("error: {e:#}");
            // Stopped by SIGTERM/SIGINT: the shell's status for it, so a batch system requeues.
            let code = e.chain().find_map(|c| c.downcast_ref::<arsynth::Stopped>()).map_or(1, |s| s.exit_code());
            std::process::exit(code);
        }
    }
}

/// SIGTERM and SIGINT stop a long run between frames (a second SIGINT ends the process): the
/// CLI's choice, which the library leaves to its caller.
fn stop_on_signals() -> Result<arsynth::StopFlag> {
    use anyhow::Context;
    arsynth::StopFlag::on_signals().context("installing the SIGTERM and SIGINT handlers")
}

/// Dispatches to the command; what it returns is printed on stdout.
fn run(command: Command) -> Result<String> {
    match command {
        Command::Generate(o) => generate::command(&o, &stop_on_signals()?),
        Command::Merge(o) => merge::command(&o),
        Command::Preview(o) => preview::command(&o),
        Command::Check(o) => check::command(&o),
        Command::Stats(o) => stats::command(&o),
        Command::Composite(o) => composite::command(&o, &stop_on_signals()?),
        Command::ImportCapture(o) => capture::command(&o),
        Command::ImportObjectron(o) => objectron::import_command(&o),
        Command::ExportObjectron(o) => objectron::export_command(&o),
        Command::ExportWebdataset(o) => webdataset::export_command(&o),
        Command::ExportBop(o) => bop::export_command(&o),
        Command::Inspect(o) => inspect::command(&o),
        Command::Bench(o) => bench::command(&o),
        Command::MakeAssets(o) => make_assets::command(&o),
    }
}
