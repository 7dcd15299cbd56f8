//! What the estimation commands (`hands`, `pose`, `holistic`) share on the command line: a set
//! of recordings (`--videos`) estimated into one output file each, resumable, a few recordings
//! in flight, one progress bar, `--skip-bad`, and the Slurm job array that runs one recording
//! per task (`--emit-slurm`, template `recordings_slurm.sh`). The library's
//! `skelfuse_hands::recordings` does the work.

use anyhow::{Context, Result};
use skelfuse_hands::recordings::{frame_count, list, run_set};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A progress bar over `len` frames for `command` (hidden with `quiet`).
pub fn bar(command: &str, quiet: bool, len: u64) -> indicatif::ProgressBar {
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(len) };
    let template = format!("{command} [{{bar:30}}] {{pos}}/{{len}} frames  {{per_sec}}  ETA {{eta}}  {{msg}}");
    bar.set_style(indicatif::ProgressStyle::with_template(&template).expect("template").progress_chars("=> "));
    bar
}

/// A set of recordings to estimate, as the command line gives it.
pub struct Set<'a> {
    /// The subcommand (`hands`, `pose`, `holistic`): the Slurm tasks run it.
    pub command: &'static str,
    pub videos: &'a Path,
    pub out: &'a Path,
    pub only: Option<usize>,
    pub emit_slurm: Option<&'a Path>,
    pub sbatch: &'a [String],
    /// The command's own options, as the Slurm tasks pass them (each with a leading space).
    pub slurm_options: String,
    pub skip_bad: bool,
    pub quiet: bool,
}

/// The recordings [`Set::run`] estimates.
pub struct Plan {
    pub todo: Vec<(String, PathBuf)>,
    /// Chosen recordings that had their output already.
    pub before: usize,
}

/// What [`Set::run`] did.
pub struct Done {
    /// Chosen recordings with their output (now or before).
    pub recordings: usize,
    pub now: usize,
    pub before: usize,
    pub frames: usize,
    pub seconds: f64,
    /// `name: error` of each skipped recording.
    pub skipped: Vec<String>,
}

impl Set<'_> {
    /// The output of recording `name`.
    pub fn output(&self, name: &str) -> PathBuf {
        self.out.join(format!("{name}.jsonl"))
    }

    /// The recordings to estimate: the chosen ones (all, or `--only`'s) without output. With
    /// `--emit-slurm`, writes the job-array script instead and returns None.
    pub fn plan(&self) -> Result<Option<Plan>> {
        let all = list(self.videos)?;
        if let Some(file) = self.emit_slurm {
            let script = self.slurm_script(all.len())?;
            super::write_atomic(file, script.as_bytes())?;
            println!("wrote {} ({} array tasks, one per recording); submit with: bash {}", file.display(), all.len(), file.display());
            return Ok(None);
        }
        let chosen: Vec<&(String, PathBuf)> = match self.only {
            Some(i) => vec![all
                .get(i)
                .with_context(|| format!("--only {i}: {} lists {} recordings (0..{})", self.videos.display(), all.len(), all.len().saturating_sub(1)))?],
            None => all.iter().collect(),
        };
        std::fs::create_dir_all(self.out).with_context(|| format!("creating {}", self.out.display()))?;
        let todo: Vec<(String, PathBuf)> = chosen.iter().filter(|(name, _)| !self.output(name).exists()).map(|r| (*r).clone()).collect();
        let before = chosen.len() - todo.len();
        if before > 0 {
            eprintln!("{before} of {} recordings already have their output in {}; skipping them", chosen.len(), self.out.display());
        }
        Ok(Some(Plan { todo, before }))
    }

    /// Estimates `plan`'s recordings, `in_flight` at a time, each by `one(name, path, bar)`,
    /// which writes its output whole (to [`Self::output`]) and returns its frame count.
    pub fn run(&self, plan: Plan, in_flight: usize, one: impl Fn(&str, &Path, &indicatif::ProgressBar) -> Result<usize> + Sync) -> Result<Done> {
        let Plan { todo, before } = plan;
        let total: u64 = todo.iter().filter_map(|(_, p)| frame_count(p)).sum();
        let bar = bar(self.command, self.quiet, total);
        let t0 = Instant::now();
        let outcome = run_set(
            &todo,
            in_flight,
            self.skip_bad,
            |k, name| bar.set_message(format!("recording {}/{}: {name}", k + 1, todo.len())),
            |name, e: &anyhow::Error| bar.println(format!("skipped {name}: {e:#}")),
            |name, path| one(name, path, &bar),
        );
        bar.finish_and_clear();
        let mut failures = outcome.failures;
        if !self.skip_bad {
            if let Some((k, e)) = failures.drain(..).next() {
                let (name, path) = &todo[k];
                return Err(e.context(format!("{name} ({}); finished recordings are kept, run again to go on, or pass --skip-bad", path.display())));
            }
        }
        let skipped: Vec<String> = failures.iter().map(|(k, e)| format!("{}: {e:#}", todo[*k].0)).collect();
        Ok(Done {
            recordings: before + todo.len() - skipped.len(),
            now: todo.len() - skipped.len(),
            before,
            frames: outcome.frames,
            seconds: t0.elapsed().as_secs_f64(),
            skipped,
        })
    }

    /// Prints the summary line (`what` says how the frames were estimated) and the skipped
    /// recordings.
    pub fn report(&self, done: &Done, what: &str) {
        println!(
            "{}: {} recordings done ({} now, {} before), {} frames at {:.1} frames/s ({what})",
            self.out.display(),
            done.recordings,
            done.now,
            done.before,
            done.frames,
            done.frames as f64 / done.seconds.max(1e-9),
        );
        if !done.skipped.is_empty() {
            println!("skipped {} bad recording(s) (no output written; the others are unaffected):", done.skipped.len());
            for s in &done.skipped {
                println!("  {s}");
            }
        }
    }

    /// The Slurm job-array script: task i runs `skelfuse COMMAND --videos ... --only i` with this
    /// run's options; paths absolute.
    fn slurm_script(&self, n: usize) -> Result<String> {
        let abs = |p: &Path| -> Result<PathBuf> { std::path::absolute(p).with_context(|| format!("resolving {}", p.display())) };
        let exe = std::env::current_exe().context("locating the skelfuse binary")?;
        let out = abs(self.out)?;
        let options: String = self.sbatch.iter().map(|o| format!("#SBATCH {o}\n")).collect();
        Ok(include_str!("recordings_slurm.sh")
            .replace("@COMMAND@", self.command)
            .replace("@SBATCH_OPTIONS@", &options)
            .replace("@RECORDINGS@", &n.to_string())
            .replace("@LAST@", &n.saturating_sub(1).to_string())
            .replace("@OUT_Q@", &quote(&out.display().to_string()))
            .replace("@OUT@", &out.display().to_string())
            .replace("@CWD@", &std::env::current_dir()?.display().to_string())
            .replace("@EXE_Q@", &quote(&abs(&exe)?.display().to_string()))
            .replace("@VIDEOS_Q@", &quote(&abs(self.videos)?.display().to_string()))
            .replace("@OPTIONS@", &self.slurm_options))
    }
}

/// `s` quoted for a POSIX shell.
pub fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// `p` made absolute and quoted for a POSIX shell.
pub fn quote_path(p: &Path) -> Result<String> {
    Ok(quote(&std::path::absolute(p).with_context(|| format!("resolving {}", p.display()))?.display().to_string()))
}
