//! The two MediaPipe models (converted to ONNX by `scripts/hand-models.sh`) on ONNX Runtime
//! (cargo feature `ort`) or tract-onnx (pure Rust, cargo feature `tract`).

use crate::error::{HandsError, Result};
use std::path::{Path, PathBuf};
#[cfg(feature = "tract")]
use tract_onnx::prelude::*;

/// `full` (MediaPipe's default, model_complexity 1) or `lite` (model_complexity 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    Full,
    Lite,
}

impl Variant {
    pub fn name(self) -> &'static str {
        match self {
            Variant::Full => "full",
            Variant::Lite => "lite",
        }
    }
}

/// Where the models are: `$SKELFUSE_HAND_MODELS`, else `~/.cache/skelfuse/hand-models`.
pub fn default_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("SKELFUSE_HAND_MODELS") {
        return PathBuf::from(d);
    }
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("."));
    home.join(".cache/skelfuse/hand-models")
}

/// Which inference library runs the models.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Runtime {
    /// tract-onnx (pure Rust; cargo feature `tract`).
    Tract,
    /// ONNX Runtime, loaded from `$ORT_DYLIB_PATH` (cargo feature `ort`).
    Ort,
}

/// One loaded network.
pub(crate) enum Plan {
    #[cfg(feature = "tract")]
    Tract(std::sync::Arc<TypedRunnableModel>),
    /// One session, or a pool of single-threaded ones for calls from several threads.
    #[cfg(feature = "ort")]
    Ort(SessionPool),
    /// A build without a runtime has no plan to make (`load` refuses first).
    #[cfg(not(any(feature = "tract", feature = "ort")))]
    #[allow(dead_code)]
    None(std::convert::Infallible),
}

/// ONNX Runtime sessions shared by threads: a call takes whichever session is free, and waits
/// for the first one given back when all are busy.
#[cfg(feature = "ort")]
pub(crate) struct SessionPool {
    sessions: Vec<std::sync::Mutex<ort::session::Session>>,
    free: std::sync::Mutex<Vec<usize>>,
    given_back: std::sync::Condvar,
}

#[cfg(feature = "ort")]
impl SessionPool {
    fn new(sessions: Vec<ort::session::Session>) -> Self {
        let free = (0..sessions.len()).rev().collect();
        Self { sessions: sessions.into_iter().map(std::sync::Mutex::new).collect(), free: std::sync::Mutex::new(free), given_back: std::sync::Condvar::new() }
    }

    /// Runs `f` on a free session.
    fn with<T>(&self, f: impl FnOnce(&mut ort::session::Session) -> T) -> T {
        let i = {
            let mut free = self.free.lock().expect("session pool lock");
            loop {
                match free.pop() {
                    Some(i) => break i,
                    None => free = self.given_back.wait(free).expect("session pool lock"),
                }
            }
        };
        // Gives session i back even where `f` panics.
        struct Back<'a>(&'a SessionPool, usize);
        impl Drop for Back<'_> {
            fn drop(&mut self) {
                if let Ok(mut free) = self.0.free.lock() {
                    free.push(self.1);
                }
                self.0.given_back.notify_one();
            }
        }
        let _back = Back(self, i);
        // Uncontended: only the holder of index i locks session i.
        let mut session = self.sessions[i].lock().unwrap_or_else(|e| e.into_inner());
        f(&mut session)
    }
}

/// The process's one ONNX Runtime environment, from the library at `$ORT_DYLIB_PATH`.
#[cfg(feature = "ort")]
fn ort_env() -> Result<&'static ort::environment::Environment> {
    use std::sync::OnceLock;
    static ENV: OnceLock<std::result::Result<ort::environment::Environment, Option<String>>> = OnceLock::new();
    let env = ENV.get_or_init(|| {
        let lib = std::env::var_os("ORT_DYLIB_PATH").ok_or(None)?;
        ort::init_from(&lib).map_err(|e| Some(format!("{}: {e}", std::path::Path::new(&lib).display())))?.build().map_err(|e| Some(e.to_string()))
    });
    env.as_ref().map_err(|e| match e {
        None => HandsError::NoOrtLibrary,
        Some(msg) => HandsError::Inference(msg.clone()),
    })
}

#[cfg(feature = "ort")]
fn ort_session(path: &Path, shape: [usize; 4], sessions: usize) -> Result<Plan> {
    let env = ort_env()?;
    let bad = |e: String| HandsError::Model { path: path.to_path_buf(), msg: e };
    let mut pool = Vec::with_capacity(sessions.max(1));
    for _ in 0..sessions.max(1) {
        let mut builder = ort::session::Session::builder(env).map_err(|e| bad(e.to_string()))?;
        if sessions > 1 {
            builder = builder.with_intra_threads(1).map_err(|e| bad(e.to_string()))?;
        } else {
            // One session runs each model on ONNX Runtime's own threads; spinning between runs
            // would hold the cores that decoding frames ahead and the caller's work between
            // runs need (skelfuse pose's video mode: 63 -> 73 frames/s on 2 cores).
            builder = builder.with_intra_op_spinning(false).map_err(|e| bad(e.to_string()))?;
        }
        let mut session = builder.commit_from_file(path).map_err(|e| bad(e.to_string()))?;
        // A session's first run plans and allocates its buffers (about twice a run's time):
        // done here, with the loading, so that no frame pays for it.
        let x = ort::value::Tensor::from_array((shape, vec![0.5f32; shape.iter().product()])).map_err(|e| bad(e.to_string()))?;
        session.run(ort::inputs![x]).map_err(|e| bad(format!("first run: {e}")))?;
        pool.push(session);
    }
    Ok(Plan::Ort(SessionPool::new(pool)))
}

/// Raw outputs of the landmark model for one crop.
#[derive(Debug, Clone)]
pub struct LandmarkOutput {
    /// 21 x (x, y, z) in pixels of the 224 x 224 crop (z on the same scale).
    pub landmarks: Vec<f32>,
    /// Hand presence probability (the model ends in a sigmoid).
    pub presence: f32,
    /// Handedness probability: above 0.5 is MediaPipe's "Left" (of a mirrored image), as its
    /// binary classification with labels Left, Right.
    pub handedness: f32,
    /// 21 x (x, y, z) in metres.
    pub world: Vec<f32>,
}

pub struct Models {
    /// None in a landmark-only set ([`Models::load_landmark_only`]).
    palm: Option<Plan>,
    landmark: Plan,
    /// Output positions of the landmark model: landmarks, presence, handedness, world.
    lm_outputs: [usize; 4],
    pub variant: Variant,
}

/// Loads the ONNX model at `path` for `[1, side, side, 3]` inputs on `runtime` (`sessions`
/// ONNX Runtime sessions, see [`Models::load_pooled`]).
pub(crate) fn load(path: &Path, shape: [usize; 4], runtime: Runtime, sessions: usize) -> Result<Plan> {
    if !path.exists() {
        return Err(HandsError::MissingModels { path: path.to_path_buf() });
    }
    let _ = (shape, sessions);
    match runtime {
        #[cfg(feature = "tract")]
        Runtime::Tract => tract_plan(path, shape),
        #[cfg(not(feature = "tract"))]
        Runtime::Tract => Err(HandsError::TractNotBuilt),
        #[cfg(feature = "ort")]
        Runtime::Ort => ort_session(path, shape, sessions),
        #[cfg(not(feature = "ort"))]
        Runtime::Ort => Err(HandsError::OrtNotBuilt),
    }
}

#[cfg(feature = "tract")]
fn tract_plan(path: &Path, shape: [usize; 4]) -> Result<Plan> {
    let bad = |e: TractError| HandsError::Model { path: path.to_path_buf(), msg: format!("{e:#}") };
    let plan = tract_onnx::onnx()
        .model_for_path(path)
        .map_err(bad)?
        .with_input_fact(0, f32::fact(shape).into())
        .map_err(bad)?
        .into_optimized()
        .map_err(bad)?
        .into_runnable()
        .map_err(bad)?;
    Ok(Plan::Tract(plan))
}

impl Models {
    /// Loads `palm_detection_<variant>.onnx` and `hand_landmark_<variant>.onnx` from `dir`
    /// on `runtime`.
    pub fn load_with(dir: &Path, variant: Variant, runtime: Runtime) -> Result<Self> {
        Self::load_pooled(dir, variant, runtime, 1)
    }

    /// [`Self::load_with`] for calls from `sessions` threads at once: on ONNX Runtime, that many
    /// sessions of one intra-op thread each (one session with ONNX Runtime's own threads where
    /// `sessions` is 1); tract plans are shared by any number of threads anyway.
    pub fn load_pooled(dir: &Path, variant: Variant, runtime: Runtime, sessions: usize) -> Result<Self> {
        Self::load_parts(dir, variant, runtime, sessions, true)
    }

    /// [`Self::load_pooled`] without the palm model, for callers that take their hand regions
    /// from elsewhere (Holistic's from the pose): [`Self::palm`] is then an error.
    pub fn load_landmark_only(dir: &Path, variant: Variant, runtime: Runtime, sessions: usize) -> Result<Self> {
        Self::load_parts(dir, variant, runtime, sessions, false)
    }

    fn load_parts(dir: &Path, variant: Variant, runtime: Runtime, sessions: usize, with_palm: bool) -> Result<Self> {
        let palm = match with_palm {
            true => Some(load(&dir.join(format!("palm_detection_{}.onnx", variant.name())), [1, 192, 192, 3], runtime, sessions)?),
            false => None,
        };
        let lm_path = dir.join(format!("hand_landmark_{}.onnx", variant.name()));
        let landmark = load(&lm_path, [1, 224, 224, 3], runtime, sessions)?;
        let mut m = Self { palm, landmark, lm_outputs: [0, 1, 2, 3], variant };
        // Outputs by shape: the two [1, 63] are landmarks then world, the two [1, 1] presence
        // then handedness, in the converted graph's output order (that of the TFLite model:
        // Identity, Identity_1, Identity_2, Identity_3 = landmarks, presence, handedness, world).
        let out = m.run_landmark_raw(&vec![0.5; 224 * 224 * 3]).map_err(|e| HandsError::Model { path: lm_path.clone(), msg: e })?;
        let sizes: Vec<usize> = out.iter().map(|t| t.len()).collect();
        let big: Vec<usize> = (0..sizes.len()).filter(|&i| sizes[i] == 63).collect();
        let small: Vec<usize> = (0..sizes.len()).filter(|&i| sizes[i] == 1).collect();
        if big.len() != 2 || small.len() != 2 {
            return Err(HandsError::Model { path: lm_path, msg: format!("outputs of {sizes:?} values, expected two of 63 and two of 1") });
        }
        m.lm_outputs = [big[0], small[0], small[1], big[1]];
        Ok(m)
    }

    /// The outputs of one run of `plan` on a `[1, side, side, 3]` input, flattened; an error is
    /// the runtime's message.
    pub(crate) fn run(plan: &Plan, input: &[f32], side: usize) -> std::result::Result<Vec<Vec<f32>>, String> {
        match plan {
            #[cfg(feature = "tract")]
            Plan::Tract(plan) => {
                let run = || -> TractResult<Vec<Vec<f32>>> {
                    let x: Tensor = tract_ndarray::Array4::from_shape_vec((1, side, side, 3), input.to_vec())?.into();
                    let out = plan.run(tvec!(x.into()))?;
                    out.iter().map(|t| Ok(t.to_plain_array_view::<f32>()?.iter().copied().collect())).collect()
                };
                run().map_err(|e| format!("{e:#}"))
            }
            #[cfg(feature = "ort")]
            Plan::Ort(pool) => {
                let x = ort::value::Tensor::from_array(([1usize, side, side, 3], input.to_vec())).map_err(|e| e.to_string())?;
                pool.with(|s| {
                    let out = s.run(ort::inputs![x]).map_err(|e| e.to_string())?;
                    out.iter().map(|(_, v)| Ok(v.try_extract_tensor::<f32>().map_err(|e| e.to_string())?.1.to_vec())).collect()
                })
            }
            #[cfg(not(any(feature = "tract", feature = "ort")))]
            Plan::None(never) => {
                let _ = (input, side);
                match *never {}
            }
        }
    }

    /// Runs the palm model on a `[192, 192, 3]` input in [0, 1]: `[2016 x 18]` regressors and
    /// `[2016]` score logits.
    pub fn palm(&self, input: &[f32]) -> Result<(Vec<f32>, Vec<f32>)> {
        let palm = self.palm.as_ref().ok_or_else(|| HandsError::Inference("palm model: not loaded (a landmark-only model set)".into()))?;
        let out = Self::run(palm, input, 192).map_err(|e| HandsError::Inference(format!("palm model: {e}")))?;
        let mut reg = None;
        let mut scores = None;
        for o in out {
            match o.len() {
                n if n == 2016 * 18 => reg = Some(o),
                2016 => scores = Some(o),
                _ => {}
            }
        }
        match (reg, scores) {
            (Some(r), Some(s)) => Ok((r, s)),
            _ => Err(HandsError::Inference("palm model: no [1, 2016, 18] and [1, 2016, 1] outputs".into())),
        }
    }

    fn run_landmark_raw(&self, input: &[f32]) -> std::result::Result<Vec<Vec<f32>>, String> {
        Self::run(&self.landmark, input, 224)
    }

    /// Runs the landmark model on a `[224, 224, 3]` crop in [0, 1].
    pub fn landmark(&self, input: &[f32]) -> Result<LandmarkOutput> {
        let out = self.run_landmark_raw(input).map_err(|e| HandsError::Inference(format!("landmark model: {e}")))?;
        let [l, p, h, w] = self.lm_outputs;
        Ok(LandmarkOutput { landmarks: out[l].clone(), presence: out[p][0], handedness: out[h][0], world: out[w].clone() })
    }
}

/// Any ONNX model with float inputs and outputs (a run exported by `skelfuse export --format
/// onnx`), on ONNX Runtime or tract; inputs are given in the model's input order.
pub struct Network {
    plan: NetworkPlan,
    path: PathBuf,
    /// The model's metadata (`metadata_props`).
    pub metadata: std::collections::BTreeMap<String, String>,
}

enum NetworkPlan {
    #[cfg(feature = "tract")]
    Tract(std::sync::Arc<TypedRunnableModel>),
    #[cfg(feature = "ort")]
    Ort(std::sync::Mutex<ort::session::Session>),
    #[cfg(not(any(feature = "tract", feature = "ort")))]
    #[allow(dead_code)]
    None(std::convert::Infallible),
}

/// One output: its shape and its values in row-major order.
pub type Output = (Vec<usize>, Vec<f32>);

impl Network {
    /// Loads `path` on `runtime`. tract plans for fixed input shapes: `shapes` gives each
    /// input's (ONNX Runtime takes any batch the model allows, and ignores them).
    ///
    /// `threads`: ONNX Runtime's threads for one run (None: its default, every core).
    pub fn load(path: &Path, runtime: Runtime, shapes: &[Vec<usize>], threads: Option<usize>) -> Result<Self> {
        if !path.exists() {
            return Err(HandsError::Model { path: path.to_path_buf(), msg: "no such ONNX file".into() });
        }
        let bad = |e: String| HandsError::Model { path: path.to_path_buf(), msg: e };
        let _ = (&bad, shapes, threads);
        let mut metadata = std::collections::BTreeMap::new();
        let plan = match runtime {
            #[cfg(feature = "tract")]
            Runtime::Tract => {
                let onnx = tract_onnx::onnx();
                let proto = onnx.proto_model_for_path(path).map_err(|e| bad(format!("{e:#}")))?;
                metadata.extend(proto.metadata_props.iter().map(|p| (p.key.clone(), p.value.clone())));
                let mut m = onnx.model_for_proto_model(&proto).map_err(|e| bad(format!("{e:#}")))?;
                for (i, s) in shapes.iter().enumerate() {
                    m = m.with_input_fact(i, f32::fact(s).into()).map_err(|e| bad(format!("{e:#}")))?;
                }
                NetworkPlan::Tract(m.into_optimized().and_then(|m| m.into_runnable()).map_err(|e| bad(format!("{e:#}")))?)
            }
            #[cfg(not(feature = "tract"))]
            Runtime::Tract => return Err(HandsError::TractNotBuilt),
            #[cfg(feature = "ort")]
            Runtime::Ort => {
                let builder = ort::session::Session::builder(ort_env()?).map_err(|e| bad(e.to_string()))?;
                let mut builder = builder.with_intra_op_spinning(false).map_err(|e| bad(e.to_string()))?;
                if let Some(n) = threads {
                    builder = builder.with_intra_threads(n.max(1)).map_err(|e| bad(e.to_string()))?;
                }
                let session = builder.commit_from_file(path).map_err(|e| bad(e.to_string()))?;
                {
                    let meta = session.metadata().map_err(|e| bad(e.to_string()))?;
                    for k in meta.custom_keys().map_err(|e| bad(e.to_string()))? {
                        if let Some(v) = meta.custom(&k) {
                            metadata.insert(k, v);
                        }
                    }
                }
                NetworkPlan::Ort(std::sync::Mutex::new(session))
            }
            #[cfg(not(feature = "ort"))]
            Runtime::Ort => return Err(HandsError::OrtNotBuilt),
        };
        Ok(Self { plan, path: path.to_path_buf(), metadata })
    }

    /// The ONNX file it was loaded from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The metadata (`metadata_props`) of the ONNX file at `path`, read by tract without
    /// planning the model (tract plans for fixed input shapes, which the metadata may give).
    #[cfg(feature = "tract")]
    pub fn tract_metadata(path: &Path) -> Result<std::collections::BTreeMap<String, String>> {
        let proto = tract_onnx::onnx().proto_model_for_path(path).map_err(|e| HandsError::Model { path: path.to_path_buf(), msg: format!("{e:#}") })?;
        Ok(proto.metadata_props.iter().map(|p| (p.key.clone(), p.value.clone())).collect())
    }

    /// Runs the model on `inputs` (each a shape and its values, in the model's input order);
    /// every output, in the model's output order.
    pub fn run(&self, inputs: &[(Vec<usize>, Vec<f32>)]) -> Result<Vec<Output>> {
        let bad = |e: String| HandsError::Model { path: self.path.clone(), msg: e };
        let _ = (&bad, inputs);
        match &self.plan {
            #[cfg(feature = "tract")]
            NetworkPlan::Tract(plan) => {
                let xs: TVec<TValue> = inputs
                    .iter()
                    .map(|(shape, data)| Ok(tract_ndarray::ArrayD::from_shape_vec(shape.clone(), data.clone())?.into_tvalue()))
                    .collect::<TractResult<_>>()
                    .map_err(|e| bad(format!("{e:#}")))?;
                let out = plan.run(xs).map_err(|e| bad(format!("{e:#}")))?;
                out.iter()
                    .map(|t| {
                        let v = t.to_plain_array_view::<f32>().map_err(|e| bad(format!("{e:#}")))?;
                        Ok((v.shape().to_vec(), v.iter().copied().collect()))
                    })
                    .collect()
            }
            #[cfg(feature = "ort")]
            NetworkPlan::Ort(session) => {
                let mut session = session.lock().unwrap_or_else(|e| e.into_inner());
                let names: Vec<String> = session.inputs().iter().map(|i| i.name().to_string()).collect();
                if names.len() != inputs.len() {
                    return Err(bad(format!("{} inputs given, the model has {} ({})", inputs.len(), names.len(), names.join(", "))));
                }
                let mut values: Vec<(String, ort::session::SessionInputValue)> = Vec::new();
                for (name, (shape, data)) in names.into_iter().zip(inputs) {
                    let t = ort::value::Tensor::from_array((shape.clone(), data.clone())).map_err(|e| bad(e.to_string()))?;
                    values.push((name, t.into()));
                }
                let out = session.run(values).map_err(|e| bad(e.to_string()))?;
                out.iter()
                    .map(|(_, v)| {
                        let (shape, data) = v.try_extract_tensor::<f32>().map_err(|e| bad(e.to_string()))?;
                        Ok((shape.iter().map(|&d| d as usize).collect(), data.to_vec()))
                    })
                    .collect()
            }
            #[cfg(not(any(feature = "tract", feature = "ort")))]
            NetworkPlan::None(never) => match *never {},
        }
    }
}
