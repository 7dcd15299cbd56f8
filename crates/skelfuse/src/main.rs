//! The skelfuse command-line tool: parses the arguments into typed values, dispatches to the
//! command's module (`cmd::*`), and prints errors with the flag that fixes them.

mod alloc;
mod cli;
mod cmd;
#[cfg(test)]
mod doc_commands;
mod hints;
mod overlay;
mod png;
mod report;

use clap::{CommandFactory, FromArgMatches};
use cli::{Cli, Command};
use std::process::ExitCode;

fn main() -> ExitCode {
    alloc::keep_freed_memory();
    // Rust ignores SIGPIPE, which turns a closed stdout (`skelfuse inspect D | head -1`) into a
    // panic. Take the default action instead: the process ends quietly, as Unix tools do.
    // Sockets are unaffected (std writes them with MSG_NOSIGNAL), so `stream --listen` survives
    // a client that goes away.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    ort_default();
    let matches = Cli::command().get_matches_from(cli::rewrite_import_format(std::env::args_os().collect()));
    let ran = hints::Ran::path_of(&matches);
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    match run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err}");
            // Library errors already quote their source in their message; print a cause only
            // where it adds something.
            let mut last = err.to_string();
            for cause in err.chain().skip(1) {
                let text = cause.to_string();
                if !last.contains(&text) {
                    eprintln!("  caused by: {text}");
                }
                last = text;
            }
            let ran: Vec<&str> = ran.iter().map(String::as_str).collect();
            if let Some(h) = hints::Ran::at(&ran).and_then(|ran| hints::hint(&err, &ran, hints::Built::THIS)) {
                eprintln!("  hint: {h}");
            }
            ExitCode::from(1)
        }
    }
}

/// ONNX Runtime's library where `ORT_DYLIB_PATH` does not name one: the library the build
/// named (build.rs), while it exists. Set before any thread starts, so that every runtime of
/// the process and its child processes see the same library.
fn ort_default() {
    const ORT_LIB: &str = env!("SKELFUSE_ORT_LIB");
    if std::env::var_os("ORT_DYLIB_PATH").is_none() && !ORT_LIB.is_empty() && std::path::Path::new(ORT_LIB).exists() {
        std::env::set_var("ORT_DYLIB_PATH", ORT_LIB);
    }
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Train(a) => return cmd::train::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Encode(a) => cmd::encode::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Import(a) => cmd::import::run(a),
        Command::Export(a) => cmd::export::run(a),
        Command::Layouts(a) => cmd::layouts::run(a),
        Command::Forward(a) => cmd::forward::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Predict(a) => cmd::predict::run(a),
        Command::Segment(a) => cmd::segment::run(a),
        Command::Refine(a) => cmd::refine::run(a),
        Command::BenchStep(a) => cmd::bench::step(a),
        Command::BenchPipeline(a) => cmd::bench::pipeline(a),
        Command::BenchStream(a) => cmd::bench::stream(a),
        Command::BenchModel(a) => cmd::bench_model::run(a),
        Command::Stream(a) => cmd::stream::run(a),
        Command::Sweep(a) => cmd::sweep::run(a),
        Command::Hands(a) => cmd::hands::run(a),
        Command::Pose(a) => cmd::pose::run(a, cmd::pose::Kind::Pose),
        Command::Holistic(a) => cmd::pose::run(a, cmd::pose::Kind::Holistic),
        Command::Report(a) => cmd::report::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Recognize(a) => cmd::recognize::run(a),
    }
    .map(|()| ExitCode::SUCCESS)
}
