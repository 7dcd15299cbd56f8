//! Loading a finished run for inference: its config, encoder and best checkpoint on libtorch.

use crate::compute;
use crate::error::{NnError, Result};
use crate::models::model::Model;
use crate::run::config::TrainConfig;
use crate::run::dir::RunDir;
use crate::run::encoder::EncoderState;
use std::collections::BTreeMap;
use std::path::Path;
use tch::{Device, Tensor};

/// Loads a run's config, encoder and best model (computing in the run's precision and memory
/// format where `device` can).
pub fn load_run(run: &Path, device: Device) -> Result<(TrainConfig, EncoderState, Model)> {
    let rd = RunDir::new(run);
    let cfg = rd.read_config()?;
    let enc = rd.read_encoder()?;
    let best = rd.best();
    if !best.exists() {
        return Err(NnError::File { path: best, msg: "no best checkpoint (the run finished no epoch)".into() });
    }
    let mut model = Model::for_encoder(cfg.model.arch, &enc, device, crate::models::settings::InitRule::Tch)?;
    let t: BTreeMap<String, Tensor> = Tensor::read_safetensors(&best)?.into_iter().collect();
    load_model_tensors(&model, &t, &best)?;
    // The run's precision and memory format where `device` can run them (a bf16 run trained on
    // a GPU still predicts on any CPU, in float32).
    if compute::check(device, cfg.precision, cfg.memory_format).is_ok() {
        model.set_compute(cfg.precision, cfg.memory_format)?;
    }
    Ok((cfg, enc, model))
}

pub(crate) fn load_model_tensors(model: &Model, tensors: &BTreeMap<String, Tensor>, path: &Path) -> Result<()> {
    for (name, var) in model.vs.variables() {
        let src = tensors.get(&name).ok_or_else(|| NnError::File { path: path.to_path_buf(), msg: format!("checkpoint lacks {name}") })?;
        let mut dst = var.shallow_clone();
        tch::no_grad(|| dst.copy_(&src.to_device(dst.device())));
    }
    Ok(())
}
