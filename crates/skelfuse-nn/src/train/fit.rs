//! The training loop: one-cycle Adam with validation after every epoch, best-epoch selection,
//! test evaluation, divergence, and resuming a killed run; evaluating a finished run (loading
//! one is inference's: [`crate::infer::load`]).
//!
//! Batches come from the streaming loader ([`crate::train::loader`]): each epoch's seeded order is cut
//! into batches that worker threads encode ahead of the step, so memory does not grow with the
//! dataset; `metrics.jsonl` records the time the step waited for input.
//!
//! A run killed at any point resumes from its last finished epoch ([`train`] with `resume`),
//! with the same shuffling (seeded per epoch), schedule position and optimizer state: it ends
//! with the metrics of an uninterrupted run. The files are those of [`RunDir`].

use crate::compute;
use crate::error::{NnError, Result};
pub use crate::infer::classifier::{check_views, eval_batch, eval_clips, open_data, run_labels};
use crate::infer::load::load_model_tensors;
pub use crate::infer::load::load_run;
use crate::models::model::Model;
use crate::run::config::TrainConfig;
use crate::run::dir::{read_json, save_tensors, write_json, EpochRecord, Results, RunDir, RunState, RunStatus, SplitResult};
use crate::run::encoder::{encoder_state, EncoderState};
use crate::run::metrics::Metrics;
use crate::train::adam::Adam;
use crate::train::loader::{batches_of, for_each_batch, split_clips, LoaderConfig};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use skelfuse_core::io::write_atomic;
use skelfuse_data::Dataset;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// What the training loop reports while it runs.
#[derive(Debug, Clone)]
pub enum Progress {
    Start { epochs: usize, steps_per_epoch: usize, first_epoch: usize },
    Step { epoch: usize, step: usize, loss: f64, lr: f64 },
    Epoch(EpochRecord),
}

fn model_tensors(model: &Model) -> Vec<(String, Tensor)> {
    // Contiguous on the host whatever the memory format (a checkpoint is plain rows).
    let mut v: Vec<(String, Tensor)> = model.vs.variables().into_iter().map(|(k, t)| (k, t.to_device(Device::Cpu).contiguous())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Evaluates `model` on `clips` of `ds`, encoded by `enc` in batches of `batch` through the
/// streaming loader; returns the metrics and the softmax probabilities `[N, classes]`.
pub fn evaluate(model: &Model, ds: &Dataset, enc: &EncoderState, clips: &[usize], batch: usize, loader: LoaderConfig) -> Result<(Metrics, Tensor)> {
    let classes = enc.classes.len();
    let labels = run_labels(ds, enc, clips)?;
    let mut probs = Vec::new();
    let device = model.vs.device();
    tch::no_grad(|| {
        for_each_batch(ds, enc, &batches_of(clips, batch), loader, &mut |_, b| {
            let xs: Vec<Tensor> = b.images.iter().map(|t| compute::to_device(t, device)).collect();
            probs.push(model.forward_t(&xs, false)?.softmax(-1, Kind::Float).to_device(Device::Cpu));
            Ok(true)
        })
    })?;
    let probs = if probs.is_empty() { Tensor::zeros([0, classes as i64], (Kind::Float, Device::Cpu)) } else { Tensor::cat(&probs, 0) };
    let pred: Vec<i64> = if labels.is_empty() { Vec::new() } else { Vec::<i64>::try_from(probs.argmax(-1, false))? };
    let pred: Vec<usize> = pred.into_iter().map(|p| p as usize).collect();
    Ok((Metrics::compute(&labels, &pred, classes), probs))
}

/// Trains from scratch into `run` (which must not hold a run yet) or, with `resume`, continues
/// the run in `run` from its last finished epoch.
pub fn train(cfg: &TrainConfig, run: &Path, resume: bool, progress: &mut dyn FnMut(&Progress)) -> Result<Results> {
    let p = prepare(cfg, run, resume)?;
    tch::manual_seed(cfg.seed as i64);
    let mut model = Model::for_encoder(cfg.model.arch, &p.enc, p.device, cfg.model.init)?;
    if let Some(w) = &cfg.model.weights {
        model.load(&crate::models::hub::resolve(w, cfg.model.arch)?)?;
    }
    model.set_compute(cfg.precision, cfg.memory_format)?;
    let mut adam = Adam::with_impl(cfg.optim.weight_decay, cfg.optim.adam);
    let mut state = RunState { epochs_done: 0, best_epoch: None, best_val: None };
    if resume {
        state = read_json(&p.rd.state())?;
        if state.epochs_done > 0 {
            let ck: BTreeMap<String, Tensor> = Tensor::read_safetensors(p.rd.checkpoint())?.into_iter().collect();
            load_model_tensors(&model, &ck, &p.rd.checkpoint())?;
            adam.load_state(&ck);
        }
        if let Ok(Some(r)) = p.rd.read_results() {
            return Ok(r);
        }
    } else {
        write_json(&p.rd.state(), &state)?;
        let _ = std::fs::remove_file(p.rd.metrics());
    }
    let plan = Plan::of(cfg, &p);
    let params: BTreeMap<String, Tensor> = model.vs.variables().into_iter().filter(|(_, t)| t.requires_grad()).collect();
    progress(&Progress::Start { epochs: cfg.optim.epochs, steps_per_epoch: plan.steps, first_epoch: state.epochs_done });
    let mut diverged: Option<String> = None;
    let mut stopped_at: Option<usize> = None;
    for epoch in state.epochs_done..cfg.optim.epochs {
        if cfg.optim.max_steps.is_some_and(|m| epoch * plan.steps >= m) {
            stopped_at = cfg.optim.max_steps;
            break;
        }
        let t0 = Instant::now();
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ ((epoch as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)));
        let (batches, stop) = plan.batches(cfg, &p, epoch, &mut rng);
        stopped_at = stop.or(stopped_at);
        // The epoch's seed also draws a graph encoding's frames (sample = "uniform").
        let draw = LoaderConfig { draw: Some(rng.random()), ..p.loader };
        let pass = train_epoch(cfg, &p, &plan, &mut model, &mut adam, &params, epoch, &batches, draw, progress)?;
        if let Some(msg) = pass.diverged {
            diverged = Some(msg);
            break;
        }
        let rec_of = |val: &Metrics| EpochRecord {
            epoch: epoch + 1,
            train_loss: pass.loss_sum / pass.done.max(1) as f64,
            lr: pass.lr,
            val_top1: val.top1,
            val_macc: val.macc,
            seconds: t0.elapsed().as_secs_f64(),
            train_s: pass.seconds,
            input_wait_s: pass.input_wait_s,
            steps: (pass.done != plan.steps).then_some(pass.done),
        };
        match end_epoch(&p, &plan, &model, &adam, &mut state, epoch, rec_of)? {
            Some(rec) => progress(&Progress::Epoch(rec)),
            None => {
                diverged = Some(format!("validation produced non-finite outputs at epoch {}", epoch + 1));
                break;
            }
        }
        if stopped_at.is_some() {
            break;
        }
    }
    let results = finish(run, &p, &model, &state, diverged, stopped_at)?;
    write_json(&p.rd.results(), &results)?;
    Ok(results)
}

/// What a training run reads and decides before its first step: the device, the run folder
/// (refused where a fresh run would replace one), the dataset with a training split, the
/// encoder (the run's own on resume; written with the config on a fresh run), the splits.
struct Prepared {
    device: Device,
    rd: RunDir,
    ds: Dataset,
    enc: EncoderState,
    train_clips: Vec<usize>,
    val_clips: Vec<usize>,
    loader: LoaderConfig,
}

fn prepare(cfg: &TrainConfig, run: &Path, resume: bool) -> Result<Prepared> {
    cfg.validate()?;
    // What the device cannot run is refused before anything is written.
    let device = cfg.device.resolve()?;
    compute::check(device, cfg.precision, cfg.memory_format)?;
    let rd = RunDir::new(run);
    if !resume && rd.state().exists() {
        return Err(NnError::RunExists(run.to_path_buf()));
    }
    std::fs::create_dir_all(run).map_err(|e| NnError::Io { path: run.to_path_buf(), source: e })?;
    let ds = open_data(&cfg.data, &cfg.data.dir)?;
    if !ds.manifest.clips.iter().any(|c| c.split == "train") {
        let splits: std::collections::BTreeSet<&str> = ds.manifest.clips.iter().map(|c| c.split.as_str()).collect();
        return Err(NnError::NoTrainingSplit { dataset: cfg.data.dir.clone(), splits: splits.into_iter().map(str::to_string).collect() });
    }
    let enc = if resume { rd.read_encoder()? } else { encoder_state(cfg, &ds)? };
    if !resume {
        let path = rd.config();
        write_atomic(&path, toml::to_string_pretty(cfg).expect("config serializes").as_bytes()).map_err(|e| NnError::Io { path, source: e })?;
        write_json(&rd.normalization(), &enc)?;
    }
    let train_clips = split_clips(&ds, "train");
    let val_clips = split_clips(&ds, "val");
    if train_clips.len() < 2 || val_clips.is_empty() {
        return Err(NnError::Config(format!("{} training and {} validation clips; training needs at least 2 and 1", train_clips.len(), val_clips.len())));
    }
    Ok(Prepared { device, rd, ds, enc, train_clips, val_clips, loader: LoaderConfig::for_device(device) })
}

/// The batches of every epoch: `steps` of `bs` clips (a last batch of one sample is dropped:
/// batch norm needs two), `total` steps in all; with balanced sampling, the positions in the
/// training clips of each class present.
struct Plan {
    n: usize,
    bs: usize,
    steps: usize,
    total: usize,
    balanced: Option<Vec<Vec<usize>>>,
}

impl Plan {
    fn of(cfg: &TrainConfig, p: &Prepared) -> Plan {
        let n = p.train_clips.len();
        let balanced: Option<Vec<Vec<usize>>> = cfg.data.windows.filter(|w| w.balanced).map(|_| {
            let mut by_class: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
            for (k, &i) in p.train_clips.iter().enumerate() {
                by_class.entry(p.ds.manifest.clips[i].label).or_default().push(k);
            }
            by_class.into_values().collect()
        });
        let bs = cfg.optim.batch_size.min(n);
        let steps = n / bs + usize::from(n % bs >= 2);
        Plan { n, bs, steps, total: steps * cfg.optim.epochs, balanced }
    }

    /// The clips of each of `epoch`'s batches in the epoch's seeded order (with max_steps, only
    /// the steps left), and the step count training stops at where this epoch reaches it.
    fn batches(&self, cfg: &TrainConfig, p: &Prepared, epoch: usize, rng: &mut ChaCha8Rng) -> (Vec<Vec<usize>>, Option<usize>) {
        let n = self.n;
        let order: Vec<usize> = match &self.balanced {
            // A class drawn uniformly, then one of its windows: every class about equally often.
            Some(members) => (0..n)
                .map(|_| {
                    let m = &members[rng.random_range(0..members.len())];
                    m[rng.random_range(0..m.len())]
                })
                .collect(),
            None => {
                let mut order: Vec<usize> = (0..n).collect();
                order.shuffle(rng);
                order
            }
        };
        let (steps, bs) = (self.steps, self.bs);
        let mut this_epoch = steps;
        let mut stop = None;
        if let Some(m) = cfg.optim.max_steps {
            if epoch * steps + steps > m {
                this_epoch = m - epoch * steps;
                stop = Some(m);
            }
        }
        let batches = (0..this_epoch).map(|step| order[step * bs..((step + 1) * bs).min(n)].iter().map(|&o| p.train_clips[o]).collect()).collect();
        (batches, stop)
    }
}

/// What one epoch's training pass did: the losses' sum over its `done` steps, the last
/// learning rate, its time and the time it waited for input, or why it diverged.
struct Pass {
    loss_sum: f64,
    lr: f64,
    done: usize,
    seconds: f64,
    input_wait_s: f64,
    diverged: Option<String>,
}

/// One epoch's training steps over `batches`: forward, cross-entropy, a loss past the
/// divergence limit (or not finite) stops the pass, backward, the schedule's learning rate and
/// momentum, Adam.
#[allow(clippy::too_many_arguments)]
fn train_epoch(
    cfg: &TrainConfig,
    p: &Prepared,
    plan: &Plan,
    model: &mut Model,
    adam: &mut Adam,
    params: &BTreeMap<String, Tensor>,
    epoch: usize,
    batches: &[Vec<usize>],
    draw: LoaderConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Pass> {
    let t0 = Instant::now();
    let (mut loss_sum, mut lr, mut done, mut diverged) = (0.0, 0.0, 0, None);
    let device = p.device;
    let pass = for_each_batch(&p.ds, &p.enc, batches, draw, &mut |step, batch| {
        let xs: Vec<Tensor> = batch.images.iter().map(|t| compute::to_device(t, device)).collect();
        let ys = compute::to_device(&batch.labels, device);
        let logits = model.forward_t(&xs, true)?;
        let loss = logits.cross_entropy_for_logits(&ys);
        let lv = loss.double_value(&[]);
        if !lv.is_finite() || lv > cfg.optim.divergence_loss {
            diverged = Some(format!(
                "the training loss reached {lv} at epoch {}, step {} (limit {}; max_lr {}): the run diverged; try a lower max_lr",
                epoch + 1,
                step + 1,
                cfg.optim.divergence_loss,
                cfg.optim.schedule.max_lr
            ));
            return Ok(false);
        }
        for param in params.values() {
            let mut g = param.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
        loss.backward();
        let (l, b1) = cfg.optim.schedule.at(epoch * plan.steps + step, plan.total);
        lr = l;
        adam.step(params, l, b1.unwrap_or(cfg.optim.schedule.max_momentum))?;
        loss_sum += lv;
        done += 1;
        progress(&Progress::Step { epoch, step, loss: lv, lr });
        Ok(true)
    })?;
    Ok(Pass { loss_sum, lr, done, seconds: t0.elapsed().as_secs_f64(), input_wait_s: pass.input_wait.as_secs_f64(), diverged })
}

/// The end of an epoch: validation, the best checkpoint where it is the best so far, the
/// resume checkpoint (model and Adam), `metrics.jsonl` rewritten whole from the finished
/// epochs' records, the state. None where validation gave non-finite outputs.
fn end_epoch(
    p: &Prepared,
    plan: &Plan,
    model: &Model,
    adam: &Adam,
    state: &mut RunState,
    epoch: usize,
    rec_of: impl Fn(&Metrics) -> EpochRecord,
) -> Result<Option<EpochRecord>> {
    let (val, _) = evaluate(model, &p.ds, &p.enc, &p.val_clips, eval_batch(&p.ds, &p.enc, &p.val_clips, plan.bs)?, p.loader)?;
    if !val.top1.is_finite() {
        return Ok(None);
    }
    let rec = rec_of(&val);
    let rd = &p.rd;
    let is_best = state.best_val.as_ref().is_none_or(|b| val.better_than(b));
    if is_best {
        save_tensors(&rd.best(), &model_tensors(model))?;
        state.best_epoch = Some(epoch + 1);
        state.best_val = Some(val);
    }
    let mut ck = model_tensors(model);
    ck.extend(adam.state_tensors().into_iter().map(|(k, t)| (k, t.to_device(Device::Cpu).contiguous())));
    save_tensors(&rd.checkpoint(), &ck)?;
    let mut lines: Vec<String> = std::fs::read_to_string(rd.metrics()).unwrap_or_default().lines().map(String::from).collect();
    lines.truncate(epoch);
    lines.push(serde_json::to_string(&rec).expect("record serializes"));
    let path = rd.metrics();
    write_atomic(&path, (lines.join("\n") + "\n").as_bytes()).map_err(|e| NnError::Io { path, source: e })?;
    state.epochs_done = epoch + 1;
    write_json(&rd.state(), &*state)?;
    Ok(Some(rec))
}

/// The run's results: diverged (with why), or finished, its best epoch evaluated on the test
/// split.
fn finish(run: &Path, p: &Prepared, model: &Model, state: &RunState, diverged: Option<String>, stopped_at: Option<usize>) -> Result<Results> {
    let val = state.best_val.as_ref().map(|m| SplitResult::from_metrics(m, false));
    Ok(match diverged {
        Some(msg) => Results {
            status: RunStatus::Diverged,
            message: Some(msg),
            best_epoch: state.best_epoch,
            epochs_done: state.epochs_done,
            val,
            test: None,
            classes: p.enc.classes.clone(),
            max_steps: None,
        },
        None => {
            let test = evaluate_run_split(run, &p.ds, "test", Some(model))?;
            Results {
                status: RunStatus::Ok,
                message: None,
                best_epoch: state.best_epoch,
                epochs_done: state.epochs_done,
                val,
                test: Some(SplitResult::from_metrics(&test, true)),
                classes: p.enc.classes.clone(),
                max_steps: stopped_at,
            }
        }
    })
}

/// Metrics of a run's best model on `split` of `ds`, encoded with the run's encoder.
/// `model` reuses an already built model's variables only for the device; the best
/// checkpoint is always what is evaluated.
pub fn evaluate_run_split(run: &Path, ds: &Dataset, split: &str, model: Option<&Model>) -> Result<Metrics> {
    let device = model.map(|m| m.vs.device()).unwrap_or(Device::Cpu);
    let (cfg, enc, best) = load_run(run, device)?;
    let clips = eval_clips(ds, &enc, split)?;
    Ok(evaluate(&best, ds, &enc, &clips, eval_batch(ds, &enc, &clips, cfg.optim.batch_size)?, LoaderConfig::for_device(device))?.0)
}
