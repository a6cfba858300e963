//! `wisp` — keyframe physically simulated particles from the command line.
//!
//! The binary only parses arguments, calls the libraries and maps their
//! errors to exit codes: 0 success, 2 user error (bad scene, missing file,
//! bad arguments), 1 internal error.

/// `eprintln!` that survives a closed stderr (`wisp run … 2>&1 | head -1`):
/// messages are best effort, and a broken pipe must not turn a finished run
/// into a panic.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// `println!` that survives a closed stdout (`wisp farm status | head -1`).
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

mod bench;
mod cache;
mod commands;
mod error;
mod farm;
mod limits;
mod preview;
mod render;
mod shard;
mod targets;

use clap::{Parser, Subcommand};
use error::CliError;
use std::path::PathBuf;
use std::process::ExitCode;

const EXAMPLES_RUN: &str = "Examples:
  wisp run samples/drift_and_return.json
  wisp run samples/drift_and_return.json --out /tmp/drift --format glb,ply --threads 2
  wisp run scene.json --quiet";

#[derive(Parser)]
#[command(
    name = "wisp",
    version,
    about = "Keyframe physically simulated particles: scenes in, point caches out.",
    after_help = "Examples:
  wisp run samples/drift_and_return.json        simulate and write the cache beside the scene
  wisp validate scene.json                      check a scene without simulating
  wisp inspect samples/drift_and_return         summarise a cache
  wisp schema > wisp-scene.schema.json          JSON Schema for editor autocompletion
  wisp preview CACHE --out sheet.png            contact sheet of a cache (no Blender)
  wisp bench --n 1000000                        measure solver throughput"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene and write its cache directory.
    #[command(after_help = EXAMPLES_RUN)]
    Run {
        /// The scene file (JSON).
        scene: PathBuf,
        /// Cache directory; default: output.dir of the scene, else the scene's name beside it.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Comma-separated formats (glb, ply, ...); default: output.formats of the scene.
        #[arg(long, value_delimiter = ',')]
        format: Option<Vec<String>>,
        /// Worker threads (default: all cores). Results are identical for any value.
        #[arg(long)]
        threads: Option<usize>,
        /// No progress output.
        #[arg(long, short)]
        quiet: bool,
        /// Run even when the estimated memory or cache size exceeds what is available.
        #[arg(long)]
        force: bool,
        /// Compute only shard I of N (0 <= I < N) into a shard cache (default: the cache
        /// folder's name + .shard-I-of-N); `wisp merge` joins the N shards.
        #[arg(long, value_name = "I/N")]
        shard: Option<shard::ShardArg>,
        /// Continue the interrupted run of this cache from its last checkpoint (same scene,
        /// --out, --format and --shard); the result is byte-identical to an uninterrupted run.
        /// Without an interrupted run, starts one.
        #[arg(long)]
        resume: bool,
        /// Checkpoint every N frames for --resume (0: never); default: every 20 s, further
        /// apart for big runs (checkpoints stay under 5 % of the time).
        #[arg(long, value_name = "N")]
        checkpoint_every: Option<u32>,
    },
    /// Join the shard caches of one run into its cache, byte-identical to an unsharded run.
    #[command(
        after_help = "Example:\n  wisp run howdy.json --shard 0/2 && wisp run howdy.json --shard 1/2\n  wisp merge howdy.shard-0-of-2 howdy.shard-1-of-2 --out howdy"
    )]
    Merge {
        /// The shard cache folders (all N of them, any order).
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// The cache folder to write.
        #[arg(long)]
        out: PathBuf,
        /// No progress output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Check a scene (syntax, fields, referenced files) without simulating.
    #[command(after_help = "Example:\n  wisp validate samples/drift_and_return.json")]
    Validate {
        /// The scene file (JSON).
        scene: PathBuf,
    },
    /// Print the JSON Schema of scene files.
    #[command(after_help = "Example:\n  wisp schema > wisp-scene.schema.json")]
    Schema,
    /// Summarise a cache: frames, particle counts, bounds, attributes.
    #[command(
        after_help = "Examples:\n  wisp inspect samples/drift_and_return\n  wisp inspect DIR --frame 24"
    )]
    Inspect {
        /// The cache directory (holding manifest.json).
        dir: PathBuf,
        /// Also read this frame's files and summarise their contents.
        #[arg(long)]
        frame: Option<u32>,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Render a cache's frames to PNG with POV-Ray or Blender (Cycles, CPU).
    #[command(after_help = "Examples:
  wisp run samples/drift_and_return.json --format glb,pov
  wisp render samples/drift_and_return --engine povray --frames 1..24 --size 640x360
  wisp render samples/drift_and_return --engine blender --frames 73 --samples 32")]
    Render {
        /// The cache directory (holding manifest.json).
        dir: PathBuf,
        /// Renderer.
        #[arg(long, value_enum, default_value = "povray")]
        engine: render::Engine,
        /// Frames a..b or one frame n (default: all).
        #[arg(long, value_parser = render::parse_frames)]
        frames: Option<(u32, u32)>,
        /// Picture size WxH.
        #[arg(long, value_parser = render::parse_size, default_value = "960x540")]
        size: (u32, u32),
        /// Cycles samples per pixel (Blender).
        #[arg(long, default_value_t = 32)]
        samples: u32,
        /// Render as smoke (Blender: the volume; POV-Ray: the pov-smoke frames).
        #[arg(long)]
        smoke: bool,
        /// Output folder for frame_NNNN.png (default: DIR/render).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Blender executable or a Python with bpy (default: WISP_BLENDER, PATH, then the bpy venvs of scripts/blender/install.sh).
        #[arg(long)]
        blender: Option<PathBuf>,
    },
    /// Save a mesh (.obj, .gltf, .glb) as a reusable boundary target (.glb).
    #[command(after_help = "Examples:
  wisp boundary logo.glb                        writes logo.target.glb beside it
  wisp boundary rock.obj --fill surface --scale 0.5 --out rock_coat.glb
Use it in a scene as { \"file\": \"logo.target.glb\" }.")]
    Boundary {
        /// The mesh file.
        mesh: PathBuf,
        /// Fill the enclosed volume (closed meshes) or the surface.
        #[arg(long, value_enum, default_value = "volume")]
        fill: targets::FillArg,
        /// Uniform scale applied before --translate.
        #[arg(long, default_value_t = 1.0)]
        scale: f32,
        /// Offset x,y,z (m) applied after scaling.
        #[arg(long, value_parser = targets::parse_vec3, allow_hyphen_values = true)]
        translate: Option<[f32; 3]>,
        /// The target file (default: MESH's name with .target.glb, beside it).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Save text as a reusable boundary target (.glb): flat, or extruded with --depth.
    #[command(after_help = "Examples:
  wisp text Howdy --out howdy.glb
  wisp text \"Hi there\" --font Some.ttf --size 0.3 --depth 0.05 --center 0,1.2,0 --out hi.glb")]
    Text {
        /// The text (a \n in it breaks the line).
        text: String,
        /// A TrueType/OpenType font (default: the embedded DejaVu Sans).
        #[arg(long)]
        font: Option<PathBuf>,
        /// Cap height, m.
        #[arg(long, default_value_t = 0.5)]
        size: f32,
        /// Extrusion thickness, m (0 = flat).
        #[arg(long, default_value_t = 0.0)]
        depth: f32,
        /// Centre of the text block x,y,z, m.
        #[arg(long, value_parser = targets::parse_vec3, allow_hyphen_values = true, default_value = "0,0,0")]
        center: [f32; 3],
        /// The target file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw a quick picture without Blender: a PNG (one frame or a contact sheet) or an animated GIF.
    #[command(after_help = preview::EXAMPLES)]
    Preview(preview::PreviewArgs),
    /// Run a scene on a Slurm cluster: shard jobs, a merge, render jobs; status and retry.
    #[command(after_help = farm::EXAMPLES)]
    Farm(farm::FarmArgs),
    /// Measure solver throughput on fixed scenarios.
    #[command(
        after_help = "Examples:\n  wisp bench\n  wisp bench --n 100000 --runs 5 --json\n  wisp bench --all --n 100000\n  wisp bench --only letter_s,howdy_1m"
    )]
    Bench {
        /// Particles in the scenario.
        #[arg(long, default_value_t = 1_000_000)]
        n: usize,
        /// Repetitions; the median is reported.
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// One JSON object per scenario instead of a table.
        #[arg(long)]
        json: bool,
        /// Every scenario, not only the first: plausibility, density_refine, thread scaling,
        /// cost per particle-substep at 1e4..1e7, letter_s, Howdy and 10 M end to end with glb
        /// output, memory bandwidth and the bound it sets (takes a few minutes).
        #[arg(long)]
        all: bool,
        /// Only these scenarios, comma separated: position_keyframe, plausibility,
        /// density_refine, thread_scaling, cost, letter_s, howdy_1m, big_10m, bandwidth.
        #[arg(long, value_delimiter = ',', value_name = "NAME")]
        only: Vec<String>,
    },
}

fn set_threads(threads: Option<usize>) -> Result<(), CliError> {
    if let Some(n) = threads {
        if n == 0 {
            return Err(CliError::user("--threads must be at least 1"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| CliError::internal(format!("cannot start {n} threads: {e}")))?;
    }
    Ok(())
}

fn dispatch(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Run {
            scene,
            out,
            format,
            threads,
            quiet,
            force,
            shard,
            resume,
            checkpoint_every,
        } => {
            set_threads(threads)?;
            let checkpoint_every = match checkpoint_every {
                None => commands::CheckpointEvery::Auto,
                Some(0) => commands::CheckpointEvery::Never,
                Some(n) => commands::CheckpointEvery::Frames(n),
            };
            commands::run(
                &scene,
                commands::RunOptions {
                    out,
                    formats: format,
                    quiet,
                    force,
                    shard,
                    resume,
                    checkpoint_every,
                },
            )
        }
        Command::Merge { shards, out, quiet } => shard::merge(&shards, &out, quiet),
        Command::Validate { scene } => commands::validate(&scene),
        Command::Schema => commands::schema(),
        Command::Inspect { dir, frame, json } => commands::inspect(&dir, frame, json),
        Command::Render {
            dir,
            engine,
            frames,
            size,
            samples,
            smoke,
            out,
            blender,
        } => render::render(
            &dir,
            &render::RenderOptions {
                engine,
                frames,
                size,
                samples,
                smoke,
                out,
                blender,
            },
        ),
        Command::Boundary {
            mesh,
            fill,
            scale,
            translate,
            out,
        } => targets::boundary(&mesh, fill, scale, translate, out),
        Command::Text {
            text,
            font,
            size,
            depth,
            center,
            out,
        } => targets::text(&targets::TextArgs {
            text,
            font,
            size,
            depth,
            center,
            out,
        }),
        Command::Preview(args) => preview::preview(&args),
        Command::Farm(args) => farm::farm(&args),
        Command::Bench {
            n,
            runs,
            threads,
            json,
            all,
            only,
        } => {
            set_threads(threads)?;
            bench::run(&bench::Options {
                n,
                runs,
                json,
                all,
                only,
            })
        }
    }
}

fn main() -> ExitCode {
    // Panics that a loader catches and reports as a one-line error (a
    // third-party triangulator's or glTF reader's) print nothing more.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !wisp_shapes::panic_is_contained() {
            default_hook(info);
        }
    }));
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say!("wisp: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
