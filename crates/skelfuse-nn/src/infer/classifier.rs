//! A run's model for inference, on one of three runtimes: libtorch (the run's best checkpoint;
//! builds with the `torch` feature), or the run exported as ONNX (`RUN/model.onnx`, written by
//! `skelfuse export --format onnx`) on ONNX Runtime or tract. The windows' probabilities, and so
//! the labels, are the same whichever runs them (within 1e-4); recognition, streaming,
//! segmentation and evaluation all classify through [`Classifier`]. Also the checks of a dataset
//! against a run (views, classes) that every use of a trained run makes.

use crate::error::{NnError, Result};
use crate::run::config::DeviceChoice;
use crate::run::dir::{sha256_file, RunDir};
use crate::run::encoder::EncoderState;
use crate::run::metrics::Metrics;
use skelfuse_core::encode::EncodedImage;
use skelfuse_data::Dataset;
use skelfuse_hands::runtime::{Network, Runtime};
use skelfuse_hands::HandsError;
use std::collections::BTreeMap;
use std::path::Path;

/// What runs a run's model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelRuntime {
    /// libtorch where the build has it; else ONNX Runtime where its library loads; else tract.
    Auto,
    /// libtorch, the run's best checkpoint.
    Torch,
    /// ONNX Runtime, the run's model.onnx.
    Ort,
    /// tract (pure Rust), the run's model.onnx.
    Tract,
}

/// One model input for a batch: its shape `[n, C, H, W]` and values in row-major order.
pub type ImageBatch = (Vec<usize>, Vec<f32>);

/// The samples' images (each sample one image per model input, all samples alike) as one
/// batch per model input.
pub fn batch<S: AsRef<[EncodedImage]>>(samples: &[S]) -> Vec<ImageBatch> {
    let Some(first) = samples.first() else { return Vec::new() };
    (0..first.as_ref().len())
        .map(|k| {
            let im = &first.as_ref()[k];
            let data: Vec<f32> = samples.iter().flat_map(|s| s.as_ref()[k].data.iter().copied()).collect();
            (vec![samples.len(), im.channels, im.height, im.width], data)
        })
        .collect()
}

/// The model that gives windows their class probabilities.
pub enum Classifier {
    #[cfg(feature = "torch")]
    Torch(Box<crate::models::model::Model>),
    /// An exported run; tract plans for one window, so runs batches a window at a time.
    Onnx { net: Network, runtime: Runtime },
}

impl Classifier {
    /// The run's encoder and model on `runtime`. libtorch computes on `device`; the ONNX
    /// runtimes on the CPU, ONNX Runtime on `threads` threads (None: its default).
    pub fn load(run: &Path, runtime: ModelRuntime, device: DeviceChoice, threads: Option<usize>) -> Result<(EncoderState, Self)> {
        let rt = match runtime {
            #[cfg(feature = "torch")]
            ModelRuntime::Auto | ModelRuntime::Torch => {
                let (_, enc, model) = crate::infer::load::load_run(run, device.resolve()?)?;
                return Ok((enc, Classifier::Torch(Box::new(model))));
            }
            #[cfg(not(feature = "torch"))]
            ModelRuntime::Torch => {
                return Err(NnError::Config(format!(
                "{}: running a run's checkpoint needs libtorch, which this build (the deploy build) leaves out; run its model.onnx on ONNX Runtime or tract",
                run.display()
            )))
            }
            #[cfg(not(feature = "torch"))]
            ModelRuntime::Auto => None,
            ModelRuntime::Ort => Some(Runtime::Ort),
            ModelRuntime::Tract => Some(Runtime::Tract),
        };
        if device == DeviceChoice::Cuda {
            return Err(NnError::OnnxOnCuda);
        }
        let rd = RunDir::new(run);
        let enc = rd.read_encoder()?;
        let path = rd.model_onnx();
        if !path.exists() {
            return Err(NnError::NotExported(path));
        }
        let net = match rt {
            Some(rt) => load_onnx(&path, rt, threads)?,
            // Auto without libtorch: ONNX Runtime where its library loads, else tract.
            None => match load_onnx(&path, Runtime::Ort, threads) {
                Err(NnError::Runtime { source: HandsError::NoOrtLibrary | HandsError::OrtNotBuilt, .. }) if cfg!(feature = "tract") => {
                    load_onnx(&path, Runtime::Tract, threads)?
                }
                other => other?,
            },
        };
        check_belongs(&path, &net.0.metadata, run, &enc)?;
        Ok((enc, Classifier::Onnx { net: net.0, runtime: net.1 }))
    }

    /// What runs the model: "torch", "ort" or "tract".
    pub fn runtime_name(&self) -> &'static str {
        match self {
            #[cfg(feature = "torch")]
            Classifier::Torch(_) => "torch",
            Classifier::Onnx { runtime: Runtime::Ort, .. } => "ort",
            Classifier::Onnx { runtime: Runtime::Tract, .. } => "tract",
        }
    }

    /// The softmax probabilities `[n][classes]` of a batch of `n` samples ([`batch`]).
    pub fn probabilities(&self, inputs: &[ImageBatch]) -> Result<Vec<Vec<f32>>> {
        let Some(n) = inputs.first().map(|(shape, _)| shape[0]) else { return Ok(Vec::new()) };
        match self {
            #[cfg(feature = "torch")]
            Classifier::Torch(model) => {
                use tch::{Kind, Tensor};
                let device = model.vs.device();
                let xs: Vec<Tensor> = inputs
                    .iter()
                    .map(|(shape, data)| {
                        let dims: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
                        crate::compute::to_device(&Tensor::from_slice(data).view(dims.as_slice()), device)
                    })
                    .collect();
                let probs = tch::no_grad(|| model.forward_t(&xs, false))?.softmax(-1, Kind::Float).to_device(tch::Device::Cpu);
                let classes = probs.size()[1] as usize;
                let flat = Vec::<f32>::try_from(probs.contiguous().view([-1]))?;
                Ok(flat.chunks(classes).map(<[f32]>::to_vec).collect())
            }
            Classifier::Onnx { net, runtime } => {
                if *runtime == Runtime::Tract && n > 1 {
                    let mut out = Vec::with_capacity(n);
                    for i in 0..n {
                        let one: Vec<ImageBatch> = inputs
                            .iter()
                            .map(|(shape, data)| {
                                let size = data.len() / n;
                                let mut s = shape.clone();
                                s[0] = 1;
                                (s, data[i * size..(i + 1) * size].to_vec())
                            })
                            .collect();
                        out.extend(self.probabilities(&one)?);
                    }
                    return Ok(out);
                }
                let what = || format!("running {}", net.path().display());
                let outs = net.run(inputs).map_err(|source| NnError::Runtime { what: what(), source })?;
                // Outputs: logits, probabilities.
                let Some((shape, probs)) = outs.into_iter().nth(1) else {
                    return Err(NnError::File { path: net.path().to_path_buf(), msg: "no probabilities output (not written by skelfuse export)".into() });
                };
                let classes = shape.get(1).copied().unwrap_or(0).max(1);
                Ok(probs.chunks(classes).map(<[f32]>::to_vec).collect())
            }
        }
    }

    /// The softmax probabilities of one sample's images.
    pub fn probabilities_of(&self, images: &[EncodedImage]) -> Result<Vec<f32>> {
        Ok(self.probabilities(&batch(&[images]))?.pop().unwrap_or_default())
    }

    /// The metrics on `split` of `ds` ([`eval_clips`]), in batches of [`eval_batch`] for a run
    /// trained in batches of `train_batch`.
    pub fn evaluate_split(&self, ds: &Dataset, enc: &EncoderState, split: &str, train_batch: usize) -> Result<Metrics> {
        let clips = eval_clips(ds, enc, split)?;
        self.evaluate(ds, enc, &clips, eval_batch(ds, enc, &clips, train_batch)?)
    }

    /// The metrics on `clips` of `ds`, encoded by `enc` (on every core) and classified `batch` at
    /// a time.
    pub fn evaluate(&self, ds: &Dataset, enc: &EncoderState, clips: &[usize], batch: usize) -> Result<Metrics> {
        let labels = run_labels(ds, enc, clips)?;
        let Some(&first) = clips.first() else { return Ok(Metrics::compute(&[], &[], enc.classes.len())) };
        let shapes = enc.image_shapes(ds, first)?;
        let sizes: Vec<usize> = shapes.iter().map(|(c, h, w)| c * h * w).collect();
        let coder = enc.clip_encoder();
        let mut pred = Vec::with_capacity(clips.len());
        for part in clips.chunks(batch.max(1)) {
            let mut bufs: Vec<Vec<f32>> = sizes.iter().map(|&s| vec![0.0; s * part.len()]).collect();
            {
                let mut rows: Vec<&mut [f32]> = bufs.iter_mut().map(Vec::as_mut_slice).collect();
                coder.encode_clips_into(ds, part, &mut rows, &sizes, 0, None)?;
            }
            let inputs: Vec<ImageBatch> = shapes.iter().zip(bufs).map(|(&(c, h, w), data)| (vec![part.len(), c, h, w], data)).collect();
            for p in self.probabilities(&inputs)? {
                pred.push((0..p.len()).max_by(|&a, &b| p[a].total_cmp(&p[b]).then(b.cmp(&a))).unwrap_or(0));
            }
        }
        Ok(Metrics::compute(&labels, &pred, enc.classes.len()))
    }
}

/// The `top` most probable of `classes` (at least one) by their probabilities `p`.
pub fn top_of(p: &[f32], classes: &[String], top: usize) -> Vec<(String, f32)> {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by(|&x, &y| p[y].total_cmp(&p[x]));
    order.into_iter().take(top.max(1)).map(|k| (classes[k].clone(), p[k])).collect()
}

/// libtorch's intra-op pool to one thread (where other work keeps the cores busy); nothing in a
/// build without libtorch.
pub fn one_torch_thread() {
    #[cfg(feature = "torch")]
    tch::set_num_threads(1);
}

/// `path` on `rt`, with the message that says where a missing ONNX Runtime comes from.
fn load_onnx(path: &Path, rt: Runtime, threads: Option<usize>) -> Result<(Network, Runtime)> {
    // tract plans for fixed shapes: one window, as the file's metadata gives them.
    let shapes = match rt {
        #[cfg(feature = "tract")]
        Runtime::Tract => {
            let meta = Network::tract_metadata(path).map_err(|source| NnError::Runtime { what: format!("reading {}", path.display()), source })?;
            input_shapes(path, &meta)?
        }
        _ => Vec::new(),
    };
    let what = match rt {
        Runtime::Ort => format!(
            "loading {} on ONNX Runtime (its library: $ORT_DYLIB_PATH, the libonnxruntime.so of the PyPI onnxruntime wheel, in onnxruntime/capi/{})",
            path.display(),
            if cfg!(feature = "tract") { "; tract needs none" } else { "" }
        ),
        Runtime::Tract => format!("loading {} on tract", path.display()),
    };
    let net = Network::load(path, rt, &shapes, threads).map_err(|source| NnError::Runtime { what, source })?;
    Ok((net, rt))
}

/// Each input's `[1, C, H, W]`, from the file's `skelfuse.inputs` metadata.
#[cfg_attr(not(feature = "tract"), allow(dead_code))]
fn input_shapes(path: &Path, meta: &BTreeMap<String, String>) -> Result<Vec<Vec<usize>>> {
    let bad = |msg: String| NnError::File { path: path.to_path_buf(), msg };
    let inputs = meta.get("skelfuse.inputs").ok_or_else(|| bad("no skelfuse.inputs metadata (not written by skelfuse export)".into()))?;
    let v: Vec<serde_json::Value> = serde_json::from_str(inputs).map_err(|e| bad(format!("skelfuse.inputs: {e}")))?;
    v.iter()
        .map(|i| {
            let s: Vec<usize> = serde_json::from_value(i["shape"].clone()).map_err(|e| bad(format!("skelfuse.inputs shape: {e}")))?;
            Ok(std::iter::once(1).chain(s).collect())
        })
        .collect()
}

/// Refuses a model.onnx written from other weights (where the run folder has its checkpoint) or
/// another encoder than the run's (another run's file, or this run's before it was trained on).
fn check_belongs(path: &Path, meta: &BTreeMap<String, String>, run: &Path, enc: &EncoderState) -> Result<()> {
    let stale = |why: String| NnError::StaleExport { path: path.to_path_buf(), why };
    let (Some(sha), Some(encoder)) = (meta.get("skelfuse.weights_sha256"), meta.get("skelfuse.encoder")) else {
        return Err(stale("no skelfuse metadata (not written by skelfuse export)".into()));
    };
    // A deployed copy of a run may leave its checkpoint behind; where it is there, it must be
    // what the file was written from.
    let best = RunDir::new(run).best();
    if best.exists() && *sha != sha256_file(&best)? {
        return Err(stale(format!("written from other weights than {} (another run's, or an older checkpoint of this one)", best.display())));
    }
    let theirs: EncoderState = serde_json::from_str(encoder).map_err(|e| stale(format!("skelfuse.encoder: {e}")))?;
    if theirs != *enc {
        return Err(stale("its encoder (selection, encoding, statistics, classes) is not the run's normalization.json".into()));
    }
    Ok(())
}

/// The labels of `clips` of `ds` as the run's class indices, matched by class name (a dataset
/// imported on its own may order or hold its classes differently); a class the run does not know
/// is an error naming the clip.
pub fn run_labels(ds: &Dataset, enc: &EncoderState, clips: &[usize]) -> Result<Vec<usize>> {
    clips
        .iter()
        .map(|&i| {
            let c = &ds.manifest.clips[i];
            let name = &ds.manifest.classes[c.label];
            enc.classes.iter().position(|k| k == name).ok_or_else(|| {
                NnError::Config(format!("clip {}: class {name:?} is not one of the run's {} classes ({})", c.id, enc.classes.len(), enc.classes.join(", ")))
            })
        })
        .collect()
}

/// Refuses a dataset whose views differ in layout from those the run was trained on.
pub fn check_views(ds: &Dataset, enc: &EncoderState) -> Result<()> {
    for (key, info) in &enc.views {
        match ds.manifest.views.get(key) {
            None => return Err(NnError::Config(format!("the dataset has no {key} view, which the run reads ({})", info.layout))),
            Some(v) if v.layout != info.layout => {
                return Err(NnError::Config(format!("the dataset's {key} view is {}, the run was trained on {}", v.layout, info.layout)));
            }
            Some(_) => {}
        }
    }
    Ok(())
}

/// The dataset in `dir` as the run config `data` reads it: as it is, or the windows of its
/// recordings where the config trains on windows.
pub fn open_data(data: &crate::run::config::DataConfig, dir: &Path) -> Result<Dataset> {
    let ds = Dataset::open(dir)?;
    match &data.windows {
        Some(w) => Ok(ds.windows(w, dir)?),
        None => Ok(ds),
    }
}

/// The clips of `split` of `ds` to evaluate a run on: refused where the split has none or the
/// dataset's views are not the run's.
pub fn eval_clips(ds: &Dataset, enc: &EncoderState, split: &str) -> Result<Vec<usize>> {
    let clips = skelfuse_data::encoding::split_clips(ds, split);
    if clips.is_empty() {
        return Err(NnError::Config(format!("split {split:?} has no clips")));
    }
    check_views(ds, enc)?;
    Ok(clips)
}

/// Input bytes an evaluation batch may hold beyond the training batch.
const EVAL_BATCH_BYTES: usize = 16 << 20;

/// Clips per evaluation batch: the training batch, or more (up to 32) while the batch's encoded
/// input stays within 16 MiB, so that evaluating at the paper's image sizes needs no more memory
/// than a training step while small images are still evaluated 32 at a time.
pub fn eval_batch(ds: &Dataset, enc: &EncoderState, clips: &[usize], train_batch: usize) -> Result<usize> {
    let Some(&first) = clips.first() else { return Ok(train_batch.max(1)) };
    let bytes: usize = enc.image_shapes(ds, first)?.iter().map(|(c, h, w)| 4 * c * h * w).sum();
    Ok(train_batch.max((EVAL_BATCH_BYTES / bytes.max(1)).min(32)).max(1))
}
