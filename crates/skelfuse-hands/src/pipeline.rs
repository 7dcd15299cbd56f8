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
/// the next frame where [`Pipeline::track_ahead`] found them ahead of time.
#[derive(Debug, Clone, Default)]
pub struct Tracking {
    pub rects: Vec<Rect>,
    /// Palm regions of the frame the next call is given (the `next` of the call before).
    pub ahead: Option<Vec<(Rect, f32)>>,
}

/// A palm-detection and landmark pipeline with its anchors.
pub struct Pipeline {
    pub models: Models,
    anchors: Vec<Anchor>,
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
    let (w, h) = (img.width() as usize, img.height() as usize);
    let input = crop(img, &letterbox_rect(w, h), 192, Border::Zero);
    let (raw, logits) = models.palm(&input)?;
    let palms = weighted_nms(decode(&raw, &logits, anchors, 192.0, o.min_palm_score), 0.3);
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
        Self { models, anchors: anchors(&AnchorOptions::palm()), options, overlap: true }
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
    /// at the same time as this frame's landmarks, for the next call to use if it needs them.
    /// The hands are those of [`Self::track`] on every frame: only independent model runs are
    /// moved earlier and run side by side (a thread each), none is left out or changed. Where
    /// this frame's palms are known at the start (found ahead), all its regions' landmarks run
    /// side by side; where they are not, the tracked regions' landmarks run beside this frame's
    /// palm detection, then the new regions'. With [`Pipeline::overlap`] off, `next` is not
    /// used and every model runs on the calling thread, one after the other.
    pub fn track_ahead(&self, img: &RgbImage, next: Option<&RgbImage>, state: &mut Tracking) -> Result<Vec<Hand>> {
        let need_palms = state.rects.len() < self.options.max_hands;
        let ready = std::mem::take(&mut state.ahead);
        let tracked = std::mem::take(&mut state.rects);
        let next = next.filter(|_| self.overlap);
        let palm_job = |im: &RgbImage| palm_rects(&self.models, &self.anchors, im, &self.options);
        let hand_job = |r: &Rect| self.hand_in(img, r);
        // The next frame's palms run from the start to the end of this frame's work.
        std::thread::scope(|scope| {
            let ahead = match next {
                Some(n) if need_palms => Some(scope.spawn(move || palm_job(n))),
                _ => None,
            };
            // This frame's palms: none needed, found ahead, or detected now (beside the tracked
            // regions' landmarks where there are some and models may run side by side).
            let known = match (need_palms, ready) {
                (false, _) => Some(Vec::new()),
                (true, Some(p)) => Some(p),
                (true, None) if tracked.is_empty() || !self.overlap => Some(palm_job(img)?),
                (true, None) => None,
            };
            let (regions, results) = match known {
                Some(palms) => {
                    let regions = merge_regions(&palms, &tracked);
                    let rects: Vec<Rect> = regions.iter().map(|(r, _)| *r).collect();
                    let results = self.run_each(scope, &rects, hand_job);
                    (regions, results)
                }
                None => {
                    let palms = scope.spawn(move || palm_job(img));
                    let tracked_hands = self.run_each(scope, &tracked, hand_job);
                    let palms = palms.join().expect("a palm thread panicked")?;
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
            if let Some(h) = ahead {
                state.ahead = Some(h.join().expect("a palm thread panicked")?);
            }
            Ok(hands)
        })
    }

    /// `f` on every item, one scoped thread each where there are several and
    /// [`Pipeline::overlap`] is on, results in order.
    fn run_each<'scope, 'env, T: Copy + Send + 'scope, R: Send + 'scope>(&self, scope: &'scope std::thread::Scope<'scope, 'env>, items: &[T], f: impl Fn(&T) -> R + Send + Sync + Copy + 'scope) -> Vec<R> {
        if items.len() < 2 || !self.overlap {
            return items.iter().map(f).collect();
        }
        let runs: Vec<_> = items.iter().map(|&x| scope.spawn(move || f(&x))).collect();
        runs.into_iter().map(|h| h.join().expect("a landmark thread panicked")).collect()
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
