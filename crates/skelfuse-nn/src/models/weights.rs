//! Importing torchvision / timm state dicts: safetensors, `torch.save` `.pth` files
//! ([`crate::models::pth`]) and libtorch archives; by name through [`crate::models::hub`].
//!
//! Every key of the file must be used by the model and every model parameter must come from
//! the file, except:
//! - buffers the model recomputes (`*.num_batches_tracked`, Swin's `relative_position_index`
//!   and `relative_coords_table`), which are ignored;
//! - the classifier head (`fc.*`, `head.fc.*`, MMAction2's `cls_head.*`) when its class count differs: the model keeps
//!   its fresh initialization (re-initialized for the dataset's classes);
//! - the first convolution when the model takes fewer input channels than the checkpoint's 3:
//!   the kernels of the first C input channels are kept and scaled by 3 / C, so a uniform input
//!   gives the same response as before.
//!
//! Anything else that is missing, left over or of another shape is an error that lists it.

use crate::error::{NnError, Result};
use std::collections::BTreeMap;
use std::path::Path;
use tch::nn::VarStore;
use tch::Tensor;

/// What a load did besides copying tensors one to one.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadReport {
    pub copied: usize,
    pub ignored: Vec<String>,
    pub reinitialized: Vec<String>,
    pub adapted: Vec<String>,
}

fn is_recomputed(key: &str) -> bool {
    key.ends_with("num_batches_tracked") || key.ends_with("relative_position_index") || key.ends_with("relative_coords_table") || key.ends_with("attn_mask")
}

fn is_head(key: &str) -> bool {
    key.starts_with("fc.") || key.starts_with("head.fc.") || key.starts_with("head.") || key.starts_with("cls_head.")
}

/// Reads a state dict into name -> tensor: safetensors, a Python `torch.save` file (`.pth`,
/// `.pt`, `.bin`: [`crate::models::pth`]), or an archive that libtorch's readers take (tensors saved
/// from C++ / tch, TorchScript).
pub fn read(path: &Path) -> Result<BTreeMap<String, Tensor>> {
    let list = if path.extension().is_some_and(|e| e == "safetensors") {
        Tensor::read_safetensors(path).map_err(|e| NnError::File { path: path.to_path_buf(), msg: format!("cannot read safetensors: {e}") })?
    } else if crate::models::pth::is_torch_save(path) {
        return crate::models::pth::read(path);
    } else {
        Tensor::loadz_multi(path).or_else(|_| Tensor::load_multi(path)).map_err(|e| {
            // libtorch's message carries a C++ backtrace; its first line says what failed.
            let first = e.to_string().lines().next().unwrap_or_default().to_string();
            NnError::File { path: path.to_path_buf(), msg: format!("neither safetensors, a torch.save file nor an archive libtorch reads ({first})") }
        })?
    };
    Ok(list.into_iter().collect())
}

/// How one checkpoint tensor becomes a model parameter of another shape, if it can.
pub type Adapter<'a> = &'a dyn Fn(&str, &Tensor, &[i64]) -> Option<Tensor>;

/// The first-convolution rule of the module docs: keep the first C input channels, scale 3 / C.
pub fn adapt_in_channels(src: &Tensor, want: &[i64]) -> Option<Tensor> {
    let have = src.size();
    if have.len() != 4 || want.len() != 4 || have[0] != want[0] || have[2..] != want[2..] || want[1] >= have[1] {
        return None;
    }
    Some(src.narrow(1, 0, want[1]) * (have[1] as f64 / want[1] as f64))
}

/// Copies `weights` into `vs` by name, with the rules of the module docs and `adapter` for
/// model-specific reshaping (e.g. a split patch embedding).
pub fn load_into(
    vs: &VarStore,
    path: &Path,
    weights: BTreeMap<String, Tensor>,
    first_conv: &dyn Fn(&str) -> bool,
    adapter: Option<Adapter<'_>>,
) -> Result<LoadReport> {
    let vars = vs.variables();
    let mut report = LoadReport::default();
    let mut missing: Vec<String> = Vec::new();
    for (name, var) in &vars {
        let Some(src) = weights.get(name) else {
            missing.push(name.clone());
            continue;
        };
        let want = var.size();
        let src = if src.size() == want {
            src.shallow_clone()
        } else if let Some(t) = adapter.and_then(|f| f(name, src, &want)) {
            report.adapted.push(name.clone());
            t
        } else if first_conv(name) {
            match adapt_in_channels(src, &want) {
                Some(t) => {
                    report.adapted.push(name.clone());
                    t
                }
                None => return Err(NnError::Shape { path: path.to_path_buf(), key: name.clone(), expected: want, got: src.size() }),
            }
        } else if is_head(name) {
            report.reinitialized.push(name.clone());
            continue;
        } else {
            return Err(NnError::Shape { path: path.to_path_buf(), key: name.clone(), expected: want, got: src.size() });
        };
        let mut dst = var.shallow_clone();
        tch::no_grad(|| dst.copy_(&src.to_kind(dst.kind()).to_device(dst.device())));
        report.copied += 1;
    }
    let mut unexpected = Vec::new();
    for k in weights.keys() {
        if vars.contains_key(k) {
            continue;
        }
        if is_recomputed(k) {
            report.ignored.push(k.clone());
        } else {
            unexpected.push(k.clone());
        }
    }
    if !missing.is_empty() || !unexpected.is_empty() {
        missing.sort();
        let list = |title: &str, v: &[String]| if v.is_empty() { String::new() } else { format!("\n  {title} ({}): {}", v.len(), v.join(", ")) };
        return Err(NnError::Keys { path: path.to_path_buf(), missing: list("missing", &missing), unexpected: list("unexpected", &unexpected) });
    }
    report.reinitialized.sort();
    report.adapted.sort();
    Ok(report)
}
