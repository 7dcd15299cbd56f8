//! Parity with PyTorch: seeded torchvision models made by `tests/fixtures/make_reference.py`
//! (run here, at test time, with the Python that SKELFUSE_PYTHON names; skipped where unset),
//! loaded by name into skelfuse's models; eval-mode logits must match within 1e-4.

use skelfuse_nn::compute::{self, MemoryFormat, Precision};
use skelfuse_nn::models::model::{classes_in, Arch, Model};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use tch::{Device, Tensor};

fn references() -> Option<&'static Path> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/make_reference.py");
        skelfuse_core::testing::run_reference_script(&script, &Path::new(env!("CARGO_TARGET_TMPDIR")).join("parity"))
    })
    .as_deref()
}

fn check(case: &str, arch: Arch) {
    check_with(case, arch, "safetensors")
}

fn check_with(case: &str, arch: Arch, ext: &str) {
    check_compute(case, arch, ext, Precision::Fp32, MemoryFormat::Contiguous, "logits", 1e-4);
}

/// `case`'s reference `key` against skelfuse's logits computed with `precision` and `format`,
/// within `tol`; returns the skelfuse logits (None where the references are absent).
fn check_compute(case: &str, arch: Arch, ext: &str, precision: Precision, format: MemoryFormat, key: &str, tol: f64) -> Option<Tensor> {
    // Same reference numbers whatever file format the weights come in.
    let dir = references()?;
    let weights = dir.join(format!("{case}.weights.{ext}"));
    let io: std::collections::BTreeMap<String, Tensor> = Tensor::read_safetensors(dir.join(format!("{case}.io.safetensors"))).unwrap().into_iter().collect();
    let want = &io[key];
    let inputs: Vec<Tensor> = match io.get("input") {
        Some(x) => vec![x.shallow_clone()],
        None => (0..).map_while(|i| io.get(&format!("input.{i}")).map(|t| t.shallow_clone())).collect(),
    };
    let classes = classes_in(&weights, arch).unwrap();
    let mut model = Model::new(arch, inputs[0].size()[1], classes, inputs.len(), Device::Cpu).unwrap();
    let report = model.load(&weights).unwrap();
    assert!(report.reinitialized.is_empty(), "{case}: {report:?}");
    model.set_compute(precision, format).unwrap();
    let got = tch::no_grad(|| model.forward_t(&inputs, false).unwrap());
    assert_eq!(got.size(), want.size(), "{case}");
    assert_eq!(got.kind(), tch::Kind::Float, "{case}: logits are float32 in every precision");
    let diff = (&got - want).abs().max().double_value(&[]);
    eprintln!("{case} ({precision}, {format}): max abs diff {diff:e} against {key} (logits {:?})", want.size());
    assert!(diff <= tol, "{case} ({precision}, {format}): max abs diff {diff} against {key}");
    Some(got)
}

/// bf16 autocast against `torch.autocast("cpu", dtype=torch.bfloat16)` on the same weights and
/// input; on a CPU without native bfloat16 the setting must be refused instead.
fn check_bf16(case: &str, arch: Arch) {
    if !compute::bf16_native(Device::Cpu) {
        let mut model = Model::new(arch, 3, 7, 1, Device::Cpu).unwrap();
        let err = model.set_compute(Precision::Bf16, MemoryFormat::Contiguous).unwrap_err().to_string();
        assert!(err.contains("bf16") && err.contains("fp32"), "{err}");
        return;
    }
    let Some(got) = check_compute(case, arch, "safetensors", Precision::Bf16, MemoryFormat::Contiguous, "logits_bf16", 1e-3) else { return };
    // The bf16 pass really ran in bfloat16: it is off the float32 logits by more than float32
    // rounding.
    let dir = references().unwrap();
    let io: std::collections::BTreeMap<String, Tensor> = Tensor::read_safetensors(dir.join(format!("{case}.io.safetensors"))).unwrap().into_iter().collect();
    let off = (&got - &io["logits"]).abs().max().double_value(&[]);
    assert!(off > 1e-4, "{case}: bf16 logits within {off} of float32: autocast did not run");
}

#[test]
fn resnet18_in_bf16_matches_torch_autocast() {
    check_bf16("resnet18_64", Arch::Resnet18);
}

#[test]
fn swinv2_in_bf16_matches_torch_autocast() {
    check_bf16("swinv2_64", Arch::Swinv2T);
}

#[test]
fn channels_last_gives_the_float32_logits() {
    check_compute("resnet18_64", Arch::Resnet18, "safetensors", Precision::Fp32, MemoryFormat::ChannelsLast, "logits", 1e-4);
    check_compute("resnet50_224", Arch::Resnet50, "safetensors", Precision::Fp32, MemoryFormat::ChannelsLast, "logits", 1e-4);
    check_compute("swinv2_64", Arch::Swinv2T, "safetensors", Precision::Fp32, MemoryFormat::ChannelsLast, "logits", 1e-4);
}

#[test]
fn pinned_memory_needs_cuda_and_says_so() {
    // Page-locked memory comes from the CUDA driver: without a GPU the shim must return an error
    // (not abort); with one, a float32 host tensor of the size asked for.
    match compute::empty_pinned(&[2, 3, 4, 5]) {
        Ok(t) => {
            assert!(tch::Cuda::is_available());
            assert_eq!(t.size(), [2, 3, 4, 5]);
            assert!(t.is_pinned(Device::Cuda(0)));
        }
        Err(e) => {
            assert!(!tch::Cuda::is_available(), "{e}");
            let msg = e.to_string();
            assert!(msg.contains("pinned host memory: ") && msg.lines().count() == 1, "{msg}");
        }
    }
}

#[test]
fn resnet18_matches_torchvision() {
    check("resnet18_64", Arch::Resnet18);
}

#[test]
fn a_torch_save_pth_file_loads_too() {
    check_with("resnet18_64", Arch::Resnet18, "pth");
}

#[test]
fn torch_save_views_of_shared_storages_are_read_as_torch_wrote_them() {
    let Some(dir) = references() else { return };
    let got = skelfuse_nn::models::weights::read(&dir.join("views.pth")).unwrap();
    let want = skelfuse_nn::models::weights::read(&dir.join("views.safetensors")).unwrap();
    assert_eq!(got.keys().collect::<Vec<_>>(), want.keys().collect::<Vec<_>>());
    for (k, w) in &want {
        let g = &got[k];
        assert_eq!((g.size(), g.kind()), (w.size(), w.kind()), "{k}");
        assert!(g.equal(w), "{k}: {g} vs {w}");
    }
}

#[test]
fn broken_and_legacy_torch_save_files_are_refused_naming_the_file() {
    let Some(dir) = references() else { return };
    let mut model = Model::new(Arch::Resnet18, 3, 7, 1, Device::Cpu).unwrap();
    let legacy = dir.join("resnet18_64.weights.legacy.pth");
    let err = model.load(&legacy).unwrap_err().to_string();
    assert!(err.contains("resnet18_64.weights.legacy.pth") && err.contains("before 1.6"), "{err}");
    // Cut short: the zip's directory (at its end) is gone.
    let bytes = std::fs::read(dir.join("resnet18_64.weights.pth")).unwrap();
    let cut = dir.join("resnet18_64.cut.pth");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = model.load(&cut).unwrap_err().to_string();
    assert!(err.contains("resnet18_64.cut.pth") && err.lines().count() == 1, "{err}");
}

#[test]
fn a_libtorch_tensor_archive_loads_too() {
    let Some(dir) = references() else { return };
    // Re-save the safetensors checkpoint as a libtorch archive (.ot), as tch and C++ write it.
    let w = Tensor::read_safetensors(dir.join("resnet18_64.weights.safetensors")).unwrap();
    let refs: Vec<(&str, &Tensor)> = w.iter().map(|(k, t)| (k.as_str(), t)).collect();
    Tensor::save_multi(&refs, dir.join("resnet18_64.weights.ot")).unwrap();
    check_with("resnet18_64", Arch::Resnet18, "ot");
}

#[test]
fn resnet18_on_a_stacked_height_input_matches_torchvision() {
    check("resnet18_stacked", Arch::Resnet18);
}

#[test]
fn resnet18_with_two_input_channels_matches_the_adapted_reference() {
    check("resnet18_2ch", Arch::Resnet18);
}

#[test]
fn resnet50_at_paper_size_matches_torchvision() {
    check("resnet50_224", Arch::Resnet50);
}

#[test]
fn weights_that_do_not_fit_are_listed() {
    let Some(dir) = references() else { return };
    let weights = dir.join("resnet18_64.weights.safetensors");
    let mut model = Model::new(Arch::Resnet50, 3, 7, 1, Device::Cpu).unwrap();
    let err = model.load(&weights).unwrap_err().to_string();
    assert!(err.contains("resnet18_64.weights.safetensors") && (err.contains("missing") || err.contains("shape")), "{err}");
    // A different class count re-initializes the head.
    let mut model = Model::new(Arch::Resnet18, 3, 3, 1, Device::Cpu).unwrap();
    let report = model.load(&weights).unwrap();
    assert_eq!(report.reinitialized, ["fc.bias", "fc.weight"]);
}

#[test]
fn swinv2_t_at_paper_size_matches_timm() {
    check("swinv2_256", Arch::Swinv2T);
}

#[test]
fn swinv2_t_on_a_stacked_height_input_matches_the_padded_timm_reference() {
    check("swinv2_stacked", Arch::Swinv2T);
}

#[test]
fn swinv2_t_at_64_matches_timm_built_for_64() {
    check("swinv2_64", Arch::Swinv2T);
}

#[test]
fn swinv2_t_on_a_small_stacked_input_matches_the_padded_timm_reference() {
    check("swinv2_small_stacked", Arch::Swinv2T);
}

#[test]
fn swinv2_t_with_the_multi3_embedding_matches_the_split_reference() {
    check("swinv2_multi3", Arch::Swinv2T);
}

#[test]
fn swinv2_t_with_the_multi2_embedding_matches_the_split_reference() {
    check("swinv2_multi2", Arch::Swinv2T);
}
