//! `wisp` — keyframe physically simulated particles from the command line.
//!
//! The library behind the binary: [`run`](fn@run) parses the arguments, calls the
//! subcommand's `run` with its whole argument struct, and maps errors to
//! exit codes: 0 success, 2 user error (bad scene, missing file, bad
//! arguments, a cache written by another version), 1 internal error, 130
//! interrupted. One file per subcommand, each with its clap `Args` struct:
//! [`run`](mod@run), [`merge`], [`validate`], [`schema`], [`inspect`],
//! [`render`], [`targets`] (`boundary`, `text`), [`preview`], [`farm`],
//! [`bench`](mod@bench), [`view`], [`watch`]; shared argument parsers in [`args`], errors in [`error`].
#![cfg_attr(test, allow(clippy::unwrap_used))]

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

pub mod args;
pub mod bench;
mod cache;
pub mod convert;
pub mod error;
pub mod farm;
mod framing;
pub mod inspect;
mod limits;
pub mod merge;
pub mod preview;
pub mod render;
pub mod run;
mod scene;
pub mod schema;
pub mod targets;
mod tools;
pub mod validate;
pub mod view;
pub mod watch;
mod write_bench;

use std::ffi::OsString;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
pub use error::CliError;

/// The command line: one subcommand.
#[derive(Parser)]
#[command(
    name = "wisp",
    version,
    about = "Keyframe physically simulated particles: scenes in, point caches out.",
    after_help = "Examples:
  wisp run samples/drift_and_return.json        simulate and write the cache beside the scene
  wisp validate scene.json                      check a scene without simulating
  wisp inspect samples/drift_and_return         summarise a cache
  wisp convert CACHE --format usd --out DIR     re-encode a cache (here: a USD stage)
  wisp schema > wisp-scene.schema.json          JSON Schema for editor autocompletion
  wisp preview CACHE --out sheet.png            contact sheet of a cache (no Blender)
  wisp view CACHE                               scrub and orbit a cache in the browser
  wisp watch scene.json                         the same page, re-simulated on every save
  wisp bench --n 1000000                        measure solver throughput"
)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands, each with its own arguments.
#[derive(Subcommand)]
pub enum Command {
    /// Simulate a scene and write its cache directory.
    #[command(after_help = run::EXAMPLES)]
    Run(run::RunArgs),
    /// Join the shard caches of one run into its cache, byte-identical to an unsharded run.
    #[command(after_help = merge::EXAMPLES)]
    Merge(merge::MergeArgs),
    /// Re-encode an existing cache into other formats (glb, ply, usd, ...) without re-simulating.
    #[command(after_help = convert::EXAMPLES)]
    Convert(convert::ConvertArgs),
    /// Check a scene (syntax, fields, referenced files) without simulating.
    #[command(after_help = "Example:\n  wisp validate samples/drift_and_return.json")]
    Validate(validate::ValidateArgs),
    /// Print the JSON Schema of scene files.
    #[command(after_help = "Example:\n  wisp schema > wisp-scene.schema.json")]
    Schema(schema::SchemaArgs),
    /// Summarise a cache: frames, particle counts, bounds, attributes.
    #[command(
        after_help = "Examples:\n  wisp inspect samples/drift_and_return\n  wisp inspect DIR --frame 24"
    )]
    Inspect(inspect::InspectArgs),
    /// Render a cache's frames to PNG with POV-Ray or Blender (Cycles, CPU).
    #[command(after_help = render::EXAMPLES)]
    Render(render::RenderArgs),
    /// Save a mesh (.obj, .gltf, .glb) as a reusable boundary target (.glb).
    #[command(after_help = targets::BOUNDARY_EXAMPLES)]
    Boundary(targets::BoundaryArgs),
    /// Save text as a reusable boundary target (.glb): flat, or extruded with --depth.
    #[command(after_help = targets::TEXT_EXAMPLES)]
    Text(targets::TextArgs),
    /// Draw a quick picture without Blender: a PNG (one frame or a contact sheet) or an animated GIF.
    #[command(after_help = preview::EXAMPLES)]
    Preview(preview::PreviewArgs),
    /// Run a scene on a Slurm cluster: shard jobs, a merge, render jobs; status and retry.
    #[command(after_help = farm::EXAMPLES)]
    Farm(farm::FarmArgs),
    /// Measure solver throughput on fixed scenarios.
    #[command(after_help = bench::EXAMPLES)]
    Bench(bench::BenchArgs),
    /// Look at a cache in the browser: scrub, play, orbit (served on 127.0.0.1 only).
    #[command(after_help = view::EXAMPLES)]
    View(view::ViewArgs),
    /// Simulate a scene and show it in the browser, again on every save of it or its files.
    #[command(after_help = watch::EXAMPLES)]
    Watch(watch::WatchArgs),
}

/// Runs the parsed command line.
pub fn execute(cli: &Cli) -> Result<(), CliError> {
    match &cli.command {
        Command::Run(a) => run::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Validate(a) => validate::run(a),
        Command::Schema(a) => schema::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Render(a) => render::run(a),
        Command::Boundary(a) => targets::boundary(a),
        Command::Text(a) => targets::text(a),
        Command::Preview(a) => preview::run(a),
        Command::Farm(a) => farm::run(a),
        Command::Bench(a) => bench::run(a),
        Command::View(a) => view::run(a),
        Command::Watch(a) => watch::run(a),
    }
}

/// `wisp ARGS...`: parses `args` (the program name first, as
/// [`std::env::args_os`] gives them), runs the subcommand and prints its
/// error as one line; returns the exit code.
pub fn run<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    // Panics that a loader catches and reports as a one-line error (a
    // third-party triangulator's or glTF reader's) print nothing more.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !wisp_shapes::panic_is_contained() {
            default_hook(info);
        }
    }));
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match execute(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say!("wisp: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
