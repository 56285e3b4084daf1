//! The arsynth command line: parse, call the library, print.

use anyhow::{bail, Context, Result};
use arsynth::config::{Config, SceneEntry};
use arsynth::{bench, bundled, generate, preview};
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
        Command::Generate { config, out, seed, threads, quiet } => {
            let mut config = load_config(&config)?;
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
        Command::Preview { scene, config, out, frames, seed } => {
            let mut config = load_config(&config)?;
            if let Some(s) = seed {
                config.seed = s;
            }
            let as_path = PathBuf::from(&scene);
            if as_path.join(arsynth::scene::SCENE_FILE).exists() {
                config.scenes = vec![SceneEntry { path: as_path }];
            }
            config.sequences.per_scene = 1;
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
            let job = generate::plan(config, scenes, meshes, warnings)?;
            let result = preview::preview(&job, index, frames, &out)?;
            let objects: usize = result.labels.iter().map(|l| l.objects.len()).sum();
            println!("wrote {} ({} frames, {} labelled objects)", result.path.display(), result.frames, objects);
        }
        Command::Bench { frames, mesh, threads, config } => {
            let config = config.map(|p| Config::load(&p)).transpose()?;
            let (summary, triangles) = bench::run(bench::BenchOptions { frames, mesh, threads, config })?;
            println!("{}", bench::report(&summary, triangles));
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
