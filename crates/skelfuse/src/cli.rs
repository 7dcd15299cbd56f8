//! The top-level parser (`Cli`, `Command`) and the value parsers and value types that several
//! commands share; each command's own flags are its `Args` in `cmd/<command>.rs`.

use crate::cmd;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand, ValueEnum};
use skelfuse_core::encode::{Fusion, ValueRange};
use skelfuse_data::Selection;
#[cfg(feature = "torch")]
use skelfuse_nn::models::settings::{AdamImpl, Arch, MemoryFormat, Precision};
use skelfuse_nn::run::config::DeviceChoice;

pub use skelfuse_data::import::cli::{layout_arg, rewrite_import_format};

/// A parser that accepts exactly `names` (listed in `--help` and in the error for any other
/// value, exit status 2) and turns the name into its typed value through `FromStr`.
pub(crate) fn named<T>(names: &'static [&'static str]) -> impl TypedValueParser<Value = T>
where
    T: std::str::FromStr + Clone + Send + Sync + 'static,
    T::Err: std::fmt::Display,
{
    PossibleValuesParser::new(names).map(|s| s.parse::<T>().unwrap_or_else(|e| panic!("listed name {s:?} does not parse: {e}")))
}

pub(crate) fn fusion() -> impl TypedValueParser<Value = Fusion> {
    named(Fusion::NAMES)
}

pub(crate) fn selection() -> impl TypedValueParser<Value = Selection> {
    named(Selection::NAMES)
}

#[cfg(feature = "torch")]
pub(crate) fn arch() -> impl TypedValueParser<Value = Arch> {
    named(Arch::NAMES)
}

/// An image model or a graph model (`forward`, `bench-step`).
#[cfg(feature = "torch")]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyArch {
    Image(Arch),
    Graph(skelfuse_nn::models::gcn::GraphArch),
}

/// The image models' and the graph models' names.
#[cfg(feature = "torch")]
pub(crate) fn any_arch() -> impl TypedValueParser<Value = AnyArch> {
    arch().map(|a| match a.graph() {
        Some(g) => AnyArch::Graph(g),
        None => AnyArch::Image(a),
    })
}

/// The graph a graph model runs on: `--layout`'s, or with `--hands` the body and both hands.
#[cfg(feature = "torch")]
pub(crate) fn graph_of(
    arch: skelfuse_nn::models::gcn::GraphArch,
    layout: Option<skelfuse_core::LayoutId>,
    hands: Option<skelfuse_core::LayoutId>,
) -> anyhow::Result<skelfuse_nn::models::graph::Graph> {
    use skelfuse_nn::models::graph::Graph;
    let Some(layout) = layout else { anyhow::bail!("{arch} needs --layout, the skeleton's layout (with --hands for a body and both hands in one graph)") };
    Ok(match hands {
        Some(hand) => Graph::fused(layout, hand)?.0,
        None => Graph::of_layout(layout)?,
    })
}

#[cfg(feature = "torch")]
pub(crate) fn graph_mode() -> impl TypedValueParser<Value = skelfuse_nn::models::graph::GraphMode> {
    use skelfuse_nn::models::graph::GraphMode;
    PossibleValuesParser::new(GraphMode::NAMES).map(|s| GraphMode::parse(&s).unwrap_or_else(|e| panic!("listed mode {s:?} does not parse: {e}")))
}

pub(crate) fn device() -> impl TypedValueParser<Value = DeviceChoice> {
    named(DeviceChoice::NAMES)
}

#[cfg(feature = "torch")]
pub(crate) fn adam_impl() -> impl TypedValueParser<Value = AdamImpl> {
    named(AdamImpl::NAMES)
}

#[cfg(feature = "torch")]
pub(crate) fn precision() -> impl TypedValueParser<Value = Precision> {
    named(Precision::NAMES)
}

#[cfg(feature = "torch")]
pub(crate) fn memory_format() -> impl TypedValueParser<Value = MemoryFormat> {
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
    Synth(cmd::synth::SynthArgs),
    /// Print a dataset's clips, classes, persons, splits, frame counts and layouts.
    Inspect(cmd::inspect::InspectArgs),
    /// Encode one clip into model input image(s) with the training split's statistics.
    Encode(cmd::encode::EncodeArgs),
    /// Import recordings in one of the field's formats into a dataset directory
    /// (`import FORMAT ...` or `import --format FORMAT ...`; `import FORMAT --help` lists that
    /// format's options).
    Import(skelfuse_data::import::cli::ImportArgs),
    /// Estimate hand skeletons in frames with MediaPipe's palm and hand landmark models
    /// (scripts/hand-models.sh fetches them), around the body's wrists where a body is given.
    Hands(cmd::hands::HandsArgs),
    /// Body landmarks from images or videos with MediaPipe Pose (33 landmarks in pixels, 33
    /// world landmarks in metres), as JSON lines; a set of recordings with --videos.
    Pose(cmd::pose::PoseArgs),
    /// Body and hands from images or videos with MediaPipe Holistic (the pose, and each hand from
    /// it: hand_recrop and the hand landmark model), as JSON lines that `import pose` reads (and
    /// `import --hands` too); a set of recordings with --videos.
    Holistic(cmd::pose::PoseArgs),
    /// Export a dataset to another toolkit's format (PYSKL / MMAction2 pickle), or a run's model as ONNX.
    Export(cmd::export::ExportArgs),
    /// List the built-in joint layouts, or print one (or a layout file) as a layout TOML file
    /// to start a custom layout from.
    Layouts(cmd::layouts::LayoutsArgs),
    /// Run a model in eval mode on the tensor `input` of a safetensors file; writes `logits`.
    Forward(cmd::forward::ForwardArgs),
    /// Train a model on a dataset (one TOML config per experiment); writes a run directory.
    /// Exits with status 3 when the run diverges.
    Train(cmd::train::TrainArgs),
    /// Evaluate a run's best model on a split of its dataset.
    Eval(cmd::eval::EvalArgs),
    /// Predict one clip's class with a run's best model.
    Predict(cmd::predict::PredictArgs),
    /// Label every frame of a dataset's continuous recordings (or of pose/holistic lines,
    /// --skeletons, or of a video, --video) with a run, offline (refined by the run's refinement
    /// stage where it has one) or --online as a live stream would; score the segments against the
    /// frame labels (MoF, edit, F1@10/25/50, detection delay) and draw a timeline per recording.
    Segment(cmd::segment::SegmentArgs),
    /// Train a temporal refinement stage (MS-TCN's refinement stages) over a window-trained
    /// run's per-frame probabilities of the recordings of some splits; `segment` then refines
    /// its offline labels with it.
    Refine(cmd::refine::RefineArgs),
    /// Run a grid of trainings (models x fusions x max LRs x seeds); resumable, --jobs at a time.
    Sweep(cmd::sweep::SweepArgs),
    /// Summarize a directory of runs: a Table-1-style table.md (and table.json).
    Report(cmd::report::ReportArgs),
    /// Recognize actions in a video, a frame folder or `pose`/`holistic` output with a run: the
    /// skeletons the run was trained on are estimated, cut into windows, and each window's top
    /// classes printed as a JSON line; --overlay draws them on the video.
    Recognize(cmd::recognize::RecognizeArgs),
    /// Recognize actions live: on a stream of JSON-line frames (stdin, or TCP with --listen), or
    /// on a camera or video (--camera, --video), estimating the skeletons as frames come.
    Stream(cmd::stream::StreamArgs),
    /// Write a stored clip as a JSON-lines frame stream (pipe it into `stream`).
    Replay(cmd::replay::ReplayArgs),
    /// Time streaming predictions (encode + forward per window) of a freshly initialized model
    /// on synthetic data; prints JSON. With --save, also writes the model and the last input
    /// for a PyTorch reference run (bench/stream_latency.py).
    BenchStream(cmd::bench::BenchStreamArgs),
    /// Time a run's model at batch 1 on one of its runtimes (libtorch, or its model.onnx on ONNX
    /// Runtime or tract), on an encoded window of its views; prints JSON (bench/deploy.py).
    BenchModel(cmd::bench_model::BenchModelArgs),
    /// Time training steps of a model on random input (device check, benchmarks); prints JSON.
    BenchStep(cmd::bench::BenchStepArgs),
    /// Time the input side of training on a dataset: encoding throughput, or one epoch's input
    /// pipeline without the model (bench/compare.py runs it beside the PyTorch reference); prints JSON.
    BenchPipeline(cmd::bench::BenchPipelineArgs),
    /// The main job on the built-in default: generate the synthetic dataset, encode it with
    /// every fusion variant (preview PNGs), train with body and with stacked fusion, and print
    /// both test results side by side.
    Demo(cmd::demo::DemoArgs),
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
