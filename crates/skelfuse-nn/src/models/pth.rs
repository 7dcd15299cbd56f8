//! Reading the `.pth` files that Python's `torch.save` writes (PyTorch 1.6 and later): a zip
//! archive `<name>/data.pkl` (the pickle of the object, storages as persistent ids),
//! `<name>/data/<key>` (each storage's raw bytes, little-endian), `<name>/byteorder`.
//!
//! The object must be a state dict (name -> tensor), or a dict holding one under `state_dict`
//! or `model` (training checkpoints). Tensors are copied out of their storages (any stride and
//! offset) as contiguous tensors. The pre-1.6 format (a bare pickle stream) is refused with what
//! to do about it.

use crate::error::{NnError, Result};
use skelfuse_data::import::pickle::{self, TorchTensor, Value};
use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::Path;
use tch::{Kind, Tensor};

/// Whether `bytes` begin like a zip archive (what `torch.save` writes since PyTorch 1.6).
pub fn is_zip(bytes: &[u8]) -> bool {
    bytes.starts_with(b"PK\x03\x04")
}

/// Whether the file at `path` is a Python `torch.save` file: a zip archive with a `data.pkl`
/// and no `constants.pkl` (which TorchScript and libtorch's C++ archives have), a bare pickle
/// stream (the legacy format) or a zip that cannot be read; [`read`] refuses the last two
/// saying why.
pub fn is_torch_save(path: &Path) -> bool {
    let Ok(mut f) = std::fs::File::open(path) else { return false };
    let mut head = [0u8; 4];
    let n = f.read(&mut head).unwrap_or(0);
    if n >= 2 && head[0] == 0x80 && head[1] <= 5 {
        return true;
    }
    if !is_zip(&head[..n]) {
        return false;
    }
    // A zip that cannot be read (cut short, say) goes to [`read`], which says so.
    let Ok(zip) = zip::ZipArchive::new(f) else { return true };
    let names: Vec<&str> = zip.file_names().collect();
    names.iter().any(|n| *n == "data.pkl" || n.ends_with("/data.pkl")) && !names.iter().any(|n| n.ends_with("constants.pkl"))
}

/// Reads the state dict of a `torch.save` archive.
pub fn read(path: &Path) -> Result<BTreeMap<String, Tensor>> {
    let err = |msg: String| NnError::File { path: path.to_path_buf(), msg };
    let file = std::fs::File::open(path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
    let mut head = [0u8; 4];
    let n = (&file).read(&mut head).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
    if !is_zip(&head[..n]) {
        return Err(err(
            "not a zip archive: a torch.save file of PyTorch before 1.6 (legacy format) is not read; load and save it again in a current PyTorch, or as safetensors"
                .into(),
        ));
    }
    let mut zip = zip::ZipArchive::new(file).map_err(|e| err(format!("cannot read the zip archive: {e}")))?;
    let pkl: Vec<String> = zip.file_names().filter(|n| *n == "data.pkl" || n.ends_with("/data.pkl")).map(str::to_string).collect();
    let [pkl] = pkl.as_slice() else {
        return Err(err(format!("{} data.pkl entries in the archive; a torch.save file has one", pkl.len())));
    };
    let prefix = &pkl[..pkl.len() - "data.pkl".len()];
    let mut entry = |name: &str| -> Result<Vec<u8>> {
        let mut f = zip.by_name(name).map_err(|e| err(format!("archive entry {name}: {e}")))?;
        let mut buf = Vec::with_capacity(f.size() as usize);
        f.read_to_end(&mut buf).map_err(|e| err(format!("archive entry {name}: {e}")))?;
        Ok(buf)
    };
    if let Ok(order) = entry(&format!("{prefix}byteorder")) {
        if order.trim_ascii() != b"little" {
            return Err(err(format!("byte order {:?}; only little-endian archives are read", String::from_utf8_lossy(&order))));
        }
    }
    let root = pickle::load(&entry(pkl)?).map_err(|e| err(format!("{pkl}: {e}")))?;
    let dict = state_dict(&root).ok_or_else(|| err(format!("{pkl} holds a {}, not a state dict (name -> tensor)", root.kind())))?;
    let mut storages: HashMap<String, Tensor> = HashMap::new();
    let mut out = BTreeMap::new();
    for (name, t) in dict {
        if !storages.contains_key(&t.storage) {
            let bytes = entry(&format!("{prefix}data/{}", t.storage))?;
            let s = storage(&bytes, &t).map_err(|m| err(format!("tensor {name}: {m}")))?;
            storages.insert(t.storage.clone(), s);
        }
        let s = &storages[&t.storage];
        let size: Vec<i64> = t.size.iter().map(|&v| v as i64).collect();
        let stride: Vec<i64> = t.stride.iter().map(|&v| v as i64).collect();
        let view = s.f_as_strided(size.as_slice(), stride.as_slice(), t.offset as i64).map_err(|e| err(format!("tensor {name}: {e}")))?;
        out.insert(name, view.contiguous());
    }
    Ok(out)
}

/// The tensors of a state dict, or of the state dict under `state_dict` / `model`.
fn state_dict(v: &Value) -> Option<Vec<(String, TorchTensor)>> {
    let Value::Dict(d) = v else { return None };
    let entries = d.borrow();
    let tensors: Option<Vec<(String, TorchTensor)>> = entries
        .iter()
        .map(|(k, v)| match (k, v) {
            (Value::Str(k), Value::Tensor(t)) => Some((k.clone(), t.clone())),
            _ => None,
        })
        .collect();
    match tensors {
        Some(t) if !t.is_empty() => Some(t),
        _ => ["state_dict", "model"].iter().find_map(|k| v.get(k).and_then(|inner| state_dict(&inner))),
    }
}

/// One storage's bytes as a 1-D tensor of its element type.
fn storage(bytes: &[u8], t: &TorchTensor) -> Result<Tensor, String> {
    let kind = match t.dtype.as_str() {
        "<f4" => Kind::Float,
        "<f8" => Kind::Double,
        "<f2" => Kind::Half,
        "bf16" => Kind::BFloat16,
        "<i8" => Kind::Int64,
        "<i4" => Kind::Int,
        "<i2" => Kind::Int16,
        "|i1" => Kind::Int8,
        "|u1" => Kind::Uint8,
        "|b1" => Kind::Bool,
        other => return Err(format!("storage type {other} is not read")),
    };
    let want = t.storage_numel * kind.elt_size_in_bytes();
    if bytes.len() != want {
        return Err(format!("storage data/{} has {} bytes; {} elements of {:?} need {want}", t.storage, bytes.len(), t.storage_numel, kind));
    }
    Tensor::f_from_data_size(bytes, &[t.storage_numel as i64], kind).map_err(|e| e.to_string())
}
