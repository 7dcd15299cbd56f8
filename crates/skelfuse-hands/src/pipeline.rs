//! MediaPipe's hand pipeline on one image (what legacy `mp.solutions.hands` does in static image
//! mode): letterbox to 192 x 192, palm detection (score 0.5, weighted NMS at IoU 0.3), at most
//! `max_hands` palms by score, a hand rectangle per palm, the rotated 224 x 224 crop, hand
//! landmarks kept where presence is at least 0.5, projected back onto the image. In video mode
//! ([`Pipeline::track`], `static_image_mode=False`) the previous frame's landmarks give the hand
//! regions, and palms are detected only while fewer than `max_hands` hands are tracked.
//!
//! Handedness: the landmark model, like MediaPipe's legacy solution, labels hands as if the
//! image were mirrored (a selfie camera). skelfuse reports the person's own side for an
//! unmirrored camera (a fixed camera at a workbench), i.e. MediaPipe's "Left" is `right`;
//! [`Options::mirrored`] keeps MediaPipe's labels.

use crate::palm::{anchors, decode, weighted_nms, Anchor, AnchorOptions, Letterbox};
use crate::roi::{project_landmarks, rotate_world, Rect};
use crate::runtime::Models;
use crate::select::{Hand, HandSide};
use crate::warp::{crop, letterbox_rect, Border};
use crate::Result;
use image::RgbImage;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    pub max_hands: usize,
    /// Palm score threshold (MediaPipe's min_detection_confidence, default 0.5).
    pub min_palm_score: f32,
    /// Hand presence threshold of the landmark model (default 0.5).
    pub min_presence: f32,
    /// The input images are mirrored (selfie camera): keep MediaPipe's handedness labels.
    pub mirrored: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self { max_hands: 2, min_palm_score: 0.5, min_presence: 0.5, mirrored: false }
    }
}

/// Video-mode state: the hand regions the previous frame's landmarks give, and the palms of
/// the next frame where [`Pipeline::track_ahead`] looks for them ahead of time.
#[derive(Debug, Default)]
pub struct Tracking {
    pub rects: Vec<Rect>,
    /// Palm regions of the frame the next call is given (the `next` of the call before), being
    /// detected on a thread of their own.
    pub ahead: Option<Ahead>,
}

/// Palm detection of a frame ahead of its turn, on a thread of its own: it goes on past the
/// end of the call that started it, beside the next frame's landmarks.
pub struct Ahead(std::thread::JoinHandle<Result<Vec<(Rect, f32)>>>);

impl Ahead {
    /// Starts detecting the palms of `img` (its letterboxed input cut here, the model run on
    /// the new thread).
    fn start(models: &Arc<Models>, anchors: &Arc<[Anchor]>, img: &RgbImage, o: &Options) -> Self {
        let (input, w, h) = palm_input(img);
        let (models, anchors, o) = (Arc::clone(models), Arc::clone(anchors), *o);
        Self(std::thread::spawn(move || {
            // Looking ahead gives way to the frame at hand.
            lower_priority();
            palms_of_input(&models, &anchors, &input, w, h, &o)
        }))
    }

    /// The palms, once found.
    fn wait(self) -> Result<Vec<(Rect, f32)>> {
        self.0.join().expect("a palm thread panicked")
    }

    fn done(&self) -> bool {
        self.0.is_finished()
    }
}

impl std::fmt::Debug for Ahead {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.done() { "Ahead(done)" } else { "Ahead(running)" })
    }
}

/// A palm-detection and landmark pipeline with its anchors.
pub struct Pipeline {
    pub models: Arc<Models>,
    anchors: Arc<[Anchor]>,
    pub options: Options,
    /// Model runs independent of each other within a frame run side by side, a thread each
    /// (a frame's hands, the next frame's palms in [`Pipeline::track_ahead`]). Off, every model
    /// runs on the calling thread: what a caller keeping other frames or recordings in flight
    /// on every core wants, where the extra threads only add switching and looked-ahead palms
    /// the next frame may not need. The hands are the same either way.
    pub overlap: bool,
}

/// The hand rectangles (in pixels) of the palms found in `img`, best first.
pub fn palm_rects(models: &Models, anchors: &[Anchor], img: &RgbImage, o: &Options) -> Result<Vec<(Rect, f32)>> {
    let (input, w, h) = palm_input(img);
    palms_of_input(models, anchors, &input, w, h, o)
}

/// The palm model's input for `img` (the whole image letterboxed into 192 x 192, zero borders),
/// with the image's width and height.
fn palm_input(img: &RgbImage) -> (Vec<f32>, usize, usize) {
    let (w, h) = (img.width() as usize, img.height() as usize);
    (crop(img, &letterbox_rect(w, h), 192, Border::Zero), w, h)
}

/// [`palm_rects`] of a `w` x `h` image from its letterboxed 192 x 192 input.
fn palms_of_input(models: &Models, anchors: &[Anchor], input: &[f32], w: usize, h: usize, o: &Options) -> Result<Vec<(Rect, f32)>> {
    let (raw, logits) = models.palm(input)?;
    let palms = weighted_nms(decode::<7>(&raw, &logits, anchors, 192.0, o.min_palm_score), 0.3);
    let lb = Letterbox::new(w, h);
    let (fw, fh) = (w as f32, h as f32);
    Ok(palms
        .iter()
        .take(o.max_hands)
        .map(|p| {
            let p = lb.remove_palm(p);
            let px = |k: usize| [p.keypoints[k][0] * fw, p.keypoints[k][1] * fh];
            (Rect::from_palm([p.xmin * fw, p.ymin * fh, p.xmax * fw, p.ymax * fh], px(0), px(2)), p.score)
        })
        .collect())
}

/// Lowers the calling thread's priority (nice 10; on Linux each thread has its own, elsewhere
/// nothing changes), for work done ahead of its turn: it then runs on cores the work at hand
/// leaves idle.
pub fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority on this thread's own id; it only lowers its priority.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 10);
    }
}

/// A frame's palms in [`Pipeline::track_ahead`]: found, being found on the thread that looked
/// ahead, or being found on a scoped thread of this call.
enum Palms<'scope> {
    Known(Vec<(Rect, f32)>),
    Ahead(Ahead),
    Detecting(std::thread::ScopedJoinHandle<'scope, Result<Vec<(Rect, f32)>>>),
}

impl Palms<'_> {
    /// The palms, once found.
    fn wait(self) -> Result<Vec<(Rect, f32)>> {
        match self {
            Palms::Known(palms) => Ok(palms),
            Palms::Ahead(ahead) => ahead.wait(),
            Palms::Detecting(handle) => handle.join().expect("a palm thread panicked"),
        }
    }
}

/// A frame's hand regions as MediaPipe merges them: palms first, then the tracked regions
/// (with their index in `tracked`), each new region removing the earlier ones it overlaps
/// (IoU above 0.5).
fn merge_regions(palms: &[(Rect, f32)], tracked: &[Rect]) -> Vec<(Rect, Option<usize>)> {
    let mut regions: Vec<(Rect, Option<usize>)> = Vec::new();
    let candidates = palms.iter().map(|(r, _)| (*r, None)).chain(tracked.iter().enumerate().map(|(i, r)| (*r, Some(i))));
    for (r, t) in candidates {
        regions.retain(|(o, _)| r.iou(o) <= 0.5);
        regions.push((r, t));
    }
    regions
}

impl Pipeline {
    /// A pipeline whose independent model runs overlap ([`Pipeline::overlap`] on).
    pub fn new(models: Models, options: Options) -> Self {
        Self { models: Arc::new(models), anchors: anchors(&AnchorOptions::palm()).into(), options, overlap: true }
    }

    /// The hand in `rect` of `img`, where the landmark model finds one (presence at least
    /// `min_presence`); landmarks in pixels of `img`, `filled` false.
    pub fn hand_in(&self, img: &RgbImage, rect: &Rect) -> Result<Option<Hand>> {
        let lm = self.models.landmark(&crop(img, rect, 224, Border::Replicate))?;
        let presence = lm.presence;
        if presence < self.options.min_presence {
            return Ok(None);
        }
        // Above 0.5: MediaPipe's "Left", which is the right hand of an unmirrored image.
        let mp_left = lm.handedness > 0.5;
        let side = match (mp_left, self.options.mirrored) {
            (true, false) | (false, true) => HandSide::Right,
            _ => HandSide::Left,
        };
        Ok(Some(Hand { side, score: presence, landmarks: project_landmarks(&lm.landmarks, rect, 224.0), world: rotate_world(&lm.world, rect), filled: false }))
    }

    /// Hands in `img` (landmarks in its pixels), best palm first; `filled` is false.
    pub fn detect(&self, img: &RgbImage) -> Result<Vec<Hand>> {
        let mut out = Vec::new();
        for (rect, _) in palm_rects(&self.models, &self.anchors, img, &self.options)? {
            out.extend(self.hand_in(img, &rect)?);
        }
        Ok(out)
    }

    /// Hands in the next frame of a video (MediaPipe's video mode, `static_image_mode=False`):
    /// each hand of the previous frame is looked for in the region its landmarks give
    /// ([`Rect::from_landmarks`]); palm detection runs only while fewer than `max_hands` hands
    /// are tracked, and a detected region overlapping a tracked one (IoU above 0.5) gives way
    /// to it. A hand whose presence drops below `min_presence` is lost. `state` carries the
    /// regions from frame to frame (start with `Tracking::default()` for each video).
    pub fn track(&self, img: &RgbImage, state: &mut Tracking) -> Result<Vec<Hand>> {
        self.track_ahead(img, None, state)
    }

    /// [`Self::track`] on `img`, with `next` the frame the next call will be given (the
    /// caller's promise): where this frame needed palm detection, `next`'s palms are detected
    /// on a thread of their own from the start of this call until they are found, beside this
    /// frame's landmarks and, past the end of this call, the next frame's ([`Tracking::ahead`]).
    /// The hands are those of [`Self::track`] on every frame: only independent model runs are
    /// moved earlier and run side by side (a thread each), none is left out or changed. Where
    /// this frame's palms are found by the start of the call, all its regions' landmarks run
    /// side by side; where they are not, the tracked regions' landmarks run beside the palm
    /// detection, then the new regions'. With [`Pipeline::overlap`] off, `next` is not used
    /// and every model runs on the calling thread, one after the other.
    pub fn track_ahead(&self, img: &RgbImage, next: Option<&RgbImage>, state: &mut Tracking) -> Result<Vec<Hand>> {
        let need_palms = state.rects.len() < self.options.max_hands;
        // Palms looked for ahead that this frame does not need are left to finish unread.
        let pending = std::mem::take(&mut state.ahead).filter(|_| need_palms);
        let tracked = std::mem::take(&mut state.rects);
        if let Some(n) = next.filter(|_| self.overlap && need_palms) {
            state.ahead = Some(Ahead::start(&self.models, &self.anchors, n, &self.options));
        }
        let palm_job = |im: &RgbImage| palm_rects(&self.models, &self.anchors, im, &self.options);
        let hand_job = |r: &Rect| self.hand_in(img, r);
        std::thread::scope(|scope| {
            // This frame's palms: none needed, found (ahead or now), or being found (ahead, or
            // from now) beside the tracked regions' landmarks.
            let palms = match (need_palms, pending) {
                (false, _) => Palms::Known(Vec::new()),
                (true, Some(a)) if a.done() || tracked.is_empty() => Palms::Known(a.wait()?),
                (true, Some(a)) => Palms::Ahead(a),
                (true, None) if tracked.is_empty() || !self.overlap => Palms::Known(palm_job(img)?),
                (true, None) => Palms::Detecting(scope.spawn(move || palm_job(img))),
            };
            let (regions, results) = match palms {
                Palms::Known(palms) => {
                    let regions = merge_regions(&palms, &tracked);
                    let rects: Vec<Rect> = regions.iter().map(|(r, _)| *r).collect();
                    let results = self.run_each(scope, &rects, hand_job);
                    (regions, results)
                }
                later => {
                    let tracked_hands = self.run_each(scope, &tracked, hand_job);
                    let palms = later.wait()?;
                    let regions = merge_regions(&palms, &tracked);
                    let fresh: Vec<Rect> = regions.iter().filter(|(_, t)| t.is_none()).map(|(r, _)| *r).collect();
                    let mut fresh_hands = self.run_each(scope, &fresh, hand_job).into_iter();
                    let mut tracked_hands: Vec<Option<Result<Option<Hand>>>> = tracked_hands.into_iter().map(Some).collect();
                    let results = regions
                        .iter()
                        .map(|(_, t)| match t {
                            Some(i) => tracked_hands[*i].take().expect("each tracked region once"),
                            None => fresh_hands.next().expect("a result per new region"),
                        })
                        .collect();
                    (regions, results)
                }
            };
            debug_assert_eq!(regions.len(), results.len());
            let mut hands = Vec::with_capacity(results.len());
            for h in results {
                if let Some(h) = h? {
                    state.rects.push(Rect::from_landmarks(&h.landmarks));
                    hands.push(h);
                }
            }
            Ok(hands)
        })
    }

    /// `f` on every item, results in order: where there are several and [`Pipeline::overlap`]
    /// is on, side by side (the first on the calling thread, the others a scoped thread each).
    fn run_each<'scope, 'env, T: Copy + Send + 'scope, R: Send + 'scope>(
        &self,
        scope: &'scope std::thread::Scope<'scope, 'env>,
        items: &[T],
        f: impl Fn(&T) -> R + Send + Sync + Copy + 'scope,
    ) -> Vec<R> {
        if items.len() < 2 || !self.overlap {
            return items.iter().map(f).collect();
        }
        // The first on this thread: it holds a core already, the new threads go to others.
        let runs: Vec<_> = items[1..].iter().map(|&x| scope.spawn(move || f(&x))).collect();
        let first = f(&items[0]);
        std::iter::once(first).chain(runs.into_iter().map(|h| h.join().expect("a landmark thread panicked"))).collect()
    }

    /// Hands in the `size` x `size` patch of `img` centred on `(cx, cy)` (shifted to lie inside
    /// the image where it can; the whole image where it is smaller), landmarks in pixels of `img`.
    pub fn detect_around(&self, img: &RgbImage, cx: f32, cy: f32, size: u32) -> Result<Vec<Hand>> {
        let (w, h) = (img.width(), img.height());
        let (pw, ph) = (size.min(w), size.min(h));
        let x0 = (cx - pw as f32 / 2.0).round().clamp(0.0, (w - pw) as f32) as u32;
        let y0 = (cy - ph as f32 / 2.0).round().clamp(0.0, (h - ph) as f32) as u32;
        let patch = image::imageops::crop_imm(img, x0, y0, pw, ph).to_image();
        let mut hands = self.detect(&patch)?;
        for hand in &mut hands {
            for p in &mut hand.landmarks {
                p[0] += x0 as f32;
                p[1] += y0 as f32;
            }
        }
        Ok(hands)
    }
}
