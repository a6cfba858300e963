//! `wisp convert`: re-encode an existing cache into other formats without
//! re-simulating. The format work is [`wisp_export::convert_cache`]'s; this
//! file parses the arguments and sorts its errors.

use std::path::PathBuf;

use wisp_export::ConvertError;

use crate::cache;
use crate::error::CliError;

/// Examples shown by `wisp convert --help`.
pub const EXAMPLES: &str = "Examples:\n  wisp convert samples/howdy --format usd --out howdy_usd\n  wisp convert shot --format ply,pc2 --out shot_ply\n  wisp convert houdini_points/ --fps 25 --format glb --out shot   (points_0001.vdb ...; --features vdb)";

/// Arguments of `wisp convert`.
#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    /// The cache folder to read (its glb frames, else its ply frames), or a
    /// folder of OpenVDB points files NAME_0001.vdb ... (a build with --features vdb).
    pub cache: PathBuf,
    /// Comma-separated formats to write (glb, ply, usd, pc2, pov, ...).
    #[arg(long, value_delimiter = ',', required = true)]
    pub format: Vec<String>,
    /// The cache folder to write (replaced if it is a wisp cache holding only what wisp wrote; never the input).
    #[arg(long)]
    pub out: PathBuf,
    /// Frames per second of a folder of .vdb files (default 24; a wisp cache has its own).
    #[arg(long)]
    pub fps: Option<f32>,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

impl From<ConvertError> for CliError {
    fn from(e: ConvertError) -> Self {
        match e {
            ConvertError::Source(e) => CliError::user(e.to_string()),
            ConvertError::Setup(e) => cache::setup_error(e),
            ConvertError::Write(e) => CliError::user(e.to_string()),
            ConvertError::Other(m) => CliError::internal(m),
            ConvertError::Stopped => CliError::interrupted(ConvertError::Stopped.to_string()),
        }
    }
}

/// `wisp convert CACHE --format F[,F...] --out DIR`.
pub fn run(args: &ConvertArgs) -> Result<(), CliError> {
    let formats: Vec<String> = args.format.iter().map(|f| f.trim().to_string()).collect();
    cache::check_formats(&formats)?;
    if formats.iter().any(|f| f == "state") {
        return Err(CliError::user(
            "--format: state frames are written by wisp run --shard, not by convert",
        ));
    }
    cache::stop_cleanly_on_interrupt();
    cache::arm();
    let started = std::time::Instant::now();
    let names: Vec<&str> = formats.iter().map(String::as_str).collect();
    let done = wisp_export::convert_cache(
        &args.cache,
        &names,
        &args.out,
        args.fps,
        &cache::interrupted,
    )?;
    if !args.quiet {
        say!(
            "wisp: converted {} ({} frames, from {}) into {} ({}) in {:.2} s",
            args.cache.display(),
            done.frames,
            done.source_format,
            args.out.display(),
            formats.join(", "),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
