//! `wisp merge`: join the shard caches of one run (`wisp run --shard I/N`)
//! into its cache, byte-identical to an unsharded run. The format work is
//! [`wisp_export::merge_shards`]'s; this file sorts its errors.

use std::path::PathBuf;

use wisp_export::MergeError;

use crate::cache;
use crate::error::CliError;

/// Examples shown by `wisp merge --help`.
pub const EXAMPLES: &str = "Examples:\n  wisp run howdy.json --shard 0/2 && wisp run howdy.json --shard 1/2\n  wisp merge howdy.shard-0-of-2 howdy.shard-1-of-2 --out howdy\n  wisp merge --format usd howdy.shard-0-of-2 howdy.shard-1-of-2 --out howdy_usd";

/// Arguments of `wisp merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The shard cache folders (all N of them, any order).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// The cache folder to write (replaced if it is a wisp cache holding only what wisp wrote; never a shard).
    #[arg(long)]
    pub out: PathBuf,
    /// `usd`: write only a small USD stage in --out that references each
    /// shard's own stage (no frame is copied). Without it, the merged cache
    /// has the run's formats, byte-identical to an unsharded run.
    #[arg(long, value_delimiter = ',')]
    pub format: Option<Vec<String>>,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

impl From<MergeError> for CliError {
    fn from(e: MergeError) -> Self {
        match e {
            MergeError::Shards(m) => CliError::user(m),
            MergeError::Attributes(e) => e.into(),
            MergeError::Setup(e) => cache::setup_error(e),
            MergeError::Write(e) => CliError::user(e.to_string()),
            MergeError::Other(m) => CliError::internal(m),
            MergeError::Stopped => CliError::interrupted(MergeError::Stopped.to_string()),
        }
    }
}

/// `wisp merge SHARD_DIR... --out DIR`.
pub fn run(args: &MergeArgs) -> Result<(), CliError> {
    if let Some(formats) = &args.format {
        return reference(args, formats);
    }
    cache::stop_cleanly_on_interrupt();
    cache::arm();
    let started = std::time::Instant::now();
    let first = wisp_export::merge_shards(&args.shards, &args.out, &cache::interrupted)?;
    if !args.quiet {
        say!(
            "wisp: merged {} shards into {} ({} frames, {} particles, {}) in {:.2} s",
            first.count,
            args.out.display(),
            first.run.frame_end - first.run.frame_start + 1,
            first.particles,
            first.formats.join(", "),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// `wisp merge --format usd SHARD_DIR... --out DIR`: the referencing stage.
fn reference(args: &MergeArgs, formats: &[String]) -> Result<(), CliError> {
    if formats != ["usd"] {
        return Err(CliError::user(format!(
            "--format {}: merge writes only usd (a stage referencing the shards' stages); \
             leave --format out to merge into the run's formats",
            formats.join(",")
        )));
    }
    let done = wisp_export::reference_shards(&args.shards, &args.out)?;
    if !args.quiet {
        say!(
            "wisp: wrote {} ({} bytes) referencing the USD stages of {} shards",
            done.stage.display(),
            done.bytes,
            done.info.count
        );
    }
    Ok(())
}
