//! `--model-runtime`: what runs a run's model in `recognize`, `stream`, `predict`, `eval` and
//! `segment` (the model itself is [`skelfuse_nn::infer::classifier::Classifier`]).

use anyhow::Result;
use clap::{Args, ValueEnum};
pub use skelfuse_nn::infer::classifier::Classifier;
use skelfuse_nn::infer::classifier::ModelRuntime;
use skelfuse_nn::run::config::DeviceChoice;
use skelfuse_nn::run::encoder::EncoderState;
use std::path::Path;

/// `--model-runtime`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RuntimeArg {
    /// libtorch where this build has it; else ONNX Runtime where its library loads; else tract.
    Auto,
    /// libtorch, the run's best checkpoint.
    Torch,
    /// ONNX Runtime, the run's model.onnx.
    Ort,
    /// tract (pure Rust), the run's model.onnx.
    Tract,
}

/// The `--model-runtime` flag.
#[derive(Debug, Clone, Args)]
pub struct ModelRuntimeArgs {
    /// What runs the run's model: torch (its checkpoint on libtorch), ort or tract (its
    /// model.onnx, written by `skelfuse export --format onnx`); auto: libtorch where this build
    /// has it, else ort where its library loads, else tract. (`--runtime` is the pose and hand
    /// models'.)
    #[arg(long, value_enum, default_value_t = RuntimeArg::Auto)]
    pub model_runtime: RuntimeArg,
}

impl From<RuntimeArg> for ModelRuntime {
    fn from(r: RuntimeArg) -> Self {
        match r {
            RuntimeArg::Auto => ModelRuntime::Auto,
            RuntimeArg::Torch => ModelRuntime::Torch,
            RuntimeArg::Ort => ModelRuntime::Ort,
            RuntimeArg::Tract => ModelRuntime::Tract,
        }
    }
}

/// The run's encoder and model on `runtime` (libtorch on `device`; ONNX Runtime on `threads`
/// threads, None: its default).
pub fn load(run: &Path, runtime: RuntimeArg, device: DeviceChoice, threads: Option<usize>) -> Result<(EncoderState, Classifier)> {
    Classifier::load(run, runtime.into(), device, threads).map_err(|e| {
        let ort_failed = runtime == RuntimeArg::Ort && matches!(e, skelfuse_nn::NnError::Runtime { .. });
        let e = anyhow::Error::new(e);
        if ort_failed {
            let tract = if cfg!(feature = "tract") { "; --model-runtime tract needs no library" } else { "" };
            e.context(format!("--model-runtime ort: the run's model.onnx did not load on ONNX Runtime{tract}"))
        } else {
            e
        }
    })
}
