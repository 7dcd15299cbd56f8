//! The skelfuse command-line tool: parses the arguments into typed values, dispatches to the
//! command's module (`cmd::*`), and prints errors with the flag that fixes them.

mod alloc;
mod cli;
mod cmd;
mod overlay;
mod png;
mod report;

use clap::Parser;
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
    let cli = Cli::parse_from(cli::rewrite_import_format(std::env::args_os().collect()));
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
            if let Some(h) = hint(&err) {
                eprintln!("  hint: {h}");
            }
            ExitCode::from(1)
        }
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

/// The command-line option that answers a library error, where one does (the libraries state
/// what went wrong and name no flags).
fn hint(err: &anyhow::Error) -> Option<&'static str> {
    use skelfuse_data::DataError;
    use skelfuse_hands::HandsError;
    use skelfuse_nn::NnError;
    for cause in err.chain() {
        if let Some(e) = cause.downcast_ref::<DataError>() {
            match e {
                DataError::Exists(_) => return Some("pass --force to replace it"),
                DataError::BadFiles(_) => return Some("pass --skip-bad to import the rest"),
                DataError::SelectionWithoutHands(_) => return Some("pass a --select with hands (+hands2d or +hands3d), or a fusion without hands"),
                DataError::SelectionUnavailable { .. } => return Some("pass one of the dataset's selections with --select"),
                DataError::UnnamedLayout { .. } => return Some("name the layout with --layout NAME or --layout FILE.toml"),
                _ => {}
            }
        }
        if let Some(e) = cause.downcast_ref::<NnError>() {
            match e {
                NnError::RunExists(_) => return Some("use --resume to continue it, or another --out"),
                NnError::NoTrainingSplit { .. } => {
                    return Some("evaluate it with a run trained elsewhere: eval --run RUN --data DIR --split test, or predict --run RUN --data DIR")
                }
                NnError::NoCuda => return Some("--device cuda needs a libtorch that sees a GPU; use --device cpu or auto"),
                NnError::NotExported(_) => return Some("write it on the training machine first: skelfuse export --run RUN --format onnx"),
                NnError::StaleExport { .. } => return Some("export it again: skelfuse export --run RUN --format onnx"),
                NnError::OnnxOnCuda => return Some("pass --device cpu (or auto) with --model-runtime ort or tract"),
                _ => {}
            }
        }
        if let Some(skelfuse_nn::stream::StreamError::ZeroWindow) = cause.downcast_ref() {
            return Some("pass --window and --stride of at least 1");
        }
        if let Some(e) = cause.downcast_ref::<HandsError>() {
            match e {
                HandsError::NoOrtLibrary => return Some("--runtime ort loads ONNX Runtime at run time: set ORT_DYLIB_PATH, or use --runtime tract"),
                HandsError::OrtNotBuilt => return Some("this build leaves out ONNX Runtime (built with --no-default-features): rebuild with the default features or `--features ort` for --runtime ort, or use --runtime tract"),
                HandsError::TractNotBuilt => return Some("this build leaves out tract (an optional feature): rebuild with `--features tract` for --runtime tract, or use --runtime ort"),
                HandsError::MissingModels { .. } => return Some("--models DIR names another folder of the converted models"),
                _ => {}
            }
        }
    }
    None
}
