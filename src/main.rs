//! The arsynth command line: parse, call the library, print.

use anyhow::{bail, Context, Result};
use arsynth::config::{Config, SceneEntry, TargetsKind};
use arsynth::{bench, bundled, check, generate, mobilepose, preview};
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
        blend: Option<arsynth::composite::config::Blend>,
        /// Worker threads, 0 = all cores (outputs do not depend on it).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        #[arg(long)]
        quiet: bool,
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
        /// Mesh to use for the 3 objects (default: the bundled ~23k-triangle shoe).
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
        #[arg(long, default_value = bundled::DEFAULT_SCENE_DIR)]
        scene_dir: PathBuf,
        /// Scene name (default: the scene folder's name).
        #[arg(long)]
        name: Option<String>,
        #[arg(long, default_value = bundled::DEFAULT_MESH_DIR)]
        mesh_dir: PathBuf,
        /// Only the scene, not the shoe.
        #[arg(long)]
        scene_only: bool,
    },
}

fn load_config(path: &Option<PathBuf>) -> Result<Config> {
    match path {
        Some(p) => Config::load(p),
        None => Ok(Config::bundled()),
    }
}

fn human_bytes(b: u64) -> String {
    let mb = b as f64 / (1024.0 * 1024.0);
    if mb >= 1024.0 {
        format!("{:.2} GiB", mb / 1024.0)
    } else {
        format!("{mb:.1} MiB")
    }
}

fn main() {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Generate { config, out, seed, threads, quiet, targets, objectron } => {
            let mut config = load_config(&config)?;
            if let Some(t) = targets {
                config.output.targets = t;
            }
            if objectron {
                config.output.objectron.export = true;
            }
            if let Some(s) = seed {
                config.seed = s;
            }
            if let Some(t) = threads {
                config.threads = t;
            }
            let out = out.unwrap_or_else(|| config.out.clone());
            config.out = out.clone();
            arsynth::output::ensure_writable_dir(&out)?;
            let (scenes, meshes, warnings) = generate::load_inputs(&config)?;
            for w in &warnings {
                eprintln!("warning: {w}");
            }
            let job = generate::plan(config, scenes, meshes, warnings)?;
            let summary = generate::run(job, &out, !quiet)?;
            println!(
                "wrote {} frames, {} labelled objects to {} in {:.1} s ({:.1} frames/s), {}; adapter {}",
                summary.frames,
                summary.objects,
                out.display(),
                summary.seconds,
                summary.fps(),
                human_bytes(summary.bytes),
                summary.adapter
            );
        }
        Command::ImportObjectron { geometry, frames, out, name, every, rotate } => {
            let opts = arsynth::scene::objectron::ImportOptions { geometry, frames, out: out.clone(), name, every, rotation: rotate };
            let r = arsynth::scene::objectron::import(&opts)?;
            for w in &r.warnings {
                eprintln!("warning: {w}");
            }
            println!(
                "imported {} of {} records as {} frames of {}×{} (turned {:?} from the sensor image, scaled ×{:.4}), {} planes ({} horizontal) into {}",
                r.frames,
                r.records,
                r.frames,
                r.width,
                r.height,
                r.rotation,
                r.scale,
                r.planes,
                r.horizontal_planes,
                out.display()
            );
        }
        Command::ExportObjectron { dataset, shard_frames } => {
            let s = arsynth::output::objectron::export_dataset(&dataset, shard_frames)?;
            println!(
                "exported {} frames of {} sequences: {} annotation files, {} TFRecord shards in {}",
                s.frames,
                s.sequences,
                s.annotations.len(),
                s.tfrecords.len(),
                dataset.join(arsynth::output::objectron::EXPORT_DIR).display()
            );
        }
        Command::Check { dataset, model, report, min_pixels, heatmap_threshold, local_max_distance, threads, quiet } => {
            if threads > 0 {
                rayon::ThreadPoolBuilder::new().num_threads(threads).build_global().context("starting the thread pool")?;
            }
            let report_dir = report.unwrap_or_else(|| dataset.join("check"));
            let opts = check::CheckOptions {
                model,
                report_dir: report_dir.clone(),
                reference: check::reference::Options {
                    min_pixels,
                    decoder: mobilepose::DecoderConfig { local_max_distance, heatmap_threshold },
                },
            };
            let r = check::run(&dataset, &opts, !quiet)?;
            let s = &r.summary;
            println!("checked {} frames, {} objects in {:.1} s ({:.0} frames/s)", s.frames, s.objects, s.seconds, s.frames_per_second);
            if let (Some(min), Some(mean)) = (s.epnp_round_trip_min_iou, s.epnp_round_trip_mean_iou) {
                println!("EPnP round trip from labelled keypoints: 3D IoU min {min:.6}, mean {mean:.6}");
            }
            if let Some(m) = &s.model {
                println!(
                    "reference model: {} of {} objects predicted; AP@0.5 3D IoU {:.3} (oracle scale), {:.3} (plane scale); mean 2D error {:.4} ({:.4} modulo symmetry); mean score {:.3}",
                    m.detected, m.evaluated, m.ap_oracle_scale.ap_at_50, m.ap_plane_scale.ap_at_50, m.mean_error_2d, m.mean_error_2d_symmetric, m.mean_score
                );
            }
            println!("report: {}", report_dir.join("report.html").display());
            if s.violations > 0 {
                let reasons: Vec<String> = s.violations_by_reason.iter().map(|(k, v)| format!("{k} ×{v}")).collect();
                bail!("{} self-consistency violations: {} (details in {})", s.violations, reasons.join(", "), report_dir.join("report.json").display());
            }
            println!("no self-consistency violations");
        }
        Command::Composite { cutouts, backgrounds, distractors, count, out, config, seed, blend, threads, quiet } => {
            use arsynth::composite::{self, config::CompositeConfig};
            if threads > 0 {
                rayon::ThreadPoolBuilder::new().num_threads(threads).build_global().context("starting the thread pool")?;
            }
            let mut cfg = match &config {
                Some(p) => CompositeConfig::load(p)?,
                None => CompositeConfig::default(),
            };
            if let Some(n) = count {
                cfg.count = n;
            }
            if let Some(s) = seed {
                cfg.seed = s;
            }
            if let Some(b) = blend {
                cfg.blend = b;
            }
            let job = composite::prepare(cfg, &cutouts, &backgrounds, distractors.as_deref())?;
            for r in &job.rejected {
                eprintln!("rejected cut-out {}: {:?}, {}", r.file, r.reason, r.detail);
            }
            let s = composite::run(&job, &out, !quiet)?;
            println!(
                "wrote {} composites ({} images, {} objects, {} dropped as covered) to {} in {:.1} s ({:.1} images/s); {} of {} cut-outs rejected (see rejected.json)",
                s.composites,
                s.images,
                s.objects,
                s.dropped,
                out.display(),
                s.seconds,
                s.images_per_second(),
                s.rejected,
                s.rejected + job.cutouts.len() + job.distractors.len()
            );
        }
        Command::Preview { scene, config, out, frames, seed, compare_realism, environment } => {
            let mut config = load_config(&config)?;
            if let Some(s) = seed {
                config.seed = s;
            }
            let as_path = PathBuf::from(&scene);
            if as_path.join(arsynth::scene::SCENE_FILE).exists() {
                config.scenes = vec![SceneEntry { path: as_path }];
            }
            config.sequences.per_scene = 1;
            if let Some(env) = environment {
                config.lighting.environment = Some(env);
            }
            let (scenes, meshes, warnings) = generate::load_inputs(&config)?;
            for w in &warnings {
                eprintln!("warning: {w}");
            }
            let index = match scenes.iter().position(|s| s.name == scene || s.dir == PathBuf::from(&scene)) {
                Some(i) => i,
                None => bail!(
                    "no scene {scene:?}: give a scene folder or one of {:?}",
                    scenes.iter().map(|s| s.name.as_str()).collect::<Vec<_>>()
                ),
            };
            if compare_realism {
                let plain_config = config.without_realism();
                let name = match &config.lighting.environment {
                    Some(e) => format!("{}-{}", scenes[index].name, e.file_stem().and_then(|s| s.to_str()).unwrap_or("environment")),
                    None => scenes[index].name.clone(),
                };
                let plain = generate::plan(plain_config, scenes.clone(), meshes.clone(), vec![])?;
                let job = generate::plan(config, scenes, meshes, warnings)?;
                let path = preview::realism_sheet(&plain, &job, index, frames, &out, &name)?;
                println!("wrote {} ({frames} frames; left realism off, right on)", path.display());
                return Ok(());
            }
            let job = generate::plan(config, scenes, meshes, warnings)?;
            let result = preview::preview(&job, index, frames, &out)?;
            let objects: usize = result.labels.iter().map(|l| l.objects.len()).sum();
            println!("wrote {} ({} frames, {} labelled objects)", result.path.display(), result.frames, objects);
        }
        Command::Bench { frames, mesh, threads, config, check, model } => {
            let config = config.map(|p| Config::load(&p)).transpose()?;
            let (summary, triangles, dataset) = bench::run(bench::BenchOptions { frames, mesh, threads, config })?;
            println!("{}", bench::report(&summary, triangles));
            if check {
                println!("{}", bench::check(dataset.path(), model.as_deref())?);
            }
        }
        Command::MakeAssets { trajectory, start, step, frames, scene_dir, name, mesh_dir, scene_only } => {
            if !scene_only {
                let tris = bundled::make_shoe(&mesh_dir)?;
                println!("wrote the procedural shoe ({tris} triangles) to {}", mesh_dir.display());
            }
            let name = match name {
                Some(n) => n,
                None => scene_dir.file_name().and_then(|n| n.to_str()).context("scene_dir has no folder name")?.to_string(),
            };
            let (path, width, height) = match &trajectory {
                Some(file) => (bundled::CameraPath::Arkit { file, start, step, frames }, 480, 640),
                None => (bundled::CameraPath::Handheld { frames }, 640, 480),
            };
            let spec = bundled::SceneSpec { name, path, width, height, backend: Default::default() };
            let n = bundled::make_scene(&scene_dir, &spec)?;
            println!("wrote scene {} ({n} frames, {width}×{height}) to {}", spec.name, scene_dir.display());
        }
    }
    Ok(())
}
