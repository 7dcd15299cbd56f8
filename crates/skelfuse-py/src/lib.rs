//! `skelfuse._skelfuse`: the native side of the Python package. It is kept thin: datasets,
//! encodings, importers and hand estimation are those of the skelfuse crates, called as the
//! command line calls them; the Python package (`python/skelfuse`) shapes the results into
//! Python objects and documents the API. Long work runs with the GIL released.

use numpy::{PyArray1, PyArray3, PyArray4, PyArrayMethods, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use skelfuse_core::encode::{Fusion, ValueRange};
use skelfuse_core::graph_input::{FrameSampling, GraphNorm};
use skelfuse_data::encoding::ClipEncoder;
use skelfuse_data::{DataError, Dataset, Selection};
use skelfuse_hands::estimator::{place_in_body, Estimator, RuntimeChoice, DEFAULT_CROP, DEFAULT_MAX_DIST};
use skelfuse_hands::frame::VideoFrames;
use skelfuse_hands::pipeline::Options;
use skelfuse_hands::runtime::{default_dir, Variant};
use skelfuse_hands::select::{fill_missing, BodyWrists, FrameHands, Hand};
use skelfuse_hands::HandsError;
use std::path::PathBuf;

create_exception!(skelfuse, SkelfuseError, PyException, "Base class of skelfuse's errors.");
create_exception!(skelfuse, DataError_, SkelfuseError, "A dataset, import or encoding error; the message names the file and the place.");
create_exception!(skelfuse, HandsError_, SkelfuseError, "A hand estimation error: missing models, an unreadable image, a bad body.");

fn data_err(e: DataError) -> PyErr {
    DataError_::new_err(e.to_string())
}

fn hands_err(e: HandsError) -> PyErr {
    HandsError_::new_err(e.to_string())
}

fn fusion_of(name: &str) -> PyResult<Fusion> {
    name.parse::<Fusion>().map_err(|e| PyValueError::new_err(format!("fusion {name:?}: {e}; valid: {}", Fusion::NAMES.join(", "))))
}

fn range_of(name: &str) -> PyResult<ValueRange> {
    match name {
        "byte" => Ok(ValueRange::Byte),
        "unit" => Ok(ValueRange::Unit),
        _ => Err(PyValueError::new_err(format!("range {name:?}: valid: byte (0-255), unit (0-1)"))),
    }
}

fn selection_of(name: Option<&str>) -> PyResult<Option<Selection>> {
    name.map(|s| s.parse::<Selection>().map_err(|e| PyValueError::new_err(e.to_string()))).transpose()
}

/// A dataset directory, opened (its clips memory-mapped).
#[pyclass(frozen, module = "skelfuse._skelfuse")]
struct NativeDataset {
    ds: Dataset,
}

#[pymethods]
impl NativeDataset {
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        Ok(Self { ds: Dataset::open(&path).map_err(data_err)? })
    }

    /// The manifest as JSON (classes, persons, views, clips, normalization).
    fn manifest_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.ds.manifest).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    fn __len__(&self) -> usize {
        self.ds.len()
    }

    /// The index of clip `spec`: an id, or `#N`.
    fn find(&self, spec: &str) -> PyResult<usize> {
        self.ds.find_clip(spec).map_err(data_err)
    }

    /// Clip `i`'s stored views: view name -> (layout, positions [T, J, D], confidences [T, J]).
    fn clip<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        self.check(i)?;
        let data = self.ds.clip_data(i).map_err(data_err)?;
        views_dict(py, &data)
    }

    /// Recording `r`'s stored views, as `clip` gives a clip's.
    fn recording<'py>(&self, py: Python<'py>, r: usize) -> PyResult<Bound<'py, PyDict>> {
        let n = self.ds.manifest.recordings.len();
        if r >= n {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!("recording {r}: the dataset has {n} recordings")));
        }
        let data = py.detach(|| self.ds.recording_data(r)).map_err(data_err)?;
        views_dict(py, &data)
    }

    /// Clip `i` encoded as `skelfuse train` encodes it: one float32 array [C, H, W] per image
    /// (`seed`: a graph encoding's training draw of frames; none: evaluation's fixed draw).
    #[pyo3(signature = (i, fusion, size, select, range, sample, normalize, seed))]
    #[allow(clippy::too_many_arguments)] // the Python method's keyword arguments
    fn encode<'py>(
        &self,
        py: Python<'py>,
        i: usize,
        fusion: &str,
        size: usize,
        select: Option<&str>,
        range: &str,
        sample: &str,
        normalize: &str,
        seed: Option<u64>,
    ) -> PyResult<Vec<Bound<'py, PyArray3<f32>>>> {
        self.check(i)?;
        let enc = self.encoder(fusion, size, select, range, sample, normalize)?;
        let images = py.detach(|| enc.encode_clip_drawn(&self.ds, i, seed)).map_err(data_err)?;
        images.into_iter().map(|im| PyArray1::from_vec(py, im.data).reshape([im.channels, im.height, im.width])).collect()
    }

    /// Clips `clips` encoded into one float32 array [N, C, H, W] per image, on `threads`
    /// threads (0: one per core) with the GIL released (`seed`: a pass's training draw of a
    /// graph encoding's frames, as a training epoch draws them; none: the fixed draw).
    #[pyo3(signature = (clips, fusion, size, select, range, threads, sample, normalize, seed))]
    #[allow(clippy::too_many_arguments)] // the Python method's keyword arguments
    fn encode_clips<'py>(
        &self,
        py: Python<'py>,
        clips: Vec<usize>,
        fusion: &str,
        size: usize,
        select: Option<&str>,
        range: &str,
        threads: usize,
        sample: &str,
        normalize: &str,
        seed: Option<u64>,
    ) -> PyResult<Vec<Bound<'py, PyArray4<f32>>>> {
        for &i in &clips {
            self.check(i)?;
        }
        let enc = self.encoder(fusion, size, select, range, sample, normalize)?;
        let Some(&first) = clips.first() else {
            return Err(PyValueError::new_err("no clips to encode"));
        };
        let shapes = enc.image_shapes(&self.ds, first).map_err(data_err)?;
        let n = clips.len();
        let arrays: Vec<Bound<'py, PyArray4<f32>>> = shapes.iter().map(|&(c, h, w)| PyArray4::<f32>::zeros(py, [n, c, h, w], false)).collect();
        let sizes: Vec<usize> = shapes.iter().map(|(c, h, w)| c * h * w).collect();
        {
            // SAFETY: the arrays were just created here, are contiguous, and nothing else can
            // reach them until this function returns them.
            let mut buffers: Vec<&mut [f32]> = arrays.iter().map(|a| unsafe { a.as_slice_mut() }).collect::<Result<_, _>>()?;
            let ds = &self.ds;
            py.detach(|| enc.encode_clips_into(ds, &clips, &mut buffers, &sizes, threads, seed)).map_err(data_err)?;
        }
        Ok(arrays)
    }
}

impl NativeDataset {
    fn check(&self, i: usize) -> PyResult<()> {
        if i >= self.ds.len() {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!("clip {i}: the dataset has {} clips", self.ds.len())));
        }
        Ok(())
    }

    fn encoder(&self, fusion: &str, size: usize, select: Option<&str>, range: &str, sample: &str, normalize: &str) -> PyResult<ClipEncoder> {
        let mut enc = ClipEncoder::new(&self.ds, fusion_of(fusion)?, size, range_of(range)?, selection_of(select)?).map_err(data_err)?;
        let value = |e: skelfuse_core::CoreError| PyValueError::new_err(e.to_string());
        let (sample, normalize) = (FrameSampling::from_name(sample).map_err(value)?, GraphNorm::from_name(normalize).map_err(value)?);
        enc.encode = enc.encode.with_graph_input(sample, normalize).map_err(value)?;
        Ok(enc)
    }
}

/// Writes the synthetic assembly dataset to `out` (replacing one there only with `force`).
#[pyfunction]
#[pyo3(signature = (out, seed, persons, clips_per_class, force))]
fn synth(py: Python<'_>, out: PathBuf, seed: u64, persons: usize, clips_per_class: usize, force: bool) -> PyResult<()> {
    let cfg = skelfuse_data::synth::checked_config(seed, persons, clips_per_class).map_err(data_err)?;
    py.detach(|| {
        let ds = skelfuse_data::synth::synthetic_dataset(&cfg)?;
        ds.save(&out, force)
    })
    .map_err(data_err)
}

/// Runs `skelfuse import` with `args` (the words after `import`); returns the report as JSON.
/// A usage error (unknown option, bad value) raises ValueError with the command line's message.
#[pyfunction]
fn import_dataset(py: Python<'_>, args: Vec<String>) -> PyResult<String> {
    use clap::Parser;
    let mut argv = vec!["skelfuse".to_string(), "import".to_string()];
    argv.extend(args);
    let argv: Vec<String> = skelfuse_data::import::cli::rewrite_import_format(argv.into_iter().map(Into::into).collect())
        .into_iter()
        .skip(2)
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    let cmd = skelfuse_data::import::cli::ImportCommand::try_parse_from(&argv).map_err(|e| PyValueError::new_err(e.render().to_string()))?;
    let args = skelfuse_data::import::cli::ImportArgs { format: cmd.format };
    let report = py.detach(|| skelfuse_data::import::cli::run(&args, None)).map_err(data_err)?;
    let imported = &report.imported;
    let summary = skelfuse_data::summary::summarize(&imported.dataset);
    let json = serde_json::json!({
        "out": args.format.common().out,
        "summary": summary,
        "split_note": imported.split_note,
        "absent_views": imported.absent_views.iter().map(|k| k.to_string()).collect::<Vec<_>>(),
        "skipped": imported.skipped.iter().map(|s| s.reason.clone()).collect::<Vec<_>>(),
        "seconds": report.seconds,
    });
    Ok(json.to_string())
}

/// An image given from Python: an `H x W x 3` uint8 array, or a file (decoded as `skelfuse
/// hands` decodes frames).
enum Frame {
    Pixels(image::RgbImage),
    File(PathBuf),
}

impl Frame {
    fn from_py(obj: &Bound<'_, PyAny>) -> PyResult<Self> {
        if let Ok(a) = obj.extract::<PyReadonlyArray3<u8>>() {
            let shape = a.shape();
            let (h, w, c) = (shape[0], shape[1], shape[2]);
            if c != 3 {
                return Err(PyValueError::new_err(format!("an image of shape ({h}, {w}, {c}); expected (H, W, 3) RGB")));
            }
            let pixels: Vec<u8> = a.as_array().iter().copied().collect();
            let img = image::RgbImage::from_raw(w as u32, h as u32, pixels).ok_or_else(|| PyValueError::new_err("image buffer of the wrong size"))?;
            return Ok(Frame::Pixels(img));
        }
        if let Ok(p) = obj.extract::<PathBuf>() {
            return Ok(Frame::File(p));
        }
        Err(PyValueError::new_err("an image is an (H, W, 3) uint8 numpy array or a path to a PNG / JPEG file"))
    }

    fn decode(self) -> Result<(image::RgbImage, String), HandsError> {
        match self {
            Frame::Pixels(img) => Ok((img, String::new())),
            Frame::File(p) => {
                let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                Ok((skelfuse_hands::frame::read_rgb(&p)?, name))
            }
        }
    }
}

type WristsArg = (Option<[f32; 2]>, Option<[f32; 2]>, Option<[f32; 3]>, Option<[f32; 3]>);

fn wrists_of(w: Option<WristsArg>) -> Option<BodyWrists> {
    w.map(|(left, right, left_3d, right_3d)| BodyWrists { left, right, left_3d, right_3d })
}

/// MediaPipe's hand pipeline as `skelfuse hands` runs it.
#[pyclass(frozen, module = "skelfuse._skelfuse")]
struct NativeHands {
    est: Estimator,
}

/// Numbers the frames of a recording as `skelfuse hands` does: frame files by the numbers in
/// their names where every one has one and they increase, else (and for arrays and a video's
/// frames, `by_name` false) by position from 0.
fn number_frames(frames: &mut [FrameHands], by_name: bool) {
    let names: Vec<&str> = frames.iter().map(|f| f.frame.as_str()).collect();
    let numbers = if by_name && names.iter().all(|n| !n.is_empty()) { skelfuse_core::hands_file::numbers_in_names(&names) } else { None };
    for (t, f) in frames.iter_mut().enumerate() {
        f.number = Some(numbers.as_ref().map_or(t as u64, |n| n[t]));
    }
}

/// A frame's line: the hands, in the body's frame where 3D wrists are given.
fn frame_record(img: &image::RgbImage, name: String, hands: Vec<Hand>, wrists: Option<&BodyWrists>) -> Result<FrameHands, HandsError> {
    let (world_frame, hands) = place_in_body(hands, wrists).map_err(|msg| HandsError::Input { path: PathBuf::from(&name), msg })?;
    Ok(FrameHands { frame: name, number: None, width: img.width(), height: img.height(), world_frame, hands })
}

#[pymethods]
impl NativeHands {
    #[new]
    #[pyo3(signature = (models, model, runtime, threads, crop, max_dist, mirrored))]
    fn new(models: Option<PathBuf>, model: &str, runtime: &str, threads: usize, crop: Option<u32>, max_dist: Option<f32>, mirrored: bool) -> PyResult<Self> {
        let variant = match model {
            "full" => Variant::Full,
            "lite" => Variant::Lite,
            _ => return Err(PyValueError::new_err(format!("model {model:?}: valid: full, lite"))),
        };
        let runtime: RuntimeChoice = runtime.parse().map_err(PyValueError::new_err)?;
        let dir = models.unwrap_or_else(default_dir);
        let threads = if threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { threads };
        let est = Estimator::load(
            &dir,
            variant,
            runtime,
            threads,
            Options { mirrored, ..Options::default() },
            crop.unwrap_or(DEFAULT_CROP),
            max_dist.unwrap_or(DEFAULT_MAX_DIST),
        )
        .map_err(hands_err)?;
        Ok(Self { est })
    }

    /// The runtime in use ("ort" or "tract").
    #[getter]
    fn runtime(&self) -> &'static str {
        self.est.runtime
    }

    /// The hands of one image (static mode), as a JSON frame line.
    #[pyo3(signature = (image, wrists))]
    fn estimate(&self, py: Python<'_>, image: &Bound<'_, PyAny>, wrists: Option<WristsArg>) -> PyResult<String> {
        let frame = Frame::from_py(image)?;
        let wrists = wrists_of(wrists);
        let est = &self.est;
        let rec = py
            .detach(|| -> Result<FrameHands, HandsError> {
                let (img, name) = frame.decode()?;
                let hands = est.hands(&img, None, wrists.as_ref(), None)?;
                let mut rec = frame_record(&img, name, hands, wrists.as_ref())?;
                // A file is numbered as in a folder of its own (arrays are not numbered).
                if !rec.frame.is_empty() {
                    number_frames(std::slice::from_mut(&mut rec), true);
                }
                Ok(rec)
            })
            .map_err(hands_err)?;
        serde_json::to_string(&rec).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// The hands of consecutive frames (video mode: tracked from frame to frame, the next
    /// frame's palms looked for ahead), with missing hands filled from earlier frames unless
    /// `fill` is false; JSON lines, one per frame.
    #[pyo3(signature = (frames, wrists, fill))]
    fn estimate_video(&self, py: Python<'_>, frames: Vec<Bound<'_, PyAny>>, wrists: Option<Vec<Option<WristsArg>>>, fill: bool) -> PyResult<String> {
        let frames: Vec<Frame> = frames.iter().map(Frame::from_py).collect::<PyResult<_>>()?;
        let wrists: Option<Vec<Option<BodyWrists>>> = wrists.map(|w| w.into_iter().map(wrists_of).collect());
        if let Some(w) = &wrists {
            if w.len() != frames.len() {
                return Err(PyValueError::new_err(format!("{} frames but {} body wrists", frames.len(), w.len())));
            }
        }
        let est = &self.est;
        let mut out = py.detach(|| tracked(est, frames.into_iter().map(Frame::decode), wrists.as_deref(), fill)).map_err(hands_err)?;
        number_frames(&mut out, true);
        lines(&out)
    }

    /// [`Self::estimate_video`] of a video file, its frames streamed from ffmpeg (none stored)
    /// and named `frame_NNNNNN.png` (1-based) as ffmpeg numbers the images it extracts.
    #[pyo3(signature = (path, wrists, fill))]
    fn estimate_video_file(&self, py: Python<'_>, path: PathBuf, wrists: Option<Vec<Option<WristsArg>>>, fill: bool) -> PyResult<String> {
        let wrists: Option<Vec<Option<BodyWrists>>> = wrists.map(|w| w.into_iter().map(wrists_of).collect());
        let est = &self.est;
        let out = py
            .detach(|| -> Result<Vec<FrameHands>, HandsError> {
                let at = |t: usize, msg: String| HandsError::Image { path: path.clone(), msg: format!("frame {}: {msg}", t + 1) };
                let frames = VideoFrames::open(&path)?.enumerate().map(|(t, r)| match r {
                    Ok(img) => match &wrists {
                        Some(w) if t >= w.len() => Err(at(t, format!("no body wrists for it ({} given)", w.len()))),
                        _ => Ok((img, VideoFrames::frame_name(t))),
                    },
                    Err(msg) => Err(at(t, msg)),
                });
                let mut out = tracked(est, frames, wrists.as_deref(), fill)?;
                number_frames(&mut out, false);
                match &wrists {
                    Some(w) if w.len() != out.len() => {
                        Err(HandsError::Input { path: path.clone(), msg: format!("{} frames but {} body wrists", out.len(), w.len()) })
                    }
                    _ if out.is_empty() => Err(HandsError::Image { path: path.clone(), msg: "no frames in the video".into() }),
                    _ => Ok(out),
                }
            })
            .map_err(hands_err)?;
        lines(&out)
    }
}

/// The tracked hands of `frames` (each with its name), frame t with `wrists[t]` where given.
fn tracked(
    est: &Estimator,
    frames: impl Iterator<Item = Result<(image::RgbImage, String), HandsError>>,
    wrists: Option<&[Option<BodyWrists>]>,
    fill: bool,
) -> Result<Vec<FrameHands>, HandsError> {
    let mut out = Vec::new();
    let wrists_at = |t: usize| wrists.and_then(|w| w.get(t)).and_then(Option::as_ref);
    est.track(frames, wrists_at, |t, img, name, hands| {
        out.push(frame_record(&img, name, hands, wrists_at(t))?);
        Ok(())
    })?;
    if fill {
        fill_missing(&mut out);
    }
    Ok(out)
}

/// Frames as JSON lines.
fn lines<T: serde::Serialize>(frames: &[T]) -> PyResult<String> {
    let mut text = String::new();
    for f in frames {
        text += &serde_json::to_string(f).map_err(|e| PyValueError::new_err(e.to_string()))?;
        text.push('\n');
    }
    Ok(text)
}

/// An exported run (its `model.onnx`) on ONNX Runtime or tract: pose / holistic frames in, the
/// windows of `skelfuse recognize` out (`skelfuse_nn::infer::recognizer`).
#[pyclass(frozen, module = "skelfuse._skelfuse")]
struct NativeRecognizer {
    inner: std::sync::Mutex<skelfuse_nn::infer::recognizer::Recognizer>,
    top: usize,
}

fn nn_err(e: skelfuse_nn::NnError) -> PyErr {
    SkelfuseError::new_err(e.to_string())
}

#[pymethods]
impl NativeRecognizer {
    #[new]
    #[pyo3(signature = (run, runtime, window, stride, fps, top))]
    fn new(run: PathBuf, runtime: &str, window: usize, stride: usize, fps: f64, top: usize) -> PyResult<Self> {
        use skelfuse_nn::infer::classifier::ModelRuntime;
        let rt = match runtime {
            "auto" => ModelRuntime::Auto,
            "ort" => ModelRuntime::Ort,
            "tract" => ModelRuntime::Tract,
            other => return Err(PyValueError::new_err(format!("runtime {other:?}: auto, ort or tract"))),
        };
        let r = skelfuse_nn::infer::recognizer::Recognizer::load(&run, rt, None, window, stride, fps).map_err(nn_err)?;
        Ok(Self { inner: std::sync::Mutex::new(r), top })
    }

    /// The next frame (a `pose` / `holistic` line); the window it completes, as a line.
    fn push(&self, py: Python<'_>, line: &str) -> PyResult<Option<String>> {
        let f: skelfuse_core::pose_file::FramePose =
            serde_json::from_str(line).map_err(|e| PyValueError::new_err(format!("not a pose or holistic frame: {e}")))?;
        py.detach(|| {
            let mut r = self.inner.lock().unwrap_or_else(|e| e.into_inner());
            let w = r.push(&f).map_err(nn_err)?;
            Ok(w.map(|w| w.to_json(&r.encoder().classes, self.top).to_string()))
        })
    }

    /// What runs the model: "ort" or "tract".
    #[getter]
    fn runtime(&self) -> &'static str {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).classifier().runtime_name()
    }

    /// The estimation that gives the run's views: "pose", or "holistic" where it reads hands.
    #[getter]
    fn estimation(&self) -> &'static str {
        match self.inner.lock().unwrap_or_else(|e| e.into_inner()).views().estimation() {
            skelfuse_nn::infer::video::Estimation::Holistic => "holistic",
            skelfuse_nn::infer::video::Estimation::Pose => "pose",
        }
    }

    /// The run's classes.
    #[getter]
    fn classes(&self) -> Vec<String> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).encoder().classes.clone()
    }
}

/// A video's frame rate (ffprobe), where it gives one.
#[pyfunction]
fn video_frame_rate(path: PathBuf) -> Option<f64> {
    skelfuse_hands::frame::frame_rate(&path)
}

/// MediaPipe Pose, or Holistic's body and hands, as `skelfuse pose` / `skelfuse holistic` run
/// them; frames as JSON lines of `skelfuse_core::pose_file`.
#[pyclass(frozen, module = "skelfuse._skelfuse")]
struct NativePose {
    pose: Option<skelfuse_hands::pose::PosePipeline>,
    holistic: Option<skelfuse_hands::holistic::Holistic>,
}

/// A frame's line.
fn pose_line(img: &image::RgbImage, name: String, pose: Option<skelfuse_hands::pose::Pose>, hands: Option<Vec<Hand>>) -> skelfuse_core::pose_file::FramePose {
    let world_frame = hands.as_ref().map(|_| skelfuse_core::hands_file::WorldFrame::Hand);
    skelfuse_core::pose_file::FramePose { frame: name, width: img.width(), height: img.height(), pose: pose.map(|p| p.record()), hands, world_frame }
}

impl NativePose {
    /// The lines of consecutive frames in video mode.
    fn video(
        &self,
        frames: impl Iterator<Item = Result<(image::RgbImage, String), HandsError>>,
    ) -> Result<Vec<skelfuse_core::pose_file::FramePose>, HandsError> {
        let mut out = Vec::new();
        if let Some(h) = &self.holistic {
            h.track(frames, |_, img, name, f| -> Result<(), HandsError> {
                out.push(pose_line(&img, name, f.pose, Some(f.hands)));
                Ok(())
            })?;
        } else if let Some(p) = &self.pose {
            let mut state = skelfuse_hands::pose::PoseTracking::default();
            for f in frames {
                let (img, name) = f?;
                let pose = p.track(&img, &mut state)?;
                out.push(pose_line(&img, name, pose, None));
            }
        }
        Ok(out)
    }
}

#[pymethods]
impl NativePose {
    #[new]
    #[pyo3(signature = (models, runtime, holistic, smoothing, min_detection, min_tracking))]
    fn new(models: Option<PathBuf>, runtime: &str, holistic: bool, smoothing: bool, min_detection: f32, min_tracking: f32) -> PyResult<Self> {
        for (name, p) in [("min_detection_confidence", min_detection), ("min_tracking_confidence", min_tracking)] {
            if !(0.0..=1.0).contains(&p) {
                return Err(PyValueError::new_err(format!("{name} {p}: a probability in [0, 1]")));
            }
        }
        let runtime: RuntimeChoice = runtime.parse().map_err(PyValueError::new_err)?;
        let dir = models.unwrap_or_else(default_dir);
        let options = skelfuse_hands::pose::PoseOptions { min_detection, min_presence: min_tracking, smoothing };
        // Two sessions: in video mode the poses and each side's hands run side by side.
        if holistic {
            let h = skelfuse_hands::holistic::Holistic::load(&dir, runtime, 2, options).map_err(hands_err)?;
            Ok(Self { pose: None, holistic: Some(h) })
        } else {
            let m = skelfuse_hands::pose::PoseModels::load(&dir, runtime, 1).map_err(hands_err)?;
            Ok(Self { pose: Some(skelfuse_hands::pose::PosePipeline::new(m, options)), holistic: None })
        }
    }

    /// The runtime in use ("ort" or "tract").
    #[getter]
    fn runtime(&self) -> &'static str {
        match (&self.pose, &self.holistic) {
            (Some(p), _) => p.models.runtime,
            (_, Some(h)) => h.pose.models.runtime,
            _ => unreachable!("one of the two is loaded"),
        }
    }

    /// One image on its own (static image mode), as a JSON frame line.
    fn estimate(&self, py: Python<'_>, image: &Bound<'_, PyAny>) -> PyResult<String> {
        let frame = Frame::from_py(image)?;
        let line = py
            .detach(|| -> Result<_, HandsError> {
                let (img, name) = frame.decode()?;
                Ok(match (&self.pose, &self.holistic) {
                    (Some(p), _) => pose_line(&img, name, p.estimate(&img)?, None),
                    (_, Some(h)) => {
                        let f = h.estimate(&img, &mut Default::default(), false, None)?;
                        pose_line(&img, name, f.pose, Some(f.hands))
                    }
                    _ => unreachable!("one of the two is loaded"),
                })
            })
            .map_err(hands_err)?;
        serde_json::to_string(&line).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Consecutive frames in video mode; JSON lines, one per frame.
    fn estimate_video(&self, py: Python<'_>, frames: Vec<Bound<'_, PyAny>>) -> PyResult<String> {
        let frames: Vec<Frame> = frames.iter().map(Frame::from_py).collect::<PyResult<_>>()?;
        let out = py.detach(|| self.video(frames.into_iter().map(Frame::decode))).map_err(hands_err)?;
        lines(&out)
    }

    /// [`Self::estimate_video`] of a video file, its frames streamed from ffmpeg and named
    /// `frame_NNNNNN.png` (1-based).
    fn estimate_video_file(&self, py: Python<'_>, path: PathBuf) -> PyResult<String> {
        let out = py
            .detach(|| -> Result<_, HandsError> {
                let frames = VideoFrames::open(&path)?.enumerate().map(|(t, r)| match r {
                    Ok(img) => Ok((img, VideoFrames::frame_name(t))),
                    Err(msg) => Err(HandsError::Image { path: path.clone(), msg: format!("frame {}: {msg}", t + 1) }),
                });
                let out = self.video(frames)?;
                if out.is_empty() {
                    return Err(HandsError::Image { path: path.clone(), msg: "no frames in the video".into() });
                }
                Ok(out)
            })
            .map_err(hands_err)?;
        lines(&out)
    }
}

/// The default folder of the hand models (SKELFUSE_HAND_MODELS, else ~/.cache/skelfuse/hand-models).
#[pyfunction]
fn default_models_dir() -> PathBuf {
    default_dir()
}

/// The names of the fusion variants, selections and import formats.
#[pyfunction]
fn names(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    use clap::CommandFactory;
    let d = PyDict::new(py);
    d.set_item("fusions", Fusion::NAMES.to_vec())?;
    d.set_item("selections", Selection::NAMES.to_vec())?;
    let formats: Vec<String> = skelfuse_data::import::cli::ImportCommand::command().get_subcommands().map(|c| c.get_name().to_string()).collect();
    d.set_item("formats", formats)?;
    Ok(d)
}

/// The help text of an import format (its options), as `skelfuse import FORMAT --help` prints it.
#[pyfunction]
fn import_help(format: &str) -> PyResult<String> {
    use clap::CommandFactory;
    let mut cmd = skelfuse_data::import::cli::ImportCommand::command();
    let sub = cmd.find_subcommand_mut(format).ok_or_else(|| PyValueError::new_err(format!("unknown import format {format:?}")))?;
    Ok(sub.render_long_help().to_string())
}

/// Segmentation metrics of recordings' per-frame class indices (`truth[r]`, `pred[r]`), as
/// `skelfuse_core::segmentation` computes them; a dict of percentages and counts.
#[pyfunction]
#[pyo3(signature = (truth, pred, classes, background, fps))]
fn segment_metrics(
    py: Python<'_>,
    truth: Vec<Vec<usize>>,
    pred: Vec<Vec<usize>>,
    classes: usize,
    background: Option<usize>,
    fps: f64,
) -> PyResult<Bound<'_, PyDict>> {
    use skelfuse_core::segmentation::{combine, score};
    if truth.len() != pred.len() {
        return Err(PyValueError::new_err(format!("{} predicted recordings for {} true ones", pred.len(), truth.len())));
    }
    let scores = truth
        .iter()
        .zip(&pred)
        .enumerate()
        .map(|(r, (t, p))| score(t, p, classes, background).map_err(|e| PyValueError::new_err(format!("recording {r}: {e}"))))
        .collect::<PyResult<Vec<_>>>()?;
    let m = combine(&scores, fps).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    d.set_item("recordings", m.recordings)?;
    d.set_item("frames", m.frames)?;
    d.set_item("mof", m.mof)?;
    d.set_item("edit", m.edit)?;
    for (k, f) in skelfuse_core::segmentation::F1_OVERLAPS.iter().zip(m.f1) {
        d.set_item(format!("f1@{k}"), f)?;
    }
    d.set_item("class_recall", m.class_recall)?;
    for (k, overlap) in skelfuse_core::segmentation::F1_OVERLAPS.iter().enumerate() {
        d.set_item(format!("class_f1@{overlap}"), m.class_f1.iter().map(|f| f.map(|f| f[k])).collect::<Vec<_>>())?;
    }
    d.set_item("delay_mean", m.delay_mean)?;
    d.set_item("delay_median", m.delay_median)?;
    d.set_item("missed", m.missed)?;
    d.set_item("true_segments", m.true_segments)?;
    d.set_item("false_starts_per_minute", m.false_starts_per_minute)?;
    Ok(d)
}

#[pymodule]
fn _skelfuse(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("SkelfuseError", py.get_type::<SkelfuseError>())?;
    m.add("DataError", py.get_type::<DataError_>())?;
    m.add("HandsError", py.get_type::<HandsError_>())?;
    m.add_class::<NativeDataset>()?;
    m.add_class::<NativeHands>()?;
    m.add_class::<NativePose>()?;
    m.add_class::<NativeRecognizer>()?;
    m.add_function(wrap_pyfunction!(video_frame_rate, m)?)?;
    m.add_function(wrap_pyfunction!(synth, m)?)?;
    m.add_function(wrap_pyfunction!(import_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(default_models_dir, m)?)?;
    m.add_function(wrap_pyfunction!(names, m)?)?;
    m.add_function(wrap_pyfunction!(import_help, m)?)?;
    m.add_function(wrap_pyfunction!(segment_metrics, m)?)?;
    Ok(())
}

/// Stored views as view name -> (layout, positions [T, J, D], confidences [T, J]).
fn views_dict<'py>(py: Python<'py>, data: &skelfuse_data::ClipData) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for (key, seq) in &data.views {
        let (t, j, d) = (seq.frames(), seq.joints(), seq.dims());
        let pos = PyArray1::from_slice(py, seq.coords()).reshape([t, j, d])?;
        let conf = PyArray1::from_slice(py, seq.conf()).reshape([t, j])?;
        out.set_item(key.to_string(), (seq.layout.to_string(), pos, conf))?;
    }
    Ok(out)
}
