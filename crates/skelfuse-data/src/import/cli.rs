//! The `import` command's arguments (one subcommand per format, each with its options) and
//! the import they describe. The `skelfuse` command line and the Python package's
//! `import_dataset` both parse these arguments, so both take the same options, with the same
//! defaults and the same errors.

use crate::import::{self, ClipSink, ImportOptions, Imported};
use crate::{DataError, Result};
use clap::{Args, Subcommand, ValueEnum};
use std::path::PathBuf;

/// `WIDTHxHEIGHT` in pixels, both positive.
pub fn image_size(s: &str) -> Result<(u32, u32), String> {
    let parsed = s.split_once('x').and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)));
    match parsed {
        Some((w, h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => Err(format!("{s:?} is not WIDTHxHEIGHT in pixels (e.g. 1920x1080)")),
    }
}

/// NTU RGB+D split protocol.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ProtocolArg {
    /// Cross-subject.
    Xsub,
    /// Cross-view (cameras 2, 3 train; camera 1 test).
    Xview,
}

/// `import`: one subcommand per recording format, each with its own options
/// (`import --format F ...` is rewritten to `import F ...` before parsing).
#[derive(Debug, Args)]
pub struct ImportArgs {
    #[command(subcommand)]
    pub format: ImportFormat,
}

/// Recording formats `import` reads.
#[derive(Debug, Subcommand)]
pub enum ImportFormat {
    /// MSR Action3D `aXX_sYY_eZZ_skeleton3D.txt` (Kinect v1, 20 joints, 3D).
    MsrAction3d(ImportCommon),
    /// MediaPipe Holistic MP_Data `<label>/<sequence>/<frame>.npy` (258 or 1662 values).
    MediapipeNpy(ImportCommon),
    /// SFINGE3D dictionary `Dictionary/<class>/<n>.txt` (Leap Motion, 20 joints).
    Sfinge3d(ImportCommon),
    /// Azure Kinect Body Tracking JSON (one file per recording) + --clip-list (ATTACH path).
    AzureKinectJson(AzureArgs),
    /// OpenPose per-frame JSON, one folder per recording, + --clip-list.
    Openpose(OpenPoseArgs),
    /// IKEA ASM pose2d JSON + gt_segments.json (cross-environment split).
    IkeaAsm(IkeaArgs),
    /// NTU RGB+D .skeleton files.
    Ntu(NtuArgs),
    /// PYSKL / MMAction2 annotation pickle (split + annotations).
    Pyskl(PysklArgs),
    /// One array per recording (`<recording>.npy` or `.csv`) in any joint layout (--layout NAME
    /// or FILE.toml), cut into clips by per-frame labels (`<recording>.txt`) or --segments.
    Arrays(ArraysArgs),
    /// BVH motion capture (`<recording>.bvh`): joint positions by forward kinematics, the body
    /// and each hand's finger joints mapped to views by layouts; labels as for `arrays`.
    Bvh(BvhArgs),
    /// `skelfuse pose` / `skelfuse holistic` output (`<recording>.jsonl`): views body_2d,
    /// body_3d and, from holistic, the hands in 2D and 3D; labels as for `arrays`.
    Pose(PoseFileArgs),
}

impl ImportFormat {
    /// The options every format has.
    pub fn common(&self) -> &ImportCommon {
        match self {
            ImportFormat::MsrAction3d(c) | ImportFormat::MediapipeNpy(c) | ImportFormat::Sfinge3d(c) => c,
            ImportFormat::AzureKinectJson(a) => &a.common,
            ImportFormat::Openpose(a) => &a.common,
            ImportFormat::IkeaAsm(a) => &a.common,
            ImportFormat::Ntu(a) => &a.common,
            ImportFormat::Pyskl(a) => &a.common,
            ImportFormat::Arrays(a) => &a.common,
            ImportFormat::Bvh(a) => &a.common,
            ImportFormat::Pose(a) => &a.common,
        }
    }

    /// The format's name as the command line spells it.
    pub fn name(&self) -> &'static str {
        match self {
            ImportFormat::MsrAction3d(_) => "msr-action3d",
            ImportFormat::MediapipeNpy(_) => "mediapipe-npy",
            ImportFormat::Sfinge3d(_) => "sfinge3d",
            ImportFormat::AzureKinectJson(_) => "azure-kinect-json",
            ImportFormat::Openpose(_) => "openpose",
            ImportFormat::IkeaAsm(_) => "ikea-asm",
            ImportFormat::Ntu(_) => "ntu",
            ImportFormat::Pyskl(_) => "pyskl",
            ImportFormat::Arrays(_) => "arrays",
            ImportFormat::Bvh(_) => "bvh",
            ImportFormat::Pose(_) => "pose",
        }
    }
}

/// Options of every import format.
#[derive(Debug, Args)]
pub struct ImportCommon {
    /// Input file or directory.
    #[arg(long)]
    pub input: PathBuf,
    /// Output dataset directory (must not exist, unless --force).
    #[arg(long)]
    pub out: PathBuf,
    /// Import what parses and list the bad files, instead of stopping.
    #[arg(long)]
    pub skip_bad: bool,
    /// Custom split: CSV lines `key,split`, key a clip id, recording or person id, split
    /// train/val/test.
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// Seed of the validation carve and of per-class random splits.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Share of training persons (or clips) carved off as validation where the dataset has none.
    #[arg(long, default_value_t = 0.2)]
    pub val_fraction: f32,
    /// Replace an existing --out.
    #[arg(long)]
    pub force: bool,
    /// Class list, one name per line in label order; a label outside it is an error.
    #[arg(long)]
    pub classes: Option<PathBuf>,
}

/// Hands estimated separately, for formats whose clips are frames of a recording.
#[derive(Debug, Args)]
pub struct HandsAttach {
    /// Attach separately estimated hands (a skelfuse-hands JSON file, or what `skelfuse hands`
    /// writes: a `<recording>.jsonl` file or a folder of them) by recording and frame.
    #[arg(long)]
    pub hands: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct AzureArgs {
    #[command(flatten)]
    pub common: ImportCommon,
    /// Clip list CSV `recording,start_frame,end_frame,label,person[,hand]` (end inclusive).
    #[arg(long)]
    pub clip_list: PathBuf,
    /// Camera parameters JSON {fx, fy, cx, cy, width, height[, extrinsics]} to also store the
    /// 2D projection into the colour image.
    #[arg(long)]
    pub camera_params: Option<PathBuf>,
    #[command(flatten)]
    pub hands: HandsAttach,
}

#[derive(Debug, Args)]
pub struct OpenPoseArgs {
    #[command(flatten)]
    pub common: ImportCommon,
    /// Clip list CSV `recording,start_frame,end_frame,label,person[,hand]` (end inclusive).
    #[arg(long)]
    pub clip_list: PathBuf,
    /// The image size WIDTHxHEIGHT the pixel coordinates refer to.
    #[arg(long, value_parser = image_size, default_value = "1920x1080")]
    pub image_size: (u32, u32),
    /// CSV `recording,WIDTHxHEIGHT` for recordings of another image size than --image-size;
    /// with it, coordinates are stored normalized by each recording's size.
    #[arg(long)]
    pub image_sizes: Option<PathBuf>,
    /// How a clip's person is chosen in its first frame (then followed frame to frame):
    /// confident (largest sum of keypoint scores) or central (the big box nearest the centre).
    #[arg(long, default_value = "confident", value_parser = person_rule)]
    pub person_rule: crate::import::tracking::PersonRule,
    #[command(flatten)]
    pub hands: HandsAttach,
}

#[derive(Debug, Args)]
pub struct IkeaArgs {
    #[command(flatten)]
    pub common: ImportCommon,
    /// Camera view.
    #[arg(long, default_value = "dev3")]
    pub camera: String,
    /// Pose method folder.
    #[arg(long, value_parser = ["keypoint_rcnn", "keypoint_rcnn_ft", "openpose"], default_value = "keypoint_rcnn")]
    pub pose_method: String,
    /// gt_segments.json (default: INPUT/gt_segments.json).
    #[arg(long)]
    pub segments: Option<PathBuf>,
    /// How a clip's person is chosen in its first frame (then followed frame to frame): central
    /// (the dataset's rule: the box over 20000 px² nearest the image centre) or confident.
    #[arg(long, default_value = "central", value_parser = person_rule)]
    pub person_rule: crate::import::tracking::PersonRule,
    #[command(flatten)]
    pub hands: HandsAttach,
}

#[derive(Debug, Args)]
pub struct NtuArgs {
    #[command(flatten)]
    pub common: ImportCommon,
    /// Split protocol.
    #[arg(long, value_enum, default_value_t = ProtocolArg::Xsub)]
    pub protocol: ProtocolArg,
    #[command(flatten)]
    pub hands: HandsAttach,
}

#[derive(Debug, Args)]
pub struct PysklArgs {
    #[command(flatten)]
    pub common: ImportCommon,
    /// Joint layout of the keypoints: a built-in name (`skelfuse layouts`) or a layout TOML file
    /// (default: the built-in layout with that joint count).
    #[arg(long, value_parser = layout_arg)]
    pub layout: Option<skelfuse_core::LayoutId>,
    /// Prefix of the split names to use (xsub, xview, xset; default the first found).
    #[arg(long)]
    pub pyskl_split: Option<String>,
}

/// What an array recording's coordinates are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum UnitArg {
    /// 3D, millimetres.
    Mm,
    /// 3D, metres.
    M,
    /// 2D image pixels (needs --image-size).
    Px,
    /// 2D image coordinates normalized to [0, 1].
    Normalized,
}

/// Which frame 3D coordinates are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SpaceArg {
    /// The sensor's camera frame.
    Camera,
    /// A world or room frame.
    World,
}

#[derive(Debug, Args)]
pub struct ArraysArgs {
    #[command(flatten)]
    pub common: ImportCommon,
    /// Joint layout of the arrays: a built-in name (`skelfuse layouts`) or a layout TOML file.
    #[arg(long, value_parser = layout_arg)]
    pub layout: skelfuse_core::LayoutId,
    /// Axes of each array: t,j,c ([T, J, C], or [T, J*C] as a table), cj,t ([C*J, T]: every
    /// joint's x, then y, then z) or jc,t ([J*C, T]). C or Fortran order as the .npy header says.
    #[arg(long, default_value = "t,j,c", value_parser = |s: &str| s.parse::<crate::import::arrays::Axes>())]
    pub array_axes: crate::import::arrays::Axes,
    /// Unit of the coordinates (a further value per joint is its confidence).
    #[arg(long, value_enum)]
    pub unit: UnitArg,
    /// Frame of 3D coordinates.
    #[arg(long, value_enum, default_value_t = SpaceArg::Camera)]
    pub space: SpaceArg,
    /// The image size WIDTHxHEIGHT that pixel coordinates refer to (--unit px).
    #[arg(long, value_parser = image_size)]
    pub image_size: Option<(u32, u32)>,
    #[command(flatten)]
    pub labelling: LabellingArgs,
    /// Frame rate of the recordings.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
}

/// What a BVH file's lengths are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BvhUnitArg {
    /// Centimetres (stored as mm).
    Cm,
    /// Millimetres.
    Mm,
    /// Metres.
    M,
    /// Inches (stored as mm).
    Inch,
}

#[derive(Debug, Args)]
pub struct BvhArgs {
    #[command(flatten)]
    pub common: ImportCommon,
    /// The body's layout (a built-in name or a layout TOML file); its joint names are BVH joint
    /// names (an End Site is `<parent>_end`).
    #[arg(long, value_parser = layout_arg)]
    pub layout: skelfuse_core::LayoutId,
    /// A hand layout (kind = "hand") for the left hand's joints: adds left_hand_3d.
    #[arg(long, value_parser = layout_arg)]
    pub left_hand_layout: Option<skelfuse_core::LayoutId>,
    /// A hand layout for the right hand's joints: adds right_hand_3d.
    #[arg(long, value_parser = layout_arg)]
    pub right_hand_layout: Option<skelfuse_core::LayoutId>,
    /// Unit of the file's offsets and positions (many exporters write cm).
    #[arg(long, value_enum)]
    pub unit: BvhUnitArg,
    #[command(flatten)]
    pub labelling: LabellingArgs,
}

#[derive(Debug, Args)]
pub struct PoseFileArgs {
    #[command(flatten)]
    pub common: ImportCommon,
    #[command(flatten)]
    pub labelling: LabellingArgs,
    /// Frame rate of the recordings.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
}

/// Labels of recordings labelled frame by frame (`arrays`, `bvh`, `pose`).
#[derive(Debug, Args)]
pub struct LabellingArgs {
    /// Folder of the per-frame label files `<recording>.txt`, one label per line per frame
    /// (default: beside the recordings).
    #[arg(long, conflicts_with = "segments")]
    pub labels: Option<PathBuf>,
    /// Segments CSV `recording,start,end,label[,person]` (0-based frames, end inclusive)
    /// instead of per-frame labels.
    #[arg(long)]
    pub segments: Option<PathBuf>,
    /// CSV `recording,person` (default: the segments' person column, else each recording is its
    /// own person, so the seeded split is recording-disjoint).
    #[arg(long)]
    pub persons: Option<PathBuf>,
    /// Shortest clip kept when cutting per-frame labels, in frames.
    #[arg(long, default_value_t = 5)]
    pub min_frames: usize,
    /// A label whose frames are no action (dropped); may be given several times.
    #[arg(long)]
    pub background: Vec<String>,
}

impl LabellingArgs {
    pub fn labelling(&self) -> crate::import::labelled::Labelling {
        crate::import::labelled::Labelling {
            labels: self.labels.clone(),
            segments: self.segments.clone(),
            persons: self.persons.clone(),
            min_frames: self.min_frames,
            background: self.background.clone(),
        }
    }
}

pub fn person_rule(s: &str) -> Result<crate::import::tracking::PersonRule, String> {
    s.parse()
}

/// A `--layout` value: a built-in layout's name or a layout TOML file.
pub fn layout_arg(s: &str) -> Result<skelfuse_core::LayoutId, String> {
    skelfuse_core::LayoutId::resolve(s)
}

/// `import --format F` (or `--format=F`) as `import F`, the subcommand form clap parses.
pub fn rewrite_import_format(mut args: Vec<std::ffi::OsString>) -> Vec<std::ffi::OsString> {
    if args.get(1).and_then(|a| a.to_str()) != Some("import") {
        return args;
    }
    let pos = args.iter().position(|a| a.to_str().is_some_and(|s| s == "--format" || s.starts_with("--format=")));
    if let Some(i) = pos {
        let arg = args[i].to_str().unwrap_or_default().to_string();
        let value = match arg.strip_prefix("--format=") {
            Some(v) => Some(v.into()),
            None if i + 1 < args.len() => Some(args.remove(i + 1)),
            None => None,
        };
        if let Some(v) = value {
            args.remove(i);
            args.insert(2, v);
        }
    }
    args
}

/// `import`'s arguments alone (`--format` rewritten first): what the Python package parses its
/// options with.
#[derive(Debug, clap::Parser)]
#[command(name = "skelfuse import", no_binary_name = true)]
pub struct ImportCommand {
    #[command(subcommand)]
    pub format: ImportFormat,
}

/// What `import` did.
#[derive(Debug)]
pub struct ImportReport {
    pub imported: Imported,
    pub seconds: f64,
}

fn invalid(msg: String) -> DataError {
    DataError::Import(msg)
}

/// Runs the import `a` describes: the output directory is checked before anything is read,
/// each clip goes to the dataset's shard files as soon as it is parsed (memory holds one
/// recording at a time), and `progress` is told how many clips are written so far.
pub fn run(a: &ImportArgs, progress: Option<Box<dyn FnMut(usize)>>) -> Result<ImportReport> {
    let f = &a.format;
    let c = f.common();
    if !(0.0..1.0).contains(&c.val_fraction) {
        return Err(invalid(format!("--val-fraction {} is not in [0, 1)", c.val_fraction)));
    }
    // Refuse an occupied --out before reading anything.
    import::check_out(&c.out, c.force)?;
    let t0 = std::time::Instant::now();
    let classes = c.classes.clone();
    // Formats whose class list comes from the files take --classes afterwards.
    let relabel = matches!(
        f,
        ImportFormat::MsrAction3d(_)
            | ImportFormat::MediapipeNpy(_)
            | ImportFormat::Sfinge3d(_)
            | ImportFormat::Ntu(_)
            | ImportFormat::Arrays(_)
            | ImportFormat::Bvh(_)
            | ImportFormat::Pose(_)
    );
    let arrays = match f {
        ImportFormat::Arrays(o) => Some(arrays_options(o)?),
        _ => None,
    };
    let hands = match f {
        ImportFormat::AzureKinectJson(o) => o.hands.hands.as_ref(),
        ImportFormat::Openpose(o) => o.hands.hands.as_ref(),
        ImportFormat::IkeaAsm(o) => o.hands.hands.as_ref(),
        ImportFormat::Ntu(o) => o.hands.hands.as_ref(),
        _ => None,
    };
    let input = c.input.clone();
    let mut parse = |sink: &mut dyn ClipSink| -> Result<import::Parsed> {
        match f {
            ImportFormat::MsrAction3d(_) => import::msr::import_into(&input, sink),
            ImportFormat::MediapipeNpy(_) => import::mediapipe_npy::import_into(&input, sink),
            ImportFormat::Sfinge3d(_) => import::sfinge::import_into(&input, sink),
            ImportFormat::AzureKinectJson(o) => {
                let opts = import::azure::AzureOptions { clip_list: o.clip_list.clone(), classes: classes.clone(), camera: o.camera_params.clone() };
                import::azure::import_into(&input, &opts, sink)
            }
            ImportFormat::Openpose(o) => {
                let opts = import::openpose::OpenPoseOptions {
                    clip_list: o.clip_list.clone(),
                    classes: classes.clone(),
                    image_size: o.image_size,
                    image_sizes: o.image_sizes.clone(),
                    person_rule: o.person_rule,
                };
                import::openpose::import_into(&input, &opts, sink)
            }
            ImportFormat::IkeaAsm(o) => {
                let opts = import::ikea::IkeaOptions {
                    segments: o.segments.clone(),
                    classes: classes.clone(),
                    camera: o.camera.clone(),
                    method: o.pose_method.clone(),
                    person_rule: o.person_rule,
                };
                import::ikea::import_into(&input, &opts, sink)
            }
            ImportFormat::Ntu(o) => {
                let protocol = match o.protocol {
                    ProtocolArg::Xsub => import::ntu::Protocol::CrossSubject,
                    ProtocolArg::Xview => import::ntu::Protocol::CrossView,
                };
                import::ntu::import_into(&input, protocol, sink)
            }
            ImportFormat::Pyskl(o) => {
                let opts = import::pyskl::PysklOptions { layout: o.layout, split_prefix: o.pyskl_split.clone(), classes: classes.clone() };
                import::pyskl::import_into(&input, &opts, sink)
            }
            ImportFormat::Arrays(_) => import::arrays::import_into(&input, arrays.as_ref().expect("built above"), sink),
            ImportFormat::Bvh(o) => {
                let unit = match o.unit {
                    BvhUnitArg::Cm => import::bvh::BvhUnit::Cm,
                    BvhUnitArg::Mm => import::bvh::BvhUnit::Mm,
                    BvhUnitArg::M => import::bvh::BvhUnit::M,
                    BvhUnitArg::Inch => import::bvh::BvhUnit::Inch,
                };
                let opts = import::bvh::BvhOptions {
                    body: o.layout,
                    left_hand: o.left_hand_layout,
                    right_hand: o.right_hand_layout,
                    unit,
                    labelling: o.labelling.labelling(),
                };
                import::bvh::import_into(&input, &opts, sink)
            }
            ImportFormat::Pose(o) => {
                if !(o.fps > 0.0 && o.fps.is_finite()) {
                    return Err(invalid(format!("--fps {} is not a positive frame rate", o.fps)));
                }
                let opts = import::pose::PoseFileOptions { labelling: o.labelling.labelling(), fps: o.fps };
                import::pose::import_into(&input, &opts, sink)
            }
        }
    };
    let opts = ImportOptions { skip_bad: c.skip_bad, split_file: c.split_file.clone(), seed: c.seed, val_fraction: c.val_fraction, ..ImportOptions::default() };
    let relabel_with = if relabel { c.classes.as_deref() } else { None };
    let imported = import::import_streaming(&c.out, c.force, &opts, hands.map(|p| p.as_path()), relabel_with, progress, &mut parse)?;
    Ok(ImportReport { imported, seconds: t0.elapsed().as_secs_f64() })
}

fn arrays_options(o: &ArraysArgs) -> Result<import::arrays::ArraysOptions> {
    use import::arrays::Unit;
    let unit = match (o.unit, o.image_size) {
        (UnitArg::Px, Some((width, height))) => Unit::Px { width, height },
        (UnitArg::Px, None) => return Err(invalid("--unit px needs --image-size WIDTHxHEIGHT".into())),
        (_, Some(_)) => return Err(invalid("--image-size goes with --unit px".into())),
        (UnitArg::Mm, None) => Unit::Mm,
        (UnitArg::M, None) => Unit::M,
        (UnitArg::Normalized, None) => Unit::Normalized,
    };
    if !(o.fps > 0.0 && o.fps.is_finite()) {
        return Err(invalid(format!("--fps {} is not a positive frame rate", o.fps)));
    }
    Ok(import::arrays::ArraysOptions {
        layout: o.layout,
        axes: o.array_axes,
        unit,
        world: o.space == SpaceArg::World,
        labelling: o.labelling.labelling(),
        fps: o.fps,
    })
}
