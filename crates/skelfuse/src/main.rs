//! The skelfuse command-line tool.

mod cli;
mod hands;
mod png;
mod report;

use anyhow::{bail, Context, Result};
use clap::Parser;
use cli::{BenchPipelineArgs, BenchStepArgs, BenchStreamArgs, ReportArgs, SweepArgs, Cli, Command, DemoArgs, ReplayArgs, StreamArgs, EncodeArgs, EvalArgs, ExportArgs, FormatArg, ForwardArgs, ImportArgs, InspectArgs, PredictArgs, SynthArgs, TrainArgs};
use skelfuse_nn::train::{self as training, Progress, Results, TrainConfig};
use skelfuse_core::encode::{encode, EncodeConfig, EncodedImage, Fusion};
use skelfuse_core::synth::SynthConfig;
use skelfuse_data::summary::summarize;
use skelfuse_data::synth::synthetic_dataset;
use skelfuse_data::{Dataset, Selection};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    let cli = Cli::parse();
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
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    if let Command::Train(a) = cli.command {
        return train_cmd(a);
    }
    match cli.command {
        Command::Synth(a) => synth(a),
        Command::Inspect(a) => inspect(a),
        Command::Encode(a) => encode_cmd(a),
        Command::Demo(a) => demo(a),
        Command::Import(a) => import(a),
        Command::Export(a) => export(a),
        Command::Forward(a) => forward(a),
        Command::Train(_) => unreachable!("handled above"),
        Command::Eval(a) => eval_cmd(a),
        Command::Predict(a) => predict_cmd(a),
        Command::BenchStep(a) => bench_step(a),
        Command::BenchPipeline(a) => bench_pipeline(a),
        Command::BenchStream(a) => bench_stream(a),
        Command::Stream(a) => stream_cmd(a),
        Command::Sweep(a) => sweep_cmd(a),
        Command::Hands(a) => hands::hands_cmd(a),
        Command::Report(a) => report_cmd(a),
        Command::Replay(a) => replay_cmd(a),
    }
    .map(|()| ExitCode::SUCCESS)
}

fn synth_config(p: &cli::SynthParams) -> Result<SynthConfig> {
    let (seed, persons, clips_per_class) = (p.seed, p.persons, p.clips_per_class);
    if persons < 6 {
        eprintln!("note: {persons} persons; the splits will hold very few persons each");
    }
    if persons < 3 {
        bail!("--persons must be at least 3 (train, val and test need one person each)");
    }
    if clips_per_class == 0 {
        bail!("--clips-per-class must be at least 1");
    }
    Ok(SynthConfig { seed, persons, clips_per_class, ..SynthConfig::default() })
}

fn make_synthetic(out: &Path, cfg: &SynthConfig, force: bool) -> Result<Dataset> {
    eprintln!(
        "generating the synthetic assembly dataset: seed {}, {} persons, {} clips per class and person",
        cfg.seed, cfg.persons, cfg.clips_per_class
    );
    let t0 = Instant::now();
    let ds = synthetic_dataset(cfg)?;
    eprintln!("  {} clips in {:.2}s; writing {}", ds.len(), t0.elapsed().as_secs_f64(), out.display());
    ds.save(out, force)?;
    Ok(ds)
}

fn synth(a: SynthArgs) -> Result<()> {
    let cfg = synth_config(&a.params)?;
    let ds = make_synthetic(&a.out, &cfg, a.force)?;
    let s = summarize(&ds);
    println!("wrote {} clips, {} classes, {} persons to {}", s.clips, s.classes.len(), s.persons.len(), a.out.display());
    for (split, persons) in &s.splits {
        println!("  {split:5} {:4} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    Ok(())
}

fn open(dir: &Path) -> Result<Dataset> {
    Dataset::open(dir).with_context(|| format!("cannot read the dataset in {}", dir.display()))
}

fn inspect(a: InspectArgs) -> Result<()> {
    let ds = open(&a.dir)?;
    let s = summarize(&ds);
    if a.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    println!("{} (format version {}) in {}", s.name, s.format_version, a.dir.display());
    println!("clips: {}   frames per clip: {}..{} (mean {:.1}) at {} fps", s.clips, s.frames.min, s.frames.max, s.frames.mean, s.fps);
    println!("classes ({}):", s.classes.len());
    for (i, c) in s.class_counts.iter().enumerate() {
        println!("  {i:3} {:24} {:5} clips", c.name, c.clips);
    }
    println!("persons ({}): {}", s.persons.len(), s.persons.join(" "));
    println!("splits:");
    for (split, persons) in &s.splits {
        println!("  {split:6} {:5} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    println!("views:");
    for v in &s.views {
        println!("  {:14} {:18} {:2} joints  {}D  {}", v.view, v.layout, v.joints, v.dims, v.space);
    }
    println!("selections: {}", s.selections.join(", "));
    println!("normalization: {}", s.normalization.as_deref().unwrap_or("not fitted"));
    Ok(())
}

/// The selection a command uses: the one asked for, or the dataset's default for the fusion.
fn selection(ds: &Dataset, asked: Option<&str>, fusion: Fusion) -> Result<Selection> {
    let sel = match asked {
        Some(s) => s.parse::<Selection>().map_err(anyhow::Error::msg)?,
        None => ds.default_selection(fusion.uses_hands())?,
    };
    if fusion.uses_hands() && sel.hand_dims.is_none() {
        bail!("--fusion {} encodes hands; --select {sel} has none (try {sel}+hands3d or +hands2d)", fusion.name());
    }
    if !ds.selections().contains(&sel) {
        let have: Vec<String> = ds.selections().iter().map(|s| s.to_string()).collect();
        bail!("this dataset cannot serve --select {sel}; it has {}", have.join(", "));
    }
    Ok(sel)
}

fn encode_cmd(a: EncodeArgs) -> Result<()> {
    let fusion = Fusion::from_name(&a.fusion, a.scale)?;
    let cfg = EncodeConfig::new(fusion, a.size, a.range.into())?;
    let ds = open(&a.data)?;
    let sel = selection(&ds, a.select.as_deref(), fusion)?;
    let index = ds.find_clip(&a.clip)?;
    let clip = ds.clip(index, sel)?;
    let images = encode(&clip, ds.stats(sel)?, &cfg).with_context(|| format!("encoding clip {}", clip.id))?;
    let mut written = Vec::new();
    if let Some(out) = &a.png {
        written = write_pngs(out, &images, cfg.range.max())?;
    }
    if a.json {
        let imgs: Vec<_> = images
            .iter()
            .map(|i| serde_json::json!({"name": i.name, "channels": i.channels, "height": i.height, "width": i.width}))
            .collect();
        let files: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
        println!("{}", serde_json::json!({"clip": clip.id, "selection": sel.to_string(), "fusion": fusion.to_string(), "images": imgs, "png": files}));
    } else {
        println!("clip {} ({} frames, class {}), {sel}, fusion {fusion}:", clip.id, clip.frames(), ds.manifest.classes[clip.label]);
        for i in &images {
            println!("  {:6} {} x {} x {} channels", i.name, i.height, i.width, i.channels);
        }
        for p in &written {
            println!("  wrote {}", p.display());
        }
    }
    Ok(())
}

/// Writes one PNG per image: `OUT` for single-image variants, `OUT` with `-body`, `-hands`,
/// `-left`, `-right` before the extension for multi-image ones.
fn write_pngs(out: &Path, images: &[EncodedImage], max: f32) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    for img in images {
        let path = if images.len() == 1 { out.to_path_buf() } else { png::suffixed(out, img.name) };
        png::write(&path, img, max).with_context(|| format!("writing {}", path.display()))?;
        paths.push(path);
    }
    Ok(paths)
}

fn import(a: ImportArgs) -> Result<()> {
    use skelfuse_data::import::{self, ImportOptions};
    if !(0.0..1.0).contains(&a.val_fraction) {
        bail!("--val-fraction {} is not in [0, 1)", a.val_fraction);
    }
    // Refuse an occupied --out before reading anything.
    import::check_out(&a.out, a.force)?;
    let t0 = Instant::now();
    eprintln!("reading {} as {:?}", a.input.display(), a.format);
    let parsed = match a.format {
        FormatArg::MsrAction3d => import::msr::import(&a.input),
        FormatArg::MediapipeNpy => import::mediapipe_npy::import(&a.input),
        FormatArg::Sfinge3d => import::sfinge::import(&a.input),
        FormatArg::AzureKinectJson => import::azure::import(
            &a.input,
            &import::azure::AzureOptions { clip_list: clip_list(&a)?, classes: a.classes.clone(), camera: a.camera_params.clone() },
        ),
        FormatArg::Openpose => {
            let (w, h) = a
                .image_size
                .split_once('x')
                .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                .ok_or_else(|| anyhow::anyhow!("--image-size {:?} is not WIDTHxHEIGHT", a.image_size))?;
            import::openpose::import(
                &a.input,
                &import::openpose::OpenPoseOptions { clip_list: clip_list(&a)?, classes: a.classes.clone(), image_size: (w, h) },
            )
        }
        FormatArg::IkeaAsm => import::ikea::import(
            &a.input,
            &import::ikea::IkeaOptions { segments: a.segments.clone(), classes: a.classes.clone(), camera: a.camera.clone(), method: a.pose_method.clone() },
        ),
        FormatArg::Ntu => import::ntu::import(
            &a.input,
            match a.protocol {
                cli::ProtocolArg::Xsub => import::ntu::Protocol::CrossSubject,
                cli::ProtocolArg::Xview => import::ntu::Protocol::CrossView,
            },
        ),
        FormatArg::Pyskl => import::pyskl::import(
            &a.input,
            &import::pyskl::PysklOptions {
                layout: a.layout.as_deref().map(str::parse).transpose().map_err(anyhow::Error::msg)?,
                split_prefix: a.pyskl_split.clone(),
                classes: a.classes.clone(),
            },
        ),
    }?;
    let mut parsed = parsed;
    if let Some(hands) = &a.hands {
        import::hands::attach(&mut parsed, hands)?;
    }
    let opts = ImportOptions { skip_bad: a.skip_bad, split_file: a.split_file.clone(), seed: a.seed, val_fraction: a.val_fraction };
    let imported = import::finish(parsed, &opts)?;
    import::write_new(&imported.dataset, &a.out, a.force)?;
    let s = summarize(&imported.dataset);
    println!("imported {} clips, {} classes, {} persons into {} in {:.1}s", s.clips, s.classes.len(), s.persons.len(), a.out.display(), t0.elapsed().as_secs_f64());
    println!("split: {}", imported.split_note);
    for (split, persons) in &s.splits {
        println!("  {split:5} {:5} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    if !imported.skipped.is_empty() {
        println!("skipped {} bad file(s):", imported.skipped.len());
        for sk in &imported.skipped {
            println!("  {}", sk.reason);
        }
    }
    Ok(())
}

fn export(a: ExportArgs) -> Result<()> {
    let ds = open(&a.data)?;
    let sel = match a.select.as_deref() {
        Some(s) => s.parse::<Selection>().map_err(anyhow::Error::msg)?,
        None => ds.default_selection(false)?,
    };
    if sel.hand_dims.is_some() {
        bail!("--select {sel}: PYSKL export writes the body view only (body3d or body2d)");
    }
    let cli::ExportFormatArg::Pyskl = a.format;
    let n = skelfuse_data::import::pyskl::export(&ds, sel, &a.out)?;
    let mut classes = a.out.as_os_str().to_owned();
    classes.push(".classes.txt");
    let classes = PathBuf::from(classes);
    skelfuse_data::dataset::write_atomic(&classes, (ds.manifest.classes.join("\n") + "\n").as_bytes())?;
    println!("wrote {n} clips ({sel}) to {} and the class names to {}", a.out.display(), classes.display());
    Ok(())
}

fn forward(a: ForwardArgs) -> Result<()> {
    use skelfuse_nn::model::{classes_in, Arch, Model};
    let arch = Arch::parse(&a.arch)?;
    let fusion: Fusion = a.fusion.parse()?;
    let n_images = fusion.image_names().len();
    let tensors: std::collections::BTreeMap<String, tch::Tensor> = tch::Tensor::read_safetensors(&a.input)
        .with_context(|| format!("reading {}", a.input.display()))?
        .into_iter()
        .collect();
    let names: Vec<String> = if n_images == 1 { vec!["input".into()] } else { (0..n_images).map(|i| format!("input.{i}")).collect() };
    let mut inputs = Vec::new();
    for n in &names {
        let t = tensors.get(n).ok_or_else(|| anyhow::anyhow!("{}: no tensor named {n} (has {})", a.input.display(), tensors.keys().cloned().collect::<Vec<_>>().join(", ")))?;
        if t.dim() != 4 {
            bail!("{}: {n} has shape {:?}; expected [batch, channels, height, width]", a.input.display(), t.size());
        }
        inputs.push(t.to_kind(tch::Kind::Float));
    }
    let classes = classes_in(&a.weights, arch)?;
    let mut model = Model::new(arch, inputs[0].size()[1], classes, n_images, tch::Device::Cpu)?;
    let report = model.load(&a.weights)?;
    let logits = tch::no_grad(|| model.forward_t(&inputs, false))?;
    tch::Tensor::write_safetensors(&[("logits", &logits)], &a.output).with_context(|| format!("writing {}", a.output.display()))?;
    println!(
        "{}: {} tensors loaded ({} adapted, {} ignored), logits {:?} written to {}",
        arch.name(),
        report.copied,
        report.adapted.len(),
        report.ignored.len(),
        logits.size(),
        a.output.display()
    );
    Ok(())
}

/// Runs training with a progress bar on stderr (epoch, step, loss, lr, last val mAcc, ETA).
fn run_training(cfg: &TrainConfig, out: &Path, resume: bool, quiet: bool) -> Result<Results> {
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(0) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} steps  {msg}  ETA {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let mut last_val = String::from("-");
    let mut steps_per_epoch = 1;
    let mut epochs = 1;
    let results = training::train(cfg, out, resume, &mut |p| match p {
        Progress::Start { epochs: e, steps_per_epoch: s, first_epoch } => {
            epochs = *e;
            steps_per_epoch = *s;
            bar.set_length((e * s) as u64);
            bar.set_position((first_epoch * s) as u64);
            bar.reset_eta();
        }
        Progress::Step { epoch, step, loss, lr } => {
            bar.set_prefix(format!("{} epoch {}/{epochs}", cfg.name, epoch + 1));
            bar.set_position((epoch * steps_per_epoch + step + 1) as u64);
            bar.set_message(format!("step {}/{steps_per_epoch} loss {loss:.4} lr {lr:.2e} val mAcc {last_val}", step + 1));
        }
        Progress::Epoch(r) => {
            last_val = format!("{:.3}", r.val_macc);
            if quiet {
                return;
            }
            bar.println(format!(
                "epoch {:3}: loss {:.4}  val top-1 {:.3}  mAcc {:.3}  ({:.1}s)",
                r.epoch, r.train_loss, r.val_top1, r.val_macc, r.seconds
            ));
        }
    });
    bar.finish_and_clear();
    Ok(results?)
}

fn print_results(run: &Path, r: &Results) {
    match (&r.status[..], &r.test) {
        ("ok", Some(t)) => println!(
            "{}: ok, best epoch {} of {}; val mAcc {:.3}; test mAcc {:.3} (top-1 {:.3})",
            run.display(),
            r.best_epoch.unwrap_or(0),
            r.epochs_done,
            r.val.as_ref().map(|v| v.macc).unwrap_or(0.0),
            t.macc,
            t.top1
        ),
        _ => println!("{}: {}: {}", run.display(), r.status, r.message.as_deref().unwrap_or("")),
    }
}

/// Exit status of a diverged training run.
const EXIT_DIVERGED: u8 = 3;

fn train_cmd(a: TrainArgs) -> Result<ExitCode> {
    let (cfg, out, resume) = match &a.resume {
        Some(run) => {
            let mut cfg = TrainConfig::from_toml(&run.join("config.toml"))?;
            if let Some(d) = a.device {
                cfg.device = d.name().into();
            }
            (cfg, run.clone(), true)
        }
        None => {
            let path = a.config.as_ref().expect("clap requires --config without --resume");
            let mut cfg = TrainConfig::from_toml(path)?;
            if let Some(d) = &a.data {
                cfg.data.dir = d.clone();
            }
            if let Some(e) = a.epochs {
                cfg.optim.epochs = e;
            }
            if let Some(lr) = a.max_lr {
                cfg.optim.schedule.max_lr = lr;
            }
            if let Some(s) = a.seed {
                cfg.seed = s;
            }
            if let Some(d) = a.device {
                cfg.device = d.name().into();
            }
            let out = a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&cfg.name));
            (cfg, out, false)
        }
    };
    cfg.validate()?;
    let r = run_training(&cfg, &out, resume, a.quiet)?;
    print_results(&out, &r);
    if r.status == "diverged" {
        eprintln!("the run diverged: {}", r.message.as_deref().unwrap_or(""));
        return Ok(ExitCode::from(EXIT_DIVERGED));
    }
    Ok(ExitCode::SUCCESS)
}

fn eval_cmd(a: EvalArgs) -> Result<()> {
    let cfg = TrainConfig::from_toml(&a.run.join("config.toml"))?;
    let data = a.data.clone().unwrap_or(cfg.data.dir.clone());
    let ds = open(&data)?;
    let m = training::evaluate_run_split(&a.run, &ds, &a.split, None)?;
    if a.json {
        println!("{}", serde_json::json!({"split": a.split, "top1": m.top1, "macc": m.macc, "per_class": m.per_class, "confusion": m.confusion, "samples": m.samples}));
    } else {
        println!("{} on {} ({} clips): mAcc {:.4}  top-1 {:.4}", a.run.display(), a.split, m.samples, m.macc, m.top1);
        for (c, r) in ds.manifest.classes.iter().zip(&m.per_class) {
            println!("  {c:24} {}", r.map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into()));
        }
    }
    Ok(())
}

fn predict_cmd(a: PredictArgs) -> Result<()> {
    let (_, enc, model) = training::load_run(&a.run, tch::Device::Cpu)?;
    let ds = open(&a.data)?;
    let i = ds.find_clip(&a.clip)?;
    let images = match a.start {
        Some(start) => {
            let n = ds.manifest.clips[i].frames;
            let len = a.frames.unwrap_or(n.saturating_sub(start));
            if start + len > n || len == 0 {
                bail!("--start {start} --frames {len}: clip {} has {n} frames", ds.manifest.clips[i].id);
            }
            enc.encode_window(&ds, i, start, len)?
        }
        None => enc.encode_clip(&ds, i)?,
    };
    let top = ranked(&model, &enc.classes, images, a.top)?;
    let id = &ds.manifest.clips[i].id;
    if a.json {
        let t: Vec<_> = top.iter().map(|(c, p)| serde_json::json!({"class": c, "probability": p})).collect();
        println!("{}", serde_json::json!({"clip": id, "top": t}));
    } else {
        println!("clip {id} (labelled {}):", ds.manifest.classes[ds.manifest.clips[i].label]);
        for (c, p) in &top {
            println!("  {p:.4}  {c}");
        }
    }
    Ok(())
}

/// The `top` most probable classes (at least one) for one sample's images `[C, H, W]`.
fn ranked(model: &skelfuse_nn::model::Model, classes: &[String], images: Vec<tch::Tensor>, top: usize) -> Result<Vec<(String, f32)>> {
    let batch: Vec<tch::Tensor> = images.into_iter().map(|t| t.unsqueeze(0)).collect();
    let probs = tch::no_grad(|| model.forward_t(&batch, false))?.softmax(-1, tch::Kind::Float).squeeze_dim(0);
    let p: Vec<f32> = Vec::<f32>::try_from(probs)?;
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by(|&x, &y| p[y].total_cmp(&p[x]));
    Ok(order.into_iter().take(top.max(1)).map(|k| (classes[k].clone(), p[k])).collect())
}

fn bench_step(a: BenchStepArgs) -> Result<()> {
    let arch = skelfuse_nn::model::Arch::parse(&a.arch)?;
    let device = training::parse_device(a.device.name())?;
    let t = skelfuse_nn::bench::train_steps(arch, device, a.batch, a.channels, a.height.unwrap_or(a.size), a.size, a.images, a.steps.max(1))?;
    println!("{}", serde_json::to_string(&t)?);
    Ok(())
}

fn bench_pipeline(a: BenchPipelineArgs) -> Result<()> {
    let fusion: skelfuse_core::encode::Fusion = a.fusion.parse()?;
    let range = a.range.into();
    let t = match a.task {
        cli::PipelineTask::Encode => skelfuse_nn::bench::encode_throughput(&a.data, fusion, a.size, range, a.select.as_deref(), a.repeats.max(1))?,
        cli::PipelineTask::Input => skelfuse_nn::bench::input_epoch(&a.data, fusion, a.size, range, a.select.as_deref(), a.batch.max(1), a.threads, a.repeats.max(1))?,
    };
    println!("{}", serde_json::to_string(&t)?);
    Ok(())
}

/// A window waiting for the model, with where to send the prediction.
struct Job {
    window: skelfuse_nn::stream::Window,
    arrived: Instant,
    reply: Option<std::net::TcpStream>,
}

/// The one-slot mailbox between frame reading and the model: bounded memory whatever the
/// frame rate. Dropping mode replaces a waiting window by the newer one.
#[derive(Default)]
struct Mailbox {
    slot: Option<Job>,
    closed: bool,
    dropped: usize,
}

fn stream_cmd(a: StreamArgs) -> Result<()> {
    use std::io::{BufRead, Write};
    use std::sync::{Arc, Condvar, Mutex};
    let (_, enc, model) = training::load_run(&a.run, tch::Device::Cpu)?;
    // Validate the window settings once, before any input.
    skelfuse_nn::stream::Streamer::new(enc.clone(), a.window, a.stride).map_err(anyhow::Error::msg)?;
    let shared = Arc::new((Mutex::new(Mailbox::default()), Condvar::new()));
    let reader = {
        let shared = Arc::clone(&shared);
        let enc = enc.clone();
        let (window, stride, no_drop, listen) = (a.window, a.stride, a.no_drop, a.listen.clone());
        std::thread::spawn(move || -> Result<()> {
            let post = |job: Job| {
                let (m, cv) = &*shared;
                let mut mb = m.lock().expect("mailbox");
                while no_drop && mb.slot.is_some() {
                    mb = cv.wait(mb).expect("mailbox");
                }
                if mb.slot.replace(job).is_some() {
                    mb.dropped += 1;
                }
                cv.notify_all();
            };
            let serve = |input: &mut dyn BufRead, reply: Option<std::net::TcpStream>, who: &str| {
                let mut s = skelfuse_nn::stream::Streamer::new(enc.clone(), window, stride).expect("checked");
                let mut line = String::new();
                let mut n = 0usize;
                loop {
                    line.clear();
                    match input.read_line(&mut line) {
                        Ok(0) => break,
                        Ok(_) => {}
                        Err(e) => {
                            eprintln!("{}", serde_json::json!({"error": format!("{who}: read failed: {e}")}));
                            break;
                        }
                    }
                    n += 1;
                    if line.trim().is_empty() {
                        continue;
                    }
                    match s.push(line.trim()) {
                        Ok(Some(w)) => post(Job { window: w, arrived: Instant::now(), reply: reply.as_ref().and_then(|r| r.try_clone().ok()) }),
                        Ok(None) => {}
                        Err(e) => eprintln!("{}", serde_json::json!({"error": e, "line": n, "source": who})),
                    }
                }
            };
            match listen {
                None => serve(&mut std::io::stdin().lock(), None, "stdin"),
                Some(addr) => {
                    let l = std::net::TcpListener::bind(&addr).with_context(|| format!("listening on {addr}"))?;
                    eprintln!("listening on {}", l.local_addr()?);
                    for conn in l.incoming() {
                        let Ok(conn) = conn else { continue };
                        let who = conn.peer_addr().map(|p| p.to_string()).unwrap_or_else(|_| "client".into());
                        let reply = conn.try_clone().ok();
                        serve(&mut std::io::BufReader::new(conn), reply, &who);
                        eprintln!("{}", serde_json::json!({"info": format!("{who} disconnected")}));
                    }
                }
            }
            let (m, cv) = &*shared;
            m.lock().expect("mailbox").closed = true;
            cv.notify_all();
            Ok(())
        })
    };
    let stdout = std::io::stdout();
    loop {
        let (job, dropped) = {
            let (m, cv) = &*shared;
            let mut mb = m.lock().expect("mailbox");
            while mb.slot.is_none() && !mb.closed {
                mb = cv.wait(mb).expect("mailbox");
            }
            let Some(job) = mb.slot.take() else { break };
            cv.notify_all();
            (job, mb.dropped)
        };
        let top: Vec<_> = ranked(&model, &enc.classes, enc.encode(&job.window.clip)?, a.top)?
            .into_iter()
            .map(|(c, p)| serde_json::json!({"class": c, "probability": p}))
            .collect();
        let out = serde_json::json!({
            "timestamp": job.window.last_timestamp,
            "window": [job.window.first_timestamp, job.window.last_timestamp],
            "top": top,
            "latency_ms": job.arrived.elapsed().as_secs_f64() * 1000.0,
            "dropped": dropped,
        })
        .to_string();
        writeln!(stdout.lock(), "{out}")?;
        if let Some(mut r) = job.reply {
            // A client that went away does not stop the server.
            let _ = writeln!(r, "{out}");
        }
    }
    reader.join().map_err(|_| anyhow::anyhow!("the reader thread panicked"))??;
    Ok(())
}

fn replay_cmd(a: ReplayArgs) -> Result<()> {
    use std::io::Write;
    let ds = open(&a.data)?;
    let i = ds.find_clip(&a.clip)?;
    let sel = match (&a.select, &a.run) {
        (Some(s), _) => s.parse::<Selection>().map_err(anyhow::Error::msg)?,
        (None, Some(run)) => training::load_run(run, tch::Device::Cpu)?.1.selection,
        (None, None) => *ds.selections().first().ok_or_else(|| anyhow::anyhow!("the dataset has no views"))?,
    };
    let keys: Vec<skelfuse_data::ViewKey> = ds
        .manifest
        .views
        .keys()
        .filter(|k| sel.reads(k))
        .copied()
        .collect();
    let views: Vec<_> = keys.iter().map(|k| (*k, &ds.clips[i].views[k])).collect();
    let fps = a.fps.unwrap_or(ds.manifest.fps as f64);
    let frames = ds.manifest.clips[i].frames;
    let t0 = Instant::now();
    let mut out = std::io::stdout().lock();
    for t in 0..frames {
        let ts = t as f64 / if fps > 0.0 { fps } else { ds.manifest.fps.max(1.0) as f64 };
        if fps > 0.0 {
            let due = std::time::Duration::from_secs_f64(t as f64 / fps);
            if let Some(wait) = due.checked_sub(t0.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        if writeln!(out, "{}", skelfuse_nn::stream::frame_line(&views, t, ts)).is_err() {
            break; // the reader went away
        }
        out.flush().ok();
    }
    Ok(())
}

fn bench_stream(a: BenchStreamArgs) -> Result<()> {
    use skelfuse_nn::model::{Arch, Model};
    let arch = Arch::parse(&a.arch)?;
    let fusion: Fusion = a.fusion.parse()?;
    let ds = synthetic_dataset(&SynthConfig { seed: 0, persons: 3, clips_per_class: 1, ..SynthConfig::default() })?;
    let mut cfg: TrainConfig = toml::from_str(include_str!("../../../configs/synthetic-small.toml")).expect("the built-in config parses");
    cfg.encoding.fusion = fusion.name().into();
    cfg.encoding.scale = match fusion {
        Fusion::Stacked { scale } => Some(scale),
        _ => None,
    };
    cfg.encoding.size = a.size;
    cfg.encoding.range = a.range.into();
    let enc = training::encoder_state(&cfg, &ds)?;
    tch::manual_seed(0);
    let model = Model::new(arch, enc.channels, enc.classes.len() as i64, fusion.image_names().len(), tch::Device::Cpu)?;
    let (t, input) = skelfuse_nn::bench::window_latency(&model, &enc, &ds, a.window, a.windows.max(1))?;
    if let Some(out) = &a.save {
        let vars: Vec<(String, tch::Tensor)> = model.vs.variables().into_iter().collect();
        let refs: Vec<(&str, &tch::Tensor)> = vars.iter().map(|(k, v)| (k.as_str(), v)).collect();
        tch::Tensor::write_safetensors(&refs, format!("{}.weights.safetensors", out.display()))?;
        let names: Vec<String> = (0..input.len()).map(|i| if input.len() == 1 { "input".into() } else { format!("input.{i}") }).collect();
        let refs: Vec<(&str, &tch::Tensor)> = names.iter().map(String::as_str).zip(input.iter()).collect();
        tch::Tensor::write_safetensors(&refs, format!("{}.input.safetensors", out.display()))?;
    }
    println!("{}", serde_json::to_string(&t)?);
    Ok(())
}

/// The command that trains (or resumes) one sweep run; `None` when it has finished.
fn sweep_run_command(exe: &Path, r: &skelfuse_nn::sweep::SweepRun, cfg_dir: &Path, run_dir: &Path) -> Result<Option<std::process::Command>> {
    let dir = run_dir.join(&r.id);
    if dir.join("results.json").exists() {
        return Ok(None);
    }
    let cfg_path = cfg_dir.join(format!("{}.toml", r.id));
    skelfuse_data::dataset::write_atomic(&cfg_path, toml::to_string_pretty(&r.config)?.as_bytes())?;
    let mut cmd = std::process::Command::new(exe);
    if dir.join("state.json").exists() {
        cmd.args(["train", "--quiet", "--resume"]).arg(&dir);
    } else {
        cmd.args(["train", "--quiet", "--config"]).arg(&cfg_path).arg("--out").arg(&dir);
    }
    Ok(Some(cmd))
}

fn sweep_cmd(a: SweepArgs) -> Result<()> {
    use skelfuse_nn::sweep::SweepConfig;
    if a.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let sweep = SweepConfig::from_toml(&a.config)?;
    let runs = sweep.expand(a.data.as_deref())?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("sweeps").join(&sweep.name));
    let (cfg_dir, run_dir) = (out.join("configs"), out.join("runs"));
    std::fs::create_dir_all(&cfg_dir).with_context(|| format!("creating {}", cfg_dir.display()))?;
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let exe = std::env::current_exe()?;
    if let Some(file) = &a.emit_slurm {
        let script = slurm_script(&a, &sweep.name, runs.len(), &exe, &out)?;
        skelfuse_data::dataset::write_atomic(file, script.as_bytes())?;
        println!("wrote {} ({} array tasks and a report job); submit with: bash {}", file.display(), runs.len(), file.display());
        return Ok(());
    }
    if let Some(i) = a.only {
        let r = runs.get(i).ok_or_else(|| anyhow::anyhow!("--only {i}: the sweep {} has {} runs (0..{})", sweep.name, runs.len(), runs.len().saturating_sub(1)))?;
        let Some(mut cmd) = sweep_run_command(&exe, r, &cfg_dir, &run_dir)? else {
            println!("{}: already finished", r.id);
            return Ok(());
        };
        let status = cmd.status().with_context(|| format!("starting run {}", r.id))?;
        return match status.code() {
            Some(0) => Ok(()),
            Some(3) => {
                println!("{}: diverged (recorded in its results.json)", r.id);
                Ok(())
            }
            other => bail!("run {} failed ({other:?})", r.id),
        };
    }
    let mut todo = Vec::new();
    for r in &runs {
        if let Some(cmd) = sweep_run_command(&exe, r, &cfg_dir, &run_dir)? {
            todo.push((r.id.clone(), cmd));
        }
    }
    let done = runs.len() - todo.len();
    eprintln!("sweep {}: {} runs, {done} already finished, {} to train with {} job(s) into {}", sweep.name, runs.len(), todo.len(), a.jobs, run_dir.display());
    let total = todo.len();
    let mut running: Vec<(String, std::process::Child)> = Vec::new();
    let mut failed = Vec::new();
    let mut finished = 0;
    let mut queue = todo.into_iter();
    loop {
        while running.len() < a.jobs {
            let Some((id, mut cmd)) = queue.next() else { break };
            let child = cmd.stdout(std::process::Stdio::null()).spawn().with_context(|| format!("starting run {id}"))?;
            running.push((id, child));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].1.try_wait()? {
                let (id, _) = running.remove(k);
                finished += 1;
                let what = match status.code() {
                    Some(0) => "ok".to_string(),
                    Some(3) => "diverged".to_string(),
                    other => {
                        failed.push(id.clone());
                        format!("failed ({other:?})")
                    }
                };
                eprintln!("[{finished}/{total}] {id}: {what}");
            } else {
                k += 1;
            }
        }
    }
    println!("sweep {}: {} runs in {}; report: skelfuse report --runs {} --out {}", sweep.name, runs.len(), run_dir.display(), run_dir.display(), out.join("report").display());
    if !failed.is_empty() {
        bail!("{} run(s) failed: {} (rerun the sweep to retry them)", failed.len(), failed.join(", "));
    }
    Ok(())
}

/// A bash script that, run on a login node, submits the sweep as a Slurm job array (task i runs
/// `skelfuse sweep --only i`) and a report job that depends on the whole array (`afterany`, so
/// diverged or failed runs still get reported). Paths are absolute; the jobs start in the
/// directory the script was emitted from, so relative paths of the configs keep their meaning.
fn slurm_script(a: &SweepArgs, name: &str, n: usize, exe: &Path, out: &Path) -> Result<String> {
    let abs = |p: &Path| -> Result<PathBuf> { std::path::absolute(p).with_context(|| format!("resolving {}", p.display())) };
    let q = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    let (cwd, config, out) = (std::env::current_dir()?, abs(&a.config)?, abs(out)?);
    let data = match &a.data {
        Some(d) => format!(" --data {}", q(&abs(d)?)),
        None => String::new(),
    };
    let mut s = format!(
        "#!/usr/bin/env bash\n\
         # Slurm job array for the skelfuse sweep '{name}': {n} runs, one per array task, then the report.\n\
         # Submit from a login node with `bash THIS_FILE`. Slurm passes the submitting shell's\n\
         # environment to the jobs (libtorch's LD_LIBRARY_PATH included: submit from `scripts/dev bash\n\
         # THIS_FILE` or a shell that can run skelfuse). Set SKELFUSE to use another binary path.\n\
         # A task skips a finished run and resumes an interrupted one, so resubmitting is safe.\n\
         #SBATCH --job-name=skelfuse-{name}\n\
         #SBATCH --output={out}/slurm/%x-%A_%a.out\n\
         #SBATCH --chdir={cwd}\n",
        out = out.display(),
        cwd = cwd.display()
    );
    for o in &a.sbatch {
        s += &format!("#SBATCH {o}\n");
    }
    s += &format!(
        "set -euo pipefail\n\
         SKELFUSE=${{SKELFUSE:-{exe}}}\n\
         case \"${{1:-submit}}\" in\n\
         \x20 submit)\n\
         \x20   mkdir -p {outq}/slurm\n\
         \x20   self=$(readlink -f \"$0\")\n\
         \x20   array=$(sbatch --parsable --array=0-{last} \"$self\" task)\n\
         \x20   report=$(sbatch --parsable --dependency=afterany:\"${{array%%;*}}\" --job-name=skelfuse-{name}-report --output={outq}/slurm/report-%j.out \"$self\" report)\n\
         \x20   echo \"submitted job array $array ({n} runs) and report job $report\"\n\
         \x20   ;;\n\
         \x20 task)\n\
         \x20   exec \"$SKELFUSE\" sweep --config {configq}{data} --out {outq} --only \"$SLURM_ARRAY_TASK_ID\"\n\
         \x20   ;;\n\
         \x20 report)\n\
         \x20   exec \"$SKELFUSE\" report --runs {outq}/runs --out {outq}/report\n\
         \x20   ;;\n\
         \x20 *)\n\
         \x20   echo \"usage: bash $0 [submit]\" >&2; exit 2\n\
         \x20   ;;\n\
         esac\n",
        exe = q(exe),
        outq = q(&out),
        configq = q(&config),
        last = n.saturating_sub(1),
    );
    Ok(s)
}

fn report_cmd(a: ReportArgs) -> Result<()> {
    use skelfuse_nn::sweep::{collect, table, table_markdown};
    let mut runs = Vec::new();
    for dir in &a.runs {
        let found = collect(dir)?;
        if found.is_empty() {
            bail!("{}: no run directory with a results.json", dir.display());
        }
        runs.extend(found);
    }
    let names: Vec<String> = a.runs.iter().map(|d| d.display().to_string()).collect();
    let files = report::write_report(&runs, &names.join(", "), &a.out)?;
    print!("{}", table_markdown(&table(&runs)));
    if !files.font {
        eprintln!("note: the PNGs were drawn without text (no system font); the SVGs have it");
    }
    println!("wrote {} files into {} (open {})", files.files.len(), a.out.display(), a.out.join("index.html").display());
    Ok(())
}

fn clip_list(a: &ImportArgs) -> Result<PathBuf> {
    a.clip_list.clone().ok_or_else(|| anyhow::anyhow!("--format {:?} needs --clip-list FILE", a.format))
}

fn demo(a: DemoArgs) -> Result<()> {
    let t_all = Instant::now();
    let cfg = synth_config(&a.params)?;
    let data_dir = a.out.join("dataset");
    make_synthetic(&data_dir, &cfg, true)?;
    // Read back what was written, as every later stage does.
    let ds = open(&data_dir)?;
    let s = summarize(&ds);
    let preview_dir = a.out.join("previews");
    std::fs::create_dir_all(&preview_dir).with_context(|| format!("creating {}", preview_dir.display()))?;
    // Preview clip: the first clip of the test split.
    let preview = ds.manifest.clips.iter().position(|c| c.split == "test").unwrap_or(0);
    println!("skelfuse demo: synthetic assembly dataset in {}", data_dir.display());
    println!("  {} clips, {} classes, {} persons, frames {}..{}", s.clips, s.classes.len(), s.persons.len(), s.frames.min, s.frames.max);
    for (split, persons) in &s.splits {
        println!("  {split:5} {:4} clips  persons {}", s.split_clips[split], persons.join(" "));
    }
    println!();
    println!("encoding every clip at {0}x{0} ({1} range), statistics fitted on train:", a.size, a.range.name());
    println!("  {:12} {:15} {:>22} {:>10} {:>10}", "fusion", "selection", "images (H x W x C)", "clips/s", "preview");
    for fusion in Fusion::all() {
        let ecfg = EncodeConfig::new(fusion, a.size, a.range.into())?;
        let sel = ds.default_selection(fusion.uses_hands())?;
        let stats = ds.stats(sel)?;
        let t0 = Instant::now();
        let mut shapes = String::new();
        let mut preview_images = Vec::new();
        for i in 0..ds.len() {
            let clip = ds.clip(i, sel)?;
            let images = encode(&clip, stats, &ecfg).with_context(|| format!("encoding clip {} with {fusion}", clip.id))?;
            if i == 0 {
                shapes = images.iter().map(|m| format!("{}x{}x{}", m.height, m.width, m.channels)).collect::<Vec<_>>().join(" ");
            }
            if i == preview {
                preview_images = images;
            }
        }
        let rate = ds.len() as f64 / t0.elapsed().as_secs_f64();
        let file = preview_dir.join(format!("{fusion}.png"));
        let written = write_pngs(&file, &preview_images, ecfg.range.max())?;
        let name = written.first().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        println!("  {:12} {:15} {:>22} {:>10.0} {:>10}", fusion.to_string(), sel.to_string(), shapes, rate, name);
    }
    println!();
    println!("previews of clip {} in {}", ds.manifest.clips[preview].id, preview_dir.display());
    if !a.no_train {
        demo_training(&a, &data_dir, &ds)?;
    }
    println!("done in {:.1}s", t_all.elapsed().as_secs_f64());
    Ok(())
}

/// Trains the demo config once with `body` and once with `stacked` fusion and prints the
/// test results side by side, with the per-class recall.
fn demo_training(a: &DemoArgs, data_dir: &Path, ds: &Dataset) -> Result<()> {
    let base = match &a.config {
        Some(path) => TrainConfig::from_toml(path)?,
        None => toml::from_str::<TrainConfig>(include_str!("../../../configs/synthetic-small.toml")).expect("the built-in config parses"),
    };
    let mut runs = Vec::new();
    for (fusion, scale) in [("body", None), ("stacked", base.encoding.scale.or(Some(4)))] {
        let mut cfg = base.clone();
        cfg.data.dir = data_dir.to_path_buf();
        cfg.encoding.fusion = fusion.into();
        cfg.encoding.scale = scale;
        cfg.data.select = None;
        if let Some(e) = a.epochs {
            cfg.optim.epochs = e;
        }
        cfg.name = format!("{}_{}", cfg.model.arch, if fusion == "body" { "body".to_string() } else { format!("stacked-s{}", scale.unwrap_or(4)) });
        let out = a.out.join("runs").join(&cfg.name);
        let _ = std::fs::remove_dir_all(&out);
        eprintln!("training {} ({} epochs, {}x{}) into {}", cfg.name, cfg.optim.epochs, cfg.encoding.size, cfg.encoding.size, out.display());
        let r = run_training(&cfg, &out, false, false)?;
        print_results(&out, &r);
        runs.push((cfg.name.clone(), r));
    }
    println!();
    println!("test results on the synthetic data (best validation epoch):");
    print!("  {:24}", "class");
    for (name, _) in &runs {
        print!(" {name:>22}");
    }
    println!();
    let row = |label: &str, f: &dyn Fn(&Results) -> Option<f64>| {
        print!("  {label:24}");
        for (_, r) in &runs {
            print!(" {:>22}", f(r).map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into()));
        }
        println!();
    };
    row("mAcc", &|r| r.test.as_ref().map(|t| t.macc));
    row("top-1", &|r| r.test.as_ref().map(|t| t.top1));
    for (k, c) in ds.manifest.classes.iter().enumerate() {
        row(&format!("  {c}"), &|r| r.test.as_ref().and_then(|t| t.per_class.as_ref()).and_then(|p| p[k]));
    }
    Ok(())
}
