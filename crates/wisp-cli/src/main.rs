//! `wisp` — keyframe physically simulated particles from the command line.
//! Everything is in the library: [`wisp_cli::run`](fn@wisp_cli::run).

fn main() -> std::process::ExitCode {
    wisp_cli::run(std::env::args_os())
}
