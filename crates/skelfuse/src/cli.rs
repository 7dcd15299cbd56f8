//! Command-line arguments.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, Parser, Subcommand, ValueEnum};
use skelfuse_core::encode::{Fusion, ValueRange};
use skelfuse_data::Selection;
use skelfuse_nn::adam::AdamImpl;
use skelfuse_nn::compute::{MemoryFormat, Precision};
use skelfuse_nn::config::DeviceChoice;
use skelfuse_nn::init::InitRule;
use skelfuse_nn::model::Arch;
use std::path::PathBuf;

pub use skelfuse_data::import::cli::{layout_arg, rewrite_import_format, ImportArgs};

/// A parser that accepts exactly `names` (listed in `--help` and in the error for any other
/// value, exit status 2) and turns the name into its typed value through `FromStr`.
fn named<T>(names: &'static [&'static str]) -> impl TypedValueParser<Value = T>
where
    T: std::str::FromStr + Clone + Send + Sync + 'static,
    T::Err: std::fmt::Display,
{
    PossibleValuesParser::new(names).map(|s| s.parse::<T>().unwrap_or_else(|e| panic!("listed name {s:?} does not parse: {e}")))
}

fn fusion() -> impl TypedValueParser<Value = Fusion> {
    named(Fusion::NAMES)
}

fn selection() -> impl TypedValueParser<Value = Selection> {
    named(Selection::NAMES)
}

fn arch() -> impl TypedValueParser<Value = Arch> {
    named(Arch::NAMES)
}

fn device() -> impl TypedValueParser<Value = DeviceChoice> {
    named(DeviceChoice::NAMES)
}

fn adam_impl() -> impl TypedValueParser<Value = AdamImpl> {
    named(AdamImpl::NAMES)
}

fn precision() -> impl TypedValueParser<Value = Precision> {
    named(Precision::NAMES)
}

fn memory_format() -> impl TypedValueParser<Value = MemoryFormat> {
    named(MemoryFormat::NAMES)
}

/// skelfuse: skeleton-based action recognition for assembly work, fusing body and hand
/// skeletons into image encodings (Aganian et al., ICANN 2023).
#[derive(Debug, Parser)]
#[command(name = "skelfuse", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Generate the synthetic assembly dataset (the built-in default) into a dataset directory.
    Synth(SynthArgs),
    /// Print a dataset's clips, classes, persons, splits, frame counts and layouts.
    Inspect(InspectArgs),
    /// Encode one clip into model input image(s) with the training split's statistics.
    Encode(EncodeArgs),
    /// Import recordings in one of the field's formats into a dataset directory
    /// (`import FORMAT ...` or `import --format FORMAT ...`; `import FORMAT --help` lists that
    /// format's options).
    Import(ImportArgs),
    /// Estimate hand skeletons in frames with MediaPipe's palm and hand landmark models
    /// (scripts/hand-models.sh fetches them), around the body's wrists where a body is given.
    Hands(HandsArgs),
    /// Export a dataset to another toolkit's format (PYSKL / MMAction2 pickle).
    Export(ExportArgs),
    /// List the built-in joint layouts, or print one (or a layout file) as a layout TOML file
    /// to start a custom layout from.
    Layouts(LayoutsArgs),
    /// Run a model in eval mode on the tensor `input` of a safetensors file; writes `logits`.
    Forward(ForwardArgs),
    /// Train a model on a dataset (one TOML config per experiment); writes a run directory.
    /// Exits with status 3 when the run diverges.
    Train(TrainArgs),
    /// Evaluate a run's best model on a split of its dataset.
    Eval(EvalArgs),
    /// Predict one clip's class with a run's best model.
    Predict(PredictArgs),
    /// Run a grid of trainings (models x fusions x max LRs x seeds); resumable, --jobs at a time.
    Sweep(SweepArgs),
    /// Summarize a directory of runs: a Table-1-style table.md (and table.json).
    Report(ReportArgs),
    /// Recognize actions on a live stream of JSON-line frames (stdin, or TCP with --listen).
    Stream(StreamArgs),
    /// Write a stored clip as a JSON-lines frame stream (pipe it into `stream`).
    Replay(ReplayArgs),
    /// Time streaming predictions (encode + forward per window) of a freshly initialized model
    /// on synthetic data; prints JSON. With --save, also writes the model and the last input
    /// for a PyTorch reference run (bench/stream_latency.py).
    BenchStream(BenchStreamArgs),
    /// Time training steps of a model on random input (device check, benchmarks); prints JSON.
    BenchStep(BenchStepArgs),
    /// Time the input side of training on a dataset: encoding throughput, or one epoch's input
    /// pipeline without the model (bench/compare.py runs it beside the PyTorch reference); prints JSON.
    BenchPipeline(BenchPipelineArgs),
    /// The main job on the built-in default: generate the synthetic dataset, encode it with
    /// every fusion variant (preview PNGs), train with body and with stacked fusion, and print
    /// both test results side by side.
    Demo(DemoArgs),
}

/// What the synthetic dataset is made of.
#[derive(Debug, Args)]
pub struct SynthParams {
    /// Seed of everything random (motions, persons, noise, occlusion, split).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of persons (at least 3; 6 or more for useful splits).
    #[arg(long, default_value_t = 8)]
    pub persons: usize,
    /// Clips per class and person.
    #[arg(long, default_value_t = 6)]
    pub clips_per_class: usize,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output dataset directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub params: SynthParams,
    /// Replace a dataset already in --out.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Dataset directory.
    pub dir: PathBuf,
    /// Print one JSON object (clips, classes, persons, splits, layouts, ...).
    #[arg(long)]
    pub json: bool,
}

/// Output value range of the encoded images.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum RangeArg {
    /// 0-255 (ResNet).
    Byte,
    /// 0-1 (Swin).
    Unit,
}

impl RangeArg {
    pub fn name(self) -> &'static str {
        match self {
            RangeArg::Byte => "0-255",
            RangeArg::Unit => "0-1",
        }
    }
}

impl From<RangeArg> for ValueRange {
    fn from(r: RangeArg) -> Self {
        match r {
            RangeArg::Byte => ValueRange::Byte,
            RangeArg::Unit => ValueRange::Unit,
        }
    }
}

#[derive(Debug, Args)]
pub struct EncodeArgs {
    /// Dataset directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Clip id, or #N for the N-th clip (0-based).
    #[arg(long)]
    pub clip: String,
    /// Fusion variant; stacked-sN puts the hands below the body at N x 42 rows (stacked alone
    /// is stacked-s8, where each hand joint gets as many rows as a body joint at 256: 32 x 8).
    #[arg(long, value_parser = fusion())]
    pub fusion: Fusion,
    /// Hand scale s of a stacked fusion, 1..=8 (`--fusion stacked --scale 4` is
    /// `--fusion stacked-s4`).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=8))]
    pub scale: Option<u8>,
    /// Model input size N (images are N x N; stacked is (N + 42 s) x N).
    #[arg(long, default_value_t = 224)]
    pub size: usize,
    /// Which stored views to encode (default: 3D body where stored, hands of the same dims).
    #[arg(long, value_parser = selection())]
    pub select: Option<Selection>,
    /// Value range of the images.
    #[arg(long, value_enum, default_value_t = RangeArg::Byte)]
    pub range: RangeArg,
    /// Write the image(s) as PNG; multi variants write OUT-body.png, OUT-hands.png or
    /// OUT-body.png, OUT-left.png, OUT-right.png. 2-channel images get a zero blue channel.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Write the image(s) as float32 tensors `[C, H, W]` to a safetensors file (named `image`;
    /// `body`, `hands`; or `body`, `left`, `right`), the values exactly as the model receives
    /// them (no PNG rounding).
    #[arg(long, value_name = "FILE.safetensors")]
    pub save: Option<PathBuf>,
    /// Print {"images": [{"channels", "height", "width"}, ...]} as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output directory: the dataset goes to OUT/dataset (replaced), previews to OUT/previews.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    #[command(flatten)]
    pub params: SynthParams,
    /// Model input size N of the encoding preview.
    #[arg(long, default_value_t = 224)]
    pub size: usize,
    #[arg(long, value_enum, default_value_t = RangeArg::Byte)]
    pub range: RangeArg,
    /// Training config of the two demo runs (body and stacked fusion); default: the built-in
    /// copy of configs/synthetic-small.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Epochs of each demo run (default: the config's).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Skip training (only generate and encode).
    #[arg(long)]
    pub no_train: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HandModelArg {
    Full,
    Lite,
}

impl HandModelArg {
    pub fn name(self) -> &'static str {
        match self {
            HandModelArg::Full => "full",
            HandModelArg::Lite => "lite",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HandRuntimeArg {
    /// ONNX Runtime where this build has it and ORT_DYLIB_PATH names a loadable library, else
    /// tract.
    Auto,
    Tract,
    Ort,
}

impl HandRuntimeArg {
    pub fn name(self) -> &'static str {
        match self {
            HandRuntimeArg::Auto => "auto",
            HandRuntimeArg::Tract => "tract",
            HandRuntimeArg::Ort => "ort",
        }
    }
}

#[derive(Debug, Args)]
pub struct HandsArgs {
    /// Frames of one recording: a folder of images (PNG/JPEG, in name order) or a video file
    /// (decoded with ffmpeg, which must be installed, and streamed: no frame stored on disk).
    #[arg(long, required_unless_present = "videos", conflicts_with = "videos")]
    pub frames: Option<PathBuf>,
    /// Many recordings: a folder of videos and/or frame folders, or a text file listing them
    /// (one path per line, relative to the file's folder). Each gets OUT/<name>.jsonl, written
    /// whole when the recording is done; recordings whose output exists are skipped, so a
    /// killed run continues where it stopped.
    #[arg(long, value_name = "DIR|LIST")]
    pub videos: Option<PathBuf>,
    /// Body skeletons, one JSON object per line and frame:
    /// {"left": [x, y], "right": [x, y], "left_3d": [x, y, z], "right_3d": [x, y, z], "unit": "mm"}
    /// (wrists in pixels of the frame; optional 3D wrists, unit "m" or "mm", to move the world
    /// landmarks into the body's frame; null for a missing joint). Or DATASET_DIR#CLIP_ID: the
    /// wrists of a dataset clip's body_2d (and body_3d) view. With --videos: a folder of
    /// <name>.jsonl body files, or a dataset directory (the wrists of its clips, by recording
    /// and frame; frames no clip covers are not searched). Without it, every whole frame is
    /// searched and the model's handedness gives the side.
    #[arg(long)]
    pub body: Option<String>,
    /// Output: a JSON-lines file (one object per frame) with --frames, a folder with --videos.
    #[arg(long)]
    pub out: PathBuf,
    /// Frames processed at the same time (0: one per core); the output is in frame order.
    /// With tracking, frame files are decoded ahead on these threads (a video by ffmpeg) and
    /// estimated in order.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Track hands from frame to frame as MediaPipe's video mode does: each hand is looked for
    /// where its landmarks were in the previous frame, and palms are detected only while fewer
    /// than two hands are tracked. Default: on for video files, off for folders of images
    /// (pass it for a folder of consecutive frames).
    #[arg(long, conflicts_with = "no_tracking")]
    pub tracking: bool,
    /// Detect palms in every frame on its own (MediaPipe's static image mode), also for videos.
    #[arg(long)]
    pub no_tracking: bool,
    /// With --videos: process only recording INDEX (0-based, in list order); what one task of
    /// the Slurm job array does.
    #[arg(long, value_name = "INDEX", requires = "videos", conflicts_with = "emit_slurm")]
    pub only: Option<usize>,
    /// With --videos: write a Slurm job-array script to FILE (one task per recording, with this
    /// command's options) instead of estimating. Submit it with `bash FILE`.
    #[arg(long, value_name = "FILE", requires = "videos")]
    pub emit_slurm: Option<PathBuf>,
    /// Extra `#SBATCH` option for the emitted script, e.g. `--sbatch=--time=04:00:00`
    /// (repeatable).
    #[arg(long, value_name = "OPTION", allow_hyphen_values = true, requires = "emit_slurm")]
    pub sbatch: Vec<String>,
    /// With --videos: a recording with a corrupt frame or video (or a missing body file) is
    /// reported with its name and frame and skipped; the others go on.
    #[arg(long, requires = "videos")]
    pub skip_bad: bool,
    /// With --videos: recordings estimated at the same time (0: one per core where recordings
    /// are tracked, whose frames go one after another, else 1, since static frames are already
    /// in flight --threads at a time). With at least one per core, each recording runs its
    /// models one after the other (below that, a recording's independent model runs go side by
    /// side). Each recording's output is the same at any value.
    #[arg(long, value_name = "N", default_value_t = 0, requires = "videos")]
    pub recordings: usize,
    /// Side in pixels of the square patch searched around each body wrist.
    #[arg(long, default_value_t = skelfuse_hands::estimator::DEFAULT_CROP)]
    pub crop: u32,
    /// Farthest a hand's wrist may be from the body's wrist, in pixels, to be kept.
    #[arg(long, default_value_t = skelfuse_hands::estimator::DEFAULT_MAX_DIST)]
    pub max_dist: f32,
    #[arg(long, value_enum, default_value_t = HandModelArg::Full)]
    pub model: HandModelArg,
    /// Folder of the converted models (default: $SKELFUSE_HAND_MODELS, else ~/.cache/skelfuse/hand-models).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Inference library: tract (pure Rust) or ort (ONNX Runtime, about 2x faster; needs
    /// ORT_DYLIB_PATH naming libonnxruntime.so, e.g. from the PyPI onnxruntime wheel's
    /// onnxruntime/capi/, and a build with the default feature `ort`); auto takes ort where it
    /// loads, else tract.
    #[arg(long, value_enum, default_value_t = HandRuntimeArg::Auto)]
    pub runtime: HandRuntimeArg,
    /// The frames are mirrored (selfie camera): keep MediaPipe's handedness labels.
    #[arg(long)]
    pub mirrored: bool,
    /// Do not fill a missing hand from the most recent earlier frame.
    #[arg(long)]
    pub no_fill: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct LayoutsArgs {
    /// Print this layout (a built-in name, or a layout TOML file to check) as a layout TOML file.
    #[arg(long, value_parser = layout_arg)]
    pub show: Option<skelfuse_core::LayoutId>,
}

/// Formats `export` writes.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ExportFormatArg {
    /// PYSKL / MMAction2 annotation pickle (keypoint 1 x T x V x C float32, keypoint_score).
    Pyskl,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Output format.
    #[arg(long, value_enum, default_value_t = ExportFormatArg::Pyskl)]
    pub format: ExportFormatArg,
    /// Dataset directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Output file (the class names go to OUT.classes.txt beside it).
    #[arg(long)]
    pub out: PathBuf,
    /// Which body view to write (default: 3D where stored).
    #[arg(long, value_parser = named::<Selection>(&["body3d", "body2d"]))]
    pub select: Option<Selection>,
}

#[derive(Debug, Args)]
pub struct ForwardArgs {
    /// Architecture.
    #[arg(long, value_parser = arch())]
    pub arch: Arch,
    /// torchvision / timm state dict as safetensors (the head size is taken from it).
    #[arg(long)]
    pub weights: PathBuf,
    /// safetensors file with a tensor `input` [batch, C, H, W] (C = 2 or 3).
    #[arg(long)]
    pub input: PathBuf,
    /// Output safetensors file; gets a tensor `logits` [batch, classes].
    #[arg(long)]
    pub output: PathBuf,
    /// Fusion variant the input was encoded with (multi2/multi3 need one input per image:
    /// `input.0`, `input.1`, ...).
    #[arg(long, value_parser = fusion(), default_value = "body")]
    pub fusion: Fusion,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Experiment config (TOML), e.g. configs/synthetic-small.toml. Not needed with --resume.
    #[arg(long, required_unless_present = "resume")]
    pub config: Option<PathBuf>,
    /// Run directory to write (default: runs/<config name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Dataset directory (overrides data.dir).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Epochs (overrides optim.epochs).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Maximum learning rate of the one-cycle schedule (overrides optim.schedule.max_lr).
    #[arg(long)]
    pub max_lr: Option<f64>,
    /// Stop after N optimizer steps, then validate, test and write the results (overrides
    /// optim.max_steps; the schedule keeps its full length). For smoke runs and benchmarks.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_steps: Option<u64>,
    /// Seed (overrides seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Device (overrides device): cuda needs a libtorch that sees a GPU, auto takes it where
    /// present.
    #[arg(long, value_parser = device())]
    pub device: Option<DeviceChoice>,
    /// Precision of the forward pass (overrides precision): bf16 autocasts it to bfloat16 and
    /// needs a device with native bfloat16 (a GPU of compute capability 8.0+, or a CPU with
    /// AVX512-BF16 / AMX-BF16).
    #[arg(long, value_parser = precision())]
    pub precision: Option<Precision>,
    /// Memory format of images and convolution weights (overrides memory_format).
    #[arg(long, value_parser = memory_format())]
    pub memory_format: Option<MemoryFormat>,
    /// How fresh weights are drawn (overrides model.init): pytorch (torchvision's / timm's
    /// rules, the default) or tch (tch's layer defaults).
    #[arg(long, value_parser = named::<InitRule>(InitRule::NAMES))]
    pub init: Option<InitRule>,
    /// Continue the run in this directory from its last finished epoch.
    #[arg(long, conflicts_with_all = ["config", "out", "data", "epochs", "max_lr", "max_steps", "seed", "precision", "memory_format", "init"])]
    pub resume: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Split to evaluate.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Dataset directory (default: the run's data.dir).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Print the metrics as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Dataset directory holding the clip.
    #[arg(long)]
    pub data: PathBuf,
    /// Clip id, or #N.
    #[arg(long)]
    pub clip: String,
    /// How many classes to list.
    #[arg(long, default_value_t = 3)]
    pub top: usize,
    /// Predict on frames START.. of the clip only (a window, as `stream` sees it).
    #[arg(long)]
    pub start: Option<usize>,
    /// Number of frames of that window (default: to the end of the clip).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct StreamArgs {
    /// Run directory (its best model, selection and normalization are used).
    #[arg(long)]
    pub run: PathBuf,
    /// Frames per window.
    #[arg(long, default_value_t = 48)]
    pub window: usize,
    /// Predict every K frames.
    #[arg(long, default_value_t = 8)]
    pub stride: usize,
    /// Listen on a TCP address (e.g. 127.0.0.1:7878) instead of reading stdin; several clients
    /// at once, each with its own window; predictions go to stdout and back to the client. An
    /// address other machines can reach needs --token-file.
    #[arg(long)]
    pub listen: Option<String>,
    /// Clients served at once over TCP; one more is refused with a line saying so.
    #[arg(long, default_value_t = 4)]
    pub max_clients: usize,
    /// Seconds a TCP client may send nothing before it is disconnected.
    #[arg(long, default_value_t = 60.0)]
    pub idle_timeout: f64,
    /// Longest frame line accepted, in bytes; a longer one is reported and skipped without
    /// being held in memory (stdin and TCP).
    #[arg(long, default_value_t = 1 << 20)]
    pub max_line_bytes: usize,
    /// A file holding the token that a TCP client's first line must carry (the token itself or
    /// {"token": "..."}); required for a non-loopback --listen.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Also serve a live view on this loopback address (e.g. 127.0.0.1:8080): a page with the
    /// current skeletons, the top classes and latency, updated from every stream received.
    #[arg(long)]
    pub http: Option<String>,
    /// With --http and stdin input: seconds to keep the live view up after the input ends.
    #[arg(long, requires = "http")]
    pub http_linger: Option<f64>,
    /// Classes per prediction.
    #[arg(long, default_value_t = 3)]
    pub top: usize,
    /// Predict every window even when frames arrive faster than the model runs (reading waits);
    /// by default a window not yet predicted is replaced by the newer one (dropped, counted).
    #[arg(long)]
    pub no_drop: bool,
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Dataset directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Clip id or #N.
    #[arg(long)]
    pub clip: String,
    /// Frames per second to pace the output at (0: as fast as possible; default: the dataset's).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Views to write (default: the views of --run, else the dataset's first selection).
    #[arg(long, value_parser = selection())]
    pub select: Option<Selection>,
    /// Take the views from this run's selection.
    #[arg(long)]
    pub run: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct BenchStepArgs {
    #[arg(long, value_parser = arch())]
    pub arch: Arch,
    /// Input height and width.
    #[arg(long, default_value_t = 224)]
    pub size: i64,
    /// Input height if not square (e.g. a stacked image).
    #[arg(long)]
    pub height: Option<i64>,
    #[arg(long, default_value_t = 8)]
    pub batch: i64,
    #[arg(long, default_value_t = 3)]
    pub channels: i64,
    /// Images per sample (2 or 3: multi-image Swin).
    #[arg(long, default_value_t = 1)]
    pub images: usize,
    /// Timed steps (after one warm-up step).
    #[arg(long, default_value_t = 5)]
    pub steps: usize,
    #[arg(long, value_parser = device(), default_value = "auto")]
    pub device: DeviceChoice,
    /// The Adam step: one fused libtorch call, or tch ops per parameter tensor.
    #[arg(long, value_parser = adam_impl(), default_value = "fused")]
    pub adam: AdamImpl,
    /// Precision of the forward pass (bf16: autocast, where the device has native bfloat16).
    #[arg(long, value_parser = precision(), default_value = "fp32")]
    pub precision: Precision,
    /// Memory format of the input and the convolution weights.
    #[arg(long, value_parser = memory_format(), default_value = "contiguous")]
    pub memory_format: MemoryFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PipelineTask {
    /// Clips/s of encoding the training split, clip by clip on one thread (dataset loaded first).
    Encode,
    /// One epoch's input pipeline: open the dataset, encode the training split, shuffle, batch.
    Input,
}

#[derive(Debug, Args)]
pub struct BenchPipelineArgs {
    #[arg(long, value_enum)]
    pub task: PipelineTask,
    /// Dataset directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Fusion variant.
    #[arg(long, value_parser = fusion(), default_value = "body")]
    pub fusion: Fusion,
    /// Model input size.
    #[arg(long, default_value_t = 224)]
    pub size: usize,
    #[arg(long, value_enum, default_value_t = RangeArg::Byte)]
    pub range: RangeArg,
    /// Views to encode (default: the dataset's default for the fusion).
    #[arg(long, value_parser = selection())]
    pub select: Option<Selection>,
    /// Batch size (input task).
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Encoding threads of the input task (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Timed passes (median reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
}

#[derive(Debug, Args)]
pub struct BenchStreamArgs {
    #[arg(long, value_parser = arch())]
    pub arch: Arch,
    /// Model input size.
    #[arg(long, default_value_t = 224)]
    pub size: usize,
    /// Fusion variant.
    #[arg(long, value_parser = fusion(), default_value = "body")]
    pub fusion: Fusion,
    /// Frames per window.
    #[arg(long, default_value_t = 48)]
    pub window: usize,
    /// Timed windows (after one warm-up).
    #[arg(long, default_value_t = 30)]
    pub windows: usize,
    /// Value range (byte for ResNet, unit for Swin).
    #[arg(long, value_enum, default_value_t = RangeArg::Byte)]
    pub range: RangeArg,
    /// Write OUT.weights.safetensors (the model, torchvision/timm names) and OUT.input.safetensors.
    #[arg(long)]
    pub save: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Sweep config (TOML), e.g. configs/sweep-synthetic-small.toml.
    #[arg(long)]
    pub config: PathBuf,
    /// Dataset directory (overrides the sweep's and the base config's).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Output directory: OUT/configs/<run>.toml and OUT/runs/<run>/ (default: sweeps/<name>).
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

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Directory holding run directories (a sweep's OUT/runs); repeat it to report several
    /// sweeps together (e.g. a body-only sweep beside a fusion sweep of the same data).
    #[arg(long, required = true)]
    pub runs: Vec<PathBuf>,
    /// Output directory: table.md, table.json, box plots, learning curves, confusion heatmaps
    /// (PNG and SVG) and index.html that shows them.
    #[arg(long)]
    pub out: PathBuf,
}
