//! `skelfuse export`: a dataset in another toolkit's format (PYSKL / MMAction2 pickle), or a
//! run's model as ONNX.

use crate::cli::named;
#[cfg(feature = "torch")]
use anyhow::Context;
use anyhow::{bail, Result};
use clap::Args;
use clap::ValueEnum;
#[cfg(feature = "torch")]
use serde_json::json;
use skelfuse_data::Selection;
#[cfg(feature = "torch")]
use std::path::Path;
use std::path::PathBuf;

/// Formats `export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportFormatArg {
    /// PYSKL / MMAction2 annotation pickle of a dataset (--data; keypoint 1 x T x V x C float32,
    /// keypoint_score).
    Pyskl,
    /// A run's model as ONNX (--run; opset 17, a dynamic batch axis, inputs named as the
    /// fusion's images, outputs `logits` and `probabilities`, what a user needs to feed it in the
    /// file's metadata).
    Onnx,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Output format.
    #[arg(long, value_enum, default_value_t = ExportFormatArg::Pyskl)]
    pub format: ExportFormatArg,
    /// Dataset directory (pyskl).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Run directory (onnx).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Output file: pyskl, the pickle (the class names go to OUT.classes.txt beside it); onnx,
    /// default RUN/model.onnx.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Which body view to write (pyskl; default: 3D where stored).
    #[arg(long, value_parser = named::<Selection>(&["body3d", "body2d"]))]
    pub select: Option<Selection>,
    /// The Python with torch, torchvision, timm and onnx that writes the ONNX graph (onnx;
    /// default $SKELFUSE_PYTHON, else the python of the torch venv this skelfuse was built with).
    #[arg(long)]
    pub python: Option<PathBuf>,
}

pub fn run(a: ExportArgs) -> Result<()> {
    match a.format {
        ExportFormatArg::Pyskl => pyskl(&a),
        ExportFormatArg::Onnx => onnx(&a),
    }
}

fn pyskl(a: &ExportArgs) -> Result<()> {
    let (Some(data), Some(out)) = (a.data.as_ref(), a.out.as_ref()) else {
        bail!("export --format pyskl needs --data DIR (the dataset) and --out FILE.pkl");
    };
    let ds = super::open(data)?;
    let sel = ds.resolve_selection(a.select, false)?;
    let n = skelfuse_data::import::pyskl::export(&ds, sel, out)?;
    let mut classes = out.as_os_str().to_owned();
    classes.push(".classes.txt");
    let classes = PathBuf::from(classes);
    super::write_atomic(&classes, (ds.manifest.classes.join("\n") + "\n").as_bytes())?;
    println!("wrote {n} clips ({sel}) to {} and the class names to {}", out.display(), classes.display());
    Ok(())
}

#[cfg(feature = "torch")]
/// The writer of the ONNX graph (run in the torch venv's Python).
const EXPORT_SCRIPT: &str = include_str!("export_onnx.py");

#[cfg(feature = "torch")]
/// Largest difference between the ONNX graph on ONNX Runtime and libtorch allowed on export,
/// for logits of magnitude up to 1; larger logits (an AAGCN's attention amplifies its
/// activations) are allowed the same relative difference.
pub const EXPORT_TOLERANCE: f32 = 1e-4;

#[cfg(feature = "torch")]
/// The python of the venv whose torch/lib this skelfuse was built against.
fn default_python() -> PathBuf {
    if let Some(p) = std::env::var_os("SKELFUSE_PYTHON") {
        return PathBuf::from(p);
    }
    // VENV/lib/pythonX.Y/site-packages/torch/lib
    let lib = Path::new(env!("SKELFUSE_TORCH_LIB"));
    lib.ancestors().nth(5).map(|v| v.join("bin/python")).filter(|p| p.exists()).unwrap_or_else(|| PathBuf::from("python3"))
}

#[cfg(feature = "torch")]
/// A temporary folder of this process, removed when dropped.
struct Scratch(PathBuf);

#[cfg(feature = "torch")]
impl Scratch {
    fn new() -> Result<Self> {
        let p = std::env::temp_dir().join(format!("skelfuse-export-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).with_context(|| format!("creating {}", p.display()))?;
        Ok(Self(p))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

#[cfg(feature = "torch")]
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(feature = "torch")]
fn onnx(a: &ExportArgs) -> Result<()> {
    let Some(run) = a.run.as_ref() else { bail!("export --format onnx needs --run RUN (the run whose model to write)") };
    let rd = skelfuse_nn::run::dir::RunDir::new(run);
    refuse_unfinished(&rd, run)?;
    let (cfg, enc, model) = skelfuse_nn::infer::load::load_run(run, tch::Device::Cpu).with_context(|| format!("loading the run {}", run.display()))?;
    // A graph model is exported on the run's graph, in its mode.
    let graph = match cfg.model.arch.graph() {
        Some(g) => {
            let graph = skelfuse_nn::models::model::graph_of_encoder(&enc)?;
            Some(json!({"num_node": graph.num_node, "inward": graph.inward, "center": graph.center, "mode": g.default_mode().name()}))
        }
        None => None,
    };
    let out = a.out.clone().unwrap_or_else(|| run.join("model.onnx"));
    let images = skelfuse_nn::run::encoder::tensors(&enc.example_window().context("encoding an example window of the run's views")?);
    let names: Vec<&str> = enc.encode.fusion.image_names().to_vec();
    let shapes: Vec<Vec<i64>> = images.iter().map(|t| t.size()).collect();
    let padded = match cfg.model.arch {
        skelfuse_nn::models::model::Arch::Swinv2T => {
            let sc = skelfuse_nn::models::swin::SwinConfig::tiny(enc.channels, enc.classes.len() as i64, images.len());
            Some([sc.padded_len(shapes[0][1]), sc.padded_len(shapes[0][2])])
        }
        _ => None,
    };
    let range = [0.0, enc.encode.range.max()];
    let inputs: Vec<serde_json::Value> = names.iter().zip(&shapes).map(|(n, s)| json!({"name": n, "shape": s})).collect();
    let weights = rd.best();
    let metadata = json!({
        "skelfuse.format": "1",
        "skelfuse.arch": cfg.model.arch.name(),
        "skelfuse.fusion": enc.encode.fusion.to_string(),
        "skelfuse.classes": serde_json::to_string(&enc.classes)?,
        "skelfuse.inputs": serde_json::to_string(&inputs)?,
        "skelfuse.value_range": serde_json::to_string(&range)?,
        "skelfuse.encoder": serde_json::to_string(&enc)?,
        "skelfuse.weights_sha256": skelfuse_nn::run::dir::sha256_file(&weights)?,
        "skelfuse.run": run.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
    });
    let dir = Scratch::new()?;
    let partial = dir.path().join("model.onnx");
    let spec = json!({
        "arch": cfg.model.arch.name(), "weights": weights, "classes": enc.classes, "channels": enc.channels,
        "inputs": inputs, "padded": padded, "out": partial, "metadata": metadata,
        "graph": graph,
    });
    let (spec_path, script) = (dir.path().join("spec.json"), dir.path().join("export_onnx.py"));
    std::fs::write(&spec_path, serde_json::to_vec(&spec)?)?;
    std::fs::write(&script, EXPORT_SCRIPT)?;
    let python = a.python.clone().unwrap_or_else(default_python);
    let o =
        std::process::Command::new(&python).arg(&script).arg(&spec_path).output().with_context(|| {
            format!("running {} (the Python with torch that writes the graph; --python or $SKELFUSE_PYTHON names another)", python.display())
        })?;
    if !o.status.success() {
        bail!("{} could not write the ONNX graph of {}: {}", python.display(), run.display(), String::from_utf8_lossy(&o.stderr).trim());
    }
    let (diff, scale) = check_on_ort(run, &model, &images, range[1], &partial)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    // Moved into place whole (a copy where the temporary folder is on another file system).
    let bytes = std::fs::read(&partial)?;
    super::write_atomic(&out, &bytes)?;
    println!(
        "wrote {} ({}, {} input{} {}, {:.1} MB); ONNX Runtime against libtorch on 2 windows: logits within {diff:.1e} (largest {scale:.1e})",
        out.display(),
        cfg.model.arch.name(),
        names.len(),
        if names.len() == 1 { "" } else { "s" },
        shapes.iter().map(|s| format!("{}x{}x{}", s[0], s[1], s[2])).collect::<Vec<_>>().join(", "),
        bytes.len() as f64 / 1e6
    );
    Ok(())
}

/// A finished run that did not diverge, or why not.
#[cfg(feature = "torch")]
fn refuse_unfinished(rd: &skelfuse_nn::run::dir::RunDir, run: &Path) -> Result<()> {
    match rd.read_results()? {
        None => bail!("{}: the run has not finished (no results.json); export a finished run", run.display()),
        Some(r) if r.status == skelfuse_nn::run::dir::RunStatus::Diverged => bail!(
            "{}: the run diverged ({}); its weights are not a model to deploy: train it again (a lower max_lr) and export that",
            run.display(),
            r.message.as_deref().unwrap_or("results.json")
        ),
        Some(_) => Ok(()),
    }
}

/// The graph written to `partial` on ONNX Runtime against the run's model on libtorch, on the
/// example window `images` and on random input up to `max`: the largest difference of their
/// logits and the largest logit, or why the graph is not kept.
#[cfg(feature = "torch")]
fn check_on_ort(run: &Path, model: &skelfuse_nn::models::model::Model, images: &[tch::Tensor], max: f32, partial: &Path) -> Result<(f32, f32)> {
    let batch: Vec<tch::Tensor> = images.iter().map(|t| tch::Tensor::cat(&[t.unsqueeze(0), tch::Tensor::rand_like(&t.unsqueeze(0)) * max as f64], 0)).collect();
    let torch_logits = tch::no_grad(|| model.forward_t(&batch, false))?;
    let torch_logits: Vec<f32> = Vec::<f32>::try_from(torch_logits.contiguous().view([-1]))?;
    let net_inputs: Vec<(Vec<usize>, Vec<f32>)> =
        batch.iter().map(|t| Ok((t.size().iter().map(|&d| d as usize).collect(), Vec::<f32>::try_from(t.contiguous().view([-1]))?))).collect::<Result<_>>()?;
    let net = skelfuse_hands::runtime::Network::load(partial, skelfuse_hands::runtime::Runtime::Ort, &[], None)?;
    let outs = net.run(&net_inputs)?;
    let ort_logits = &outs.first().context("the ONNX graph has no output")?.1;
    if torch_logits.iter().any(|v| !v.is_finite()) {
        bail!("the run {}'s model gives non-finite logits on an example window; nothing written", run.display());
    }
    if ort_logits.len() != torch_logits.len() || ort_logits.iter().any(|v| !v.is_finite()) {
        bail!("the ONNX graph of {} gives {} logits, not {} finite ones; nothing written", run.display(), ort_logits.len(), torch_logits.len());
    }
    let diff = ort_logits.iter().zip(&torch_logits).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    let scale = torch_logits.iter().fold(1f32, |m, v| m.max(v.abs()));
    if diff > EXPORT_TOLERANCE * scale {
        bail!(
            "the ONNX graph of {} differs from the run's model by {diff} (more than {EXPORT_TOLERANCE} of the largest logit, {scale}); nothing written",
            run.display()
        );
    }
    Ok((diff, scale))
}

#[cfg(not(feature = "torch"))]
fn onnx(a: &ExportArgs) -> Result<()> {
    let run = a.run.as_ref().map_or_else(|| "RUN".into(), |r| r.display().to_string());
    bail!(
        "export --format onnx writes the graph from the run's checkpoint with libtorch, which this build (the deploy build) leaves out: \
         export on the training machine (skelfuse export --run {run} --format onnx) and copy the run folder with its model.onnx"
    )
}
