//! `wisp` — keyframe physically simulated particles from the command line.
//!
//! The binary only parses arguments, calls the libraries and maps their
//! errors to exit codes: 0 success, 2 user error (bad scene, missing file,
//! bad arguments), 1 internal error.

mod bench;
mod cache;
mod commands;
mod error;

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
    /// Measure solver throughput on fixed scenarios.
    #[command(after_help = "Examples:\n  wisp bench\n  wisp bench --n 100000 --runs 5 --json")]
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
        } => {
            set_threads(threads)?;
            commands::run(&scene, out, format, quiet)
        }
        Command::Validate { scene } => commands::validate(&scene),
        Command::Schema => commands::schema(),
        Command::Inspect { dir, frame, json } => commands::inspect(&dir, frame, json),
        Command::Bench {
            n,
            runs,
            threads,
            json,
        } => {
            set_threads(threads)?;
            commands::bench(n, runs, json)
        }
    }
}

fn main() -> ExitCode {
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
            eprintln!("wisp: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
