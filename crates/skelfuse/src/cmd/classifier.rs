//! A run's model for inference on one of three runtimes: libtorch (the run's checkpoint), or
//! the run exported as ONNX (`RUN/model.onnx`, `skelfuse export --format onnx`) on ONNX Runtime
//! or tract. `--runtime` picks it; the windows, probabilities and labels are the same whichever
//! runs them (within 1e-4, `tests/recognize.rs`).

use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use skelfuse_hands::runtime::{Network, Runtime};
use skelfuse_nn::encoder::EncoderState;
use skelfuse_nn::model::Model;
use std::path::Path;

/// `--runtime`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RuntimeArg {
    /// libtorch (this build has it).
    Auto,
    /// libtorch, the run's best checkpoint.
    Torch,
    /// ONNX Runtime, the run's model.onnx.
    Ort,
    /// tract (pure Rust), the run's model.onnx.
    Tract,
}

/// The model that gives a window's class probabilities.
pub enum Classifier {
    Torch(Box<Model>),
    Onnx(Network),
}

impl Classifier {
    /// The run's encoder and model on `runtime`. ONNX Runtime gets `threads` threads (None: its
    /// default); tract plans for one window at a time.
    pub fn load(run: &Path, runtime: RuntimeArg, threads: Option<usize>) -> Result<(EncoderState, Self)> {
        let rt = match runtime {
            RuntimeArg::Auto | RuntimeArg::Torch => {
                let (_, enc, model) = skelfuse_nn::train::load_run(run, tch::Device::Cpu)?;
                return Ok((enc, Classifier::Torch(Box::new(model))));
            }
            RuntimeArg::Ort => Runtime::Ort,
            RuntimeArg::Tract => Runtime::Tract,
        };
        let rd = skelfuse_nn::run_dir::RunDir::new(run);
        let enc = rd.read_encoder()?;
        let path = run.join("model.onnx");
        if !path.exists() {
            bail!("{}: no such file; write it first: skelfuse export --run {} --format onnx", path.display(), run.display());
        }
        // tract plans for fixed shapes: one window, as the ONNX file's metadata gives them.
        let shapes = match rt {
            #[cfg(feature = "tract")]
            Runtime::Tract => input_shapes(&path, &Network::tract_metadata(&path)?)?,
            _ => Vec::new(),
        };
        let net = Network::load(&path, rt, &shapes, threads).with_context(|| match rt {
            Runtime::Ort => format!(
                "loading {} on ONNX Runtime (its library: $ORT_DYLIB_PATH, the libonnxruntime.so of the PyPI onnxruntime wheel, \
                 onnxruntime/capi/; or --model-runtime tract, which needs none)",
                path.display()
            ),
            Runtime::Tract => format!("loading {} on tract", path.display()),
        })?;
        check_belongs(&path, &net.metadata, run, &enc)?;
        Ok((enc, Classifier::Onnx(net)))
    }

    /// The class probabilities for one sample's images `[C, H, W]`.
    pub fn probabilities(&self, images: Vec<tch::Tensor>) -> Result<Vec<f32>> {
        match self {
            Classifier::Torch(model) => {
                let batch: Vec<tch::Tensor> = images.into_iter().map(|t| t.unsqueeze(0)).collect();
                let probs = tch::no_grad(|| model.forward_t(&batch, false))?.softmax(-1, tch::Kind::Float).squeeze_dim(0);
                Ok(Vec::<f32>::try_from(probs)?)
            }
            Classifier::Onnx(net) => {
                let inputs: Vec<(Vec<usize>, Vec<f32>)> = images
                    .iter()
                    .map(|t| {
                        let mut shape = vec![1usize];
                        shape.extend(t.size().iter().map(|&d| d as usize));
                        Ok((shape, Vec::<f32>::try_from(t.contiguous().view([-1]))?))
                    })
                    .collect::<Result<_>>()?;
                let out = net.run(&inputs)?;
                // Outputs: logits, probabilities.
                let probs = out.into_iter().nth(1).context("the ONNX model has no probabilities output")?;
                Ok(probs.1)
            }
        }
    }
}

/// Each input's `[1, C, H, W]`, from the file's `skelfuse.inputs` metadata.
fn input_shapes(path: &Path, meta: &std::collections::BTreeMap<String, String>) -> Result<Vec<Vec<usize>>> {
    let inputs = meta.get("skelfuse.inputs").with_context(|| format!("{}: no skelfuse.inputs metadata (not written by skelfuse export)", path.display()))?;
    let v: Vec<serde_json::Value> = serde_json::from_str(inputs).with_context(|| format!("{}: skelfuse.inputs", path.display()))?;
    v.iter()
        .map(|i| {
            let s: Vec<usize> = serde_json::from_value(i["shape"].clone()).with_context(|| format!("{}: skelfuse.inputs shape", path.display()))?;
            Ok(std::iter::once(1).chain(s).collect())
        })
        .collect()
}

/// Refuses a model.onnx written from other weights or another encoder than the run's (another
/// run's file, or this run's before it was trained on).
fn check_belongs(path: &Path, meta: &std::collections::BTreeMap<String, String>, run: &Path, enc: &EncoderState) -> Result<()> {
    let again = format!("export it again: skelfuse export --run {} --format onnx", run.display());
    let (Some(sha), Some(encoder)) = (meta.get("skelfuse.weights_sha256"), meta.get("skelfuse.encoder")) else {
        bail!("{}: no skelfuse metadata (not written by skelfuse export); {again}", path.display());
    };
    let best = skelfuse_nn::run_dir::RunDir::new(run).best();
    if *sha != super::export::sha256_file(&best)? {
        bail!("{}: written from other weights than {} (another run's, or an older checkpoint of this one); {again}", path.display(), best.display());
    }
    let theirs: EncoderState = serde_json::from_str(encoder).with_context(|| format!("{}: skelfuse.encoder", path.display()))?;
    if theirs != *enc {
        bail!("{}: its encoder (selection, encoding, statistics, classes) is not the run's normalization.json; {again}", path.display());
    }
    Ok(())
}
