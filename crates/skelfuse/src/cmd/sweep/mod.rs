//! `skelfuse sweep`: a grid of trainings, as a pool of `skelfuse train` processes on one
//! machine, one run (`--only`), or a Slurm job-array script (`--emit-slurm`).

use super::train::EXIT_DIVERGED;
use anyhow::{bail, Context, Result};
use clap::Args;
use skelfuse_nn::run::dir::RunDir;
use skelfuse_nn::train::sweep::{SweepConfig, SweepRun};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Sweep config (TOML), e.g. configs/sweep-synthetic-small.toml.
    #[arg(long)]
    pub config: PathBuf,
    /// Dataset directory (overrides the sweep's and the base config's).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Output directory: OUT/configs/RUN.toml and OUT/runs/RUN/ (default: sweeps/NAME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Runs trained at the same time (separate processes).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Train only run number INDEX (0-based, in the order the sweep lists them); what one
    /// task of a Slurm job array does. A diverged run exits 0 (it is recorded as diverged).
    #[arg(long, value_name = "INDEX", conflicts_with = "emit_slurm")]
    pub only: Option<usize>,
    /// Write a Slurm job-array script to FILE instead of training: one array task per run and a
    /// report job after them all. Submit it with `bash FILE` from a login node.
    #[arg(long, value_name = "FILE")]
    pub emit_slurm: Option<PathBuf>,
    /// Extra `#SBATCH` option for the emitted script, e.g. `--sbatch=--gres=gpu:1`,
    /// `--sbatch=--partition=gpu`, `--sbatch=--time=04:00:00` (repeatable).
    #[arg(long, value_name = "OPTION", allow_hyphen_values = true, requires = "emit_slurm")]
    pub sbatch: Vec<String>,
}

/// The command that trains (or resumes) one sweep run; `None` when it has finished.
fn run_command(exe: &Path, r: &SweepRun, cfg_dir: &Path, run_dir: &Path) -> Result<Option<Command>> {
    let rd = RunDir::new(run_dir.join(&r.id));
    if rd.results().exists() {
        return Ok(None);
    }
    let cfg_path = cfg_dir.join(format!("{}.toml", r.id));
    super::write_atomic(&cfg_path, toml::to_string_pretty(&r.config)?.as_bytes())?;
    let mut cmd = Command::new(exe);
    if rd.state().exists() {
        cmd.args(["train", "--quiet", "--resume"]).arg(rd.dir());
    } else {
        cmd.args(["train", "--quiet", "--config"]).arg(&cfg_path).arg("--out").arg(rd.dir());
    }
    Ok(Some(cmd))
}

/// Fetches each named starting weights (`hf-hub:`, URLs) once, before any run starts: parallel
/// runs and Slurm tasks then read the cache (on a cluster, one the nodes share: HF_HOME,
/// TORCH_HOME).
fn fetch_weights(runs: &[skelfuse_nn::train::sweep::SweepRun]) -> Result<()> {
    let mut seen = std::collections::BTreeSet::new();
    for r in runs {
        let (weights, arch) = (&r.config.model.weights, r.config.model.arch);
        if let Some(w) = weights {
            if seen.insert((w.clone(), arch.name())) {
                skelfuse_nn::models::hub::resolve(w, arch).with_context(|| format!("run {}: weights {w}", r.id))?;
            }
        }
    }
    Ok(())
}

pub fn run(a: SweepArgs) -> Result<()> {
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
    if a.only.is_none() {
        fetch_weights(&runs)?;
    }
    if let Some(file) = &a.emit_slurm {
        let script = slurm_script(&a, &sweep.name, runs.len(), &exe, &out)?;
        super::write_atomic(file, script.as_bytes())?;
        println!("wrote {} ({} array tasks and a report job); submit with: bash {}", file.display(), runs.len(), file.display());
        return Ok(());
    }
    if let Some(i) = a.only {
        let r =
            runs.get(i).ok_or_else(|| anyhow::anyhow!("--only {i}: the sweep {} has {} runs (0..{})", sweep.name, runs.len(), runs.len().saturating_sub(1)))?;
        let Some(mut cmd) = run_command(&exe, r, &cfg_dir, &run_dir)? else {
            println!("{}: already finished", r.id);
            return Ok(());
        };
        let status = cmd.status().with_context(|| format!("starting run {}", r.id))?;
        return match status.code() {
            Some(0) => Ok(()),
            Some(c) if c == i32::from(EXIT_DIVERGED) => {
                println!("{}: diverged (recorded in its results.json)", r.id);
                Ok(())
            }
            other => bail!("run {} failed ({other:?})", r.id),
        };
    }
    let mut todo = Vec::new();
    for r in &runs {
        if let Some(cmd) = run_command(&exe, r, &cfg_dir, &run_dir)? {
            todo.push((r.id.clone(), cmd));
        }
    }
    let done = runs.len() - todo.len();
    eprintln!("sweep {}: {} runs, {done} already finished, {} to train with {} job(s) into {}", sweep.name, runs.len(), todo.len(), a.jobs, run_dir.display());
    let failed = run_pool(todo, a.jobs)?;
    println!(
        "sweep {}: {} runs in {}; report: skelfuse report --runs {} --out {}",
        sweep.name,
        runs.len(),
        run_dir.display(),
        run_dir.display(),
        out.join("report").display()
    );
    if !failed.is_empty() {
        bail!("{} run(s) failed: {} (rerun the sweep to retry them)", failed.len(), failed.join(", "));
    }
    Ok(())
}

/// Runs the commands `jobs` at a time, reporting each end on stderr; returns the ids of the
/// runs that failed (a diverged run is not a failure).
fn run_pool(todo: Vec<(String, Command)>, jobs: usize) -> Result<Vec<String>> {
    let total = todo.len();
    let mut running: Vec<(String, Child)> = Vec::new();
    let mut failed = Vec::new();
    let mut finished = 0;
    let mut queue = todo.into_iter();
    loop {
        while running.len() < jobs {
            let Some((id, mut cmd)) = queue.next() else { break };
            let child = cmd.stdout(Stdio::null()).spawn().with_context(|| format!("starting run {id}"))?;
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
                    Some(c) if c == i32::from(EXIT_DIVERGED) => "diverged".to_string(),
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
    Ok(failed)
}

/// The Slurm script of `slurm.sh` beside this file, filled in: run on a login node, it
/// submits the sweep as a job array (task i runs `skelfuse sweep --only i`) and a report job
/// that depends on the whole array (`afterany`, so diverged or failed runs still get
/// reported). Paths are absolute; the jobs start in the directory the script was emitted
/// from, so relative paths of the configs keep their meaning.
fn slurm_script(a: &SweepArgs, name: &str, n: usize, exe: &Path, out: &Path) -> Result<String> {
    let abs = |p: &Path| -> Result<PathBuf> { std::path::absolute(p).with_context(|| format!("resolving {}", p.display())) };
    let q = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    let (cwd, config, out) = (std::env::current_dir()?, abs(&a.config)?, abs(out)?);
    let data = match &a.data {
        Some(d) => format!(" --data {}", q(&abs(d)?)),
        None => String::new(),
    };
    let options: String = a.sbatch.iter().map(|o| format!("#SBATCH {o}\n")).collect();
    Ok(include_str!("slurm.sh")
        .replace("@SBATCH_OPTIONS@", &options)
        .replace("@NAME@", name)
        .replace("@RUNS@", &n.to_string())
        .replace("@LAST@", &n.saturating_sub(1).to_string())
        .replace("@OUT_Q@", &q(&out))
        .replace("@OUT@", &out.display().to_string())
        .replace("@CWD@", &cwd.display().to_string())
        .replace("@EXE_Q@", &q(exe))
        .replace("@CONFIG_Q@", &q(&config))
        .replace("@DATA@", &data))
}
