//! What `skelfuse hands` does with one decoded frame: hands found in the whole frame or around
//! the body's wrists, tracked from frame to frame in video mode, assigned to the body's sides,
//! and placed in the body's frame where 3D wrists are given. The command line and the Python
//! package's `HandEstimator` both estimate through [`Estimator`], so both give the same hands.

use crate::pipeline::{Options, Pipeline, Tracking};
use crate::roi::Rect;
use crate::runtime::{Models, Runtime, Variant};
use crate::select::{assign, into_body_frame, BodyWrists, Hand, HandSide, WorldFrame};
use crate::{HandsError, Result};
use image::RgbImage;
use std::path::Path;

/// Side in pixels of the square patch palms are looked for in around each body wrist, by
/// default.
pub const DEFAULT_CROP: u32 = 300;
/// Farthest a hand's wrist may be from the body's wrist (pixels) to be assigned to it, by
/// default.
pub const DEFAULT_MAX_DIST: f32 = 100.0;

/// Which inference library runs the models.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuntimeChoice {
    /// ONNX Runtime where the build has it and ORT_DYLIB_PATH names the library (falling back
    /// to tract, with a note on stderr, where it cannot run the models and the build has
    /// tract), else tract (or ONNX Runtime's error in a build without tract).
    Auto,
    Tract,
    Ort,
}

impl std::str::FromStr for RuntimeChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "tract" => Ok(Self::Tract),
            "ort" => Ok(Self::Ort),
            _ => Err(format!("unknown hand runtime {s:?}; valid: auto, tract, ort")),
        }
    }
}

/// Loads models with `load(runtime, sessions)` on the runtime `choice` names, with the inference
/// library's name ("ort" or "tract"). `Auto` takes ONNX Runtime where the build has it and
/// ORT_DYLIB_PATH is set (or the build has no tract), falling back to tract (with a note on
/// stderr) where ONNX Runtime cannot run them and the build has tract; missing model files are
/// an error on either.
pub fn load_on<T>(choice: RuntimeChoice, sessions: usize, load: impl Fn(Runtime, usize) -> Result<T>) -> Result<(T, &'static str)> {
    let want_ort = match choice {
        RuntimeChoice::Tract => false,
        RuntimeChoice::Ort => true,
        // A build without tract has ONNX Runtime alone to offer (its error says what is missing).
        RuntimeChoice::Auto => cfg!(feature = "ort") && (std::env::var_os("ORT_DYLIB_PATH").is_some() || !cfg!(feature = "tract")),
    };
    if !want_ort {
        return Ok((load(Runtime::Tract, 1)?, "tract"));
    }
    match load(Runtime::Ort, sessions.max(1)) {
        Ok(m) => Ok((m, "ort")),
        Err(e) if choice == RuntimeChoice::Ort || !cfg!(feature = "tract") || matches!(e, HandsError::MissingModels { .. }) => Err(e),
        Err(e) => {
            eprintln!("ONNX Runtime cannot run the models ({e}); using tract");
            Ok((load(Runtime::Tract, 1)?, "tract"))
        }
    }
}

/// The hand pipeline and the rules that turn its hands into a frame's hands.
pub struct Estimator {
    pub pipeline: Pipeline,
    /// Side of the square patch around each wrist palms are looked for in (pixels).
    pub crop: u32,
    /// Largest distance (pixels) between a hand's wrist and the body's wrist it is assigned to.
    pub max_dist: f32,
    /// The inference library in use: "ort" or "tract".
    pub runtime: &'static str,
}

impl Estimator {
    /// Loads the `variant` models from `dir` on `runtime`, with `sessions` ONNX Runtime
    /// sessions (one per thread that runs models at once).
    pub fn load(dir: &Path, variant: Variant, runtime: RuntimeChoice, sessions: usize, options: Options, crop: u32, max_dist: f32) -> Result<Self> {
        let (models, name) = load_on(runtime, sessions, |runtime, sessions| Models::load_pooled(dir, variant, runtime, sessions))?;
        Ok(Self { pipeline: Pipeline::new(models, options), crop, max_dist, runtime: name })
    }

    /// The hands of one decoded frame, assigned to `wrists` where given. With `tracking`, the
    /// previous frame's hands are looked for where their landmarks put them, and palms are
    /// detected (in the whole frame, or around the wrists) only while fewer than two hands are
    /// tracked; the hands kept become the next frame's regions. `next` (tracking, the frame
    /// the next call gets) lets palm detection of the next frame run beside this one's
    /// landmarks ([`Pipeline::track_ahead`]).
    pub fn hands(&self, img: &RgbImage, next: Option<&RgbImage>, wrists: Option<&BodyWrists>, tracking: Option<&mut Tracking>) -> Result<Vec<Hand>> {
        let pipe = &self.pipeline;
        let Some(w) = wrists else {
            return Ok(match tracking {
                Some(state) => assign(pipe.track_ahead(img, next, state)?, None, self.max_dist),
                None => assign(pipe.detect(img)?, None, self.max_dist),
            });
        };
        let tracked = match &tracking {
            Some(state) => state.rects.clone(),
            None => Vec::new(),
        };
        let wrist_points: Vec<[f32; 2]> = [w.left, w.right].into_iter().flatten().collect();
        let around = |p: &[f32; 2]| pipe.detect_around(img, p[0], p[1], self.crop);
        // Tracking: detection around the wrists is needed whenever fewer regions than hands
        // are tracked, and then runs beside the tracked regions' landmarks (a thread each)
        // where models may overlap; else after them.
        let (tracked_hands, mut detected) = std::thread::scope(|scope| {
            let early: Vec<_> = if pipe.overlap && tracking.is_some() && tracked.len() < pipe.options.max_hands {
                wrist_points.iter().map(|p| scope.spawn(move || around(p))).collect()
            } else {
                Vec::new()
            };
            let tracked_hands: Vec<Result<Option<Hand>>> = tracked.iter().map(|r| pipe.hand_in(img, r)).collect();
            let detected: Vec<Result<Vec<Hand>>> = early.into_iter().map(|h| h.join().expect("a detection thread panicked")).collect();
            (tracked_hands, detected)
        });
        let mut candidates = Vec::new();
        for h in tracked_hands {
            candidates.extend(h?);
        }
        if detected.is_empty() && (tracking.is_none() || candidates.len() < pipe.options.max_hands) {
            detected = wrist_points.iter().map(around).collect();
        }
        if !detected.is_empty() {
            let known: Vec<Rect> = candidates.iter().map(|h| Rect::from_landmarks(&h.landmarks)).collect();
            for found in detected {
                for h in found? {
                    // A tracked hand found again by detection is the tracked one.
                    let r = Rect::from_landmarks(&h.landmarks);
                    if known.iter().all(|k| k.iou(&r) <= 0.5) {
                        candidates.push(h);
                    }
                }
            }
        }
        let hands = assign(candidates, Some(w), self.max_dist);
        if let Some(state) = tracking {
            state.rects = hands.iter().map(|h| Rect::from_landmarks(&h.landmarks)).collect();
        }
        Ok(hands)
    }

    /// The hands of the consecutive frames of one video, tracked from frame to frame
    /// ([`Self::hands`] with one [`Tracking`] for the whole sequence). `frames` gives each
    /// decoded frame in order, with what the caller keeps of it (`T`); frame t + 1 is taken
    /// before frame t's hands are estimated, for its palms to be looked for ahead, and a bad
    /// frame t + 1 ends the run after frame t has been handed on. `wrists(t)` is frame t's body
    /// wrists; `each(t, frame, kept, hands)` gets every frame's hands, in order. The first
    /// error (a bad frame, a model or `each`) ends the run with it.
    pub fn track<'w, T, E: From<HandsError>>(
        &self,
        frames: impl IntoIterator<Item = std::result::Result<(RgbImage, T), E>>,
        wrists: impl Fn(usize) -> Option<&'w BodyWrists>,
        mut each: impl FnMut(usize, RgbImage, T, Vec<Hand>) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        let mut frames = frames.into_iter();
        let mut state = Tracking::default();
        let mut next = frames.next();
        let mut t = 0;
        while let Some(cur) = next.take() {
            let (img, kept) = cur?;
            next = frames.next();
            let ahead = match &next {
                Some(Ok((n, _))) => Some(n),
                _ => None,
            };
            let hands = self.hands(&img, ahead, wrists(t), Some(&mut state))?;
            each(t, img, kept, hands)?;
            t += 1;
        }
        Ok(())
    }
}

/// `hands`' world landmarks in the body's frame where `wrists` has 3D wrists (each hand's world
/// landmarks placed at its side's 3D wrist), and the frame they are then in. Errors where a
/// hand's side has no 3D wrist while the other side has one.
pub fn place_in_body(mut hands: Vec<Hand>, wrists: Option<&BodyWrists>) -> std::result::Result<(WorldFrame, Vec<Hand>), String> {
    let Some(w) = wrists else {
        return Ok((WorldFrame::Hand, hands));
    };
    if w.left_3d.is_none() && w.right_3d.is_none() {
        return Ok((WorldFrame::Hand, hands));
    }
    for h in &mut hands {
        let anchor = match h.side {
            HandSide::Left => w.left_3d,
            HandSide::Right => w.right_3d,
        };
        match anchor {
            Some(p) => h.world = into_body_frame(&h.world, p),
            None => return Err(format!("a 3D body with a {:?} wrist missing; give both 3D wrists or none", h.side)),
        }
    }
    Ok((WorldFrame::Body, hands))
}
