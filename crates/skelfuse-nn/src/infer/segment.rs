//! Labelling every frame of a continuous recording with a run: windows of `window` frames every
//! `stride` frames are encoded (on worker threads) and classified in batches; a frame then takes
//!
//! - offline, the mean probabilities of every window that speaks for it: a window speaks for
//!   `window` frames centred on its label frame (the window itself for windows labelled by
//!   their centre frame; for windows labelled by their last frame, as an online model is
//!   trained, the frames around that last frame), and a frame no window speaks for takes the
//!   nearest frame that one does;
//! - online (causal), the probabilities of the latest window that ends at or before it (a
//!   frame before the first window's end has none and takes the fallback class);
//!
//! its label is the most probable class, and smoothing removes segments shorter than
//! `min_segment` frames ([`skelfuse_core::segmentation::remove_short_segments`] offline,
//! [`skelfuse_core::segmentation::debounce`] online, which looks at no later frame).

use crate::error::{NnError, Result};
use crate::infer::classifier::Classifier;
use crate::run::encoder::EncoderState;
use serde::Serialize;
use skelfuse_core::encode::{encode, EncodedImage};
use skelfuse_core::segmentation::{debounce, remove_short_segments};
use skelfuse_core::{Clip, Sequence};
use skelfuse_data::windows::WindowLabel;
use std::time::Instant;

/// How a recording is labelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct SegmentOptions {
    /// Frames per window (what the run was trained on).
    pub window: usize,
    /// Frames between window starts.
    pub stride: usize,
    /// Causal labelling (see the module's documentation).
    pub online: bool,
    /// Which frame of a window its label is about (what the run was trained on; a run trained
    /// on clips speaks for the whole window, as [`WindowLabel::Centre`]).
    pub label: WindowLabel,
    /// Segments shorter than this are removed (0 or 1: no smoothing).
    pub min_segment: usize,
    /// Windows per forward pass.
    pub batch: usize,
    /// Encoding threads (0: one per core).
    pub threads: usize,
}

/// Where the time of a labelling went.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct SegmentTiming {
    pub windows: usize,
    pub encode_s: f64,
    pub model_s: f64,
}

impl SegmentTiming {
    pub fn add(&mut self, o: &SegmentTiming) {
        self.windows += o.windows;
        self.encode_s += o.encode_s;
        self.model_s += o.model_s;
    }
}

/// One recording's labels: per frame the smoothed class, the class before smoothing and the
/// probability of the smoothed class (0 where no window gave the frame probabilities).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLabels {
    pub labels: Vec<usize>,
    pub raw: Vec<usize>,
    pub confidence: Vec<f32>,
}

/// The first frames of the windows over `frames` frames: every `stride` frames, and offline
/// also the last whole window, so that every frame is covered. Errors where the recording is
/// shorter than a window.
pub fn window_starts(frames: usize, opts: &SegmentOptions) -> Result<Vec<usize>> {
    if opts.window == 0 || opts.stride == 0 {
        return Err(NnError::Config(format!("window {} and stride {} must be at least 1", opts.window, opts.stride)));
    }
    let Some(last) = frames.checked_sub(opts.window) else {
        return Err(NnError::Config(format!("{frames} frames are fewer than one window of {}", opts.window)));
    };
    let mut starts: Vec<usize> = (0..=last).step_by(opts.stride).collect();
    if !opts.online && starts.last() != Some(&last) {
        starts.push(last);
    }
    Ok(starts)
}

/// `clip`'s frames `start..start + len` (every view cut alike).
fn cut(clip: &Clip, start: usize, len: usize) -> Result<Clip> {
    let c = |s: &Sequence| s.slice(start, start + len);
    Ok(Clip {
        id: clip.id.clone(),
        label: clip.label,
        person: clip.person.clone(),
        source: clip.source.clone(),
        body: c(&clip.body)?,
        left_hand: clip.left_hand.as_ref().map(c).transpose()?,
        right_hand: clip.right_hand.as_ref().map(c).transpose()?,
    })
}

/// The softmax probabilities `[windows][classes]` of the windows at `starts` of `clip` (a
/// whole recording, assembled under the run's selection).
pub fn window_probabilities(
    model: &Classifier,
    enc: &EncoderState,
    clip: &Clip,
    starts: &[usize],
    opts: &SegmentOptions,
) -> Result<(Vec<Vec<f32>>, SegmentTiming)> {
    let mut timing = SegmentTiming { windows: starts.len(), ..SegmentTiming::default() };
    let mut out = Vec::with_capacity(starts.len());
    let threads = crate::run::encoder::encoding_threads(opts.threads).max(1);
    for batch in starts.chunks(opts.batch.max(1)) {
        let t0 = Instant::now();
        let per = batch.len().div_ceil(threads);
        let encoded: Vec<Result<Vec<Vec<EncodedImage>>>> = std::thread::scope(|scope| {
            let jobs: Vec<_> = batch
                .chunks(per.max(1))
                .map(|part| {
                    scope.spawn(move || -> Result<Vec<Vec<EncodedImage>>> {
                        part.iter().map(|&s| Ok(encode(&cut(clip, s, opts.window)?, &enc.stats, &enc.encode)?)).collect()
                    })
                })
                .collect();
            jobs.into_iter().map(|j| j.join().unwrap_or_else(|_| Err(NnError::Config("an encoding thread panicked".into())))).collect()
        });
        let mut windows: Vec<Vec<EncodedImage>> = Vec::with_capacity(batch.len());
        for part in encoded {
            windows.extend(part?);
        }
        let xs = crate::infer::classifier::batch(&windows);
        timing.encode_s += t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        out.extend(model.probabilities(&xs)?);
        timing.model_s += t1.elapsed().as_secs_f64();
    }
    Ok((out, timing))
}

/// Per-frame labels of a recording of `frames` frames from its windows' probabilities (see
/// the module's documentation); `fallback` is the class of frames no window speaks for.
pub fn label_frames(frames: usize, starts: &[usize], probs: &[Vec<f32>], fallback: usize, opts: &SegmentOptions) -> FrameLabels {
    labels_of(&frame_probabilities(frames, starts, probs, opts), fallback, opts)
}

/// Per-frame probabilities of a recording of `frames` frames from its windows' (see the
/// module's documentation); None for a frame no window speaks for.
pub fn frame_probabilities(frames: usize, starts: &[usize], probs: &[Vec<f32>], opts: &SegmentOptions) -> Vec<Option<Vec<f32>>> {
    let classes = probs.first().map_or(0, Vec::len);
    let mut frame_probs: Vec<Option<Vec<f32>>> = vec![None; frames];
    if opts.online {
        // Windows in start order end in that order: each speaks from its last frame on.
        for (k, &s) in starts.iter().enumerate() {
            let from = s + opts.window - 1;
            let to = starts.get(k + 1).map_or(frames, |&n| n + opts.window - 1).min(frames);
            for p in frame_probs.iter_mut().take(to).skip(from) {
                *p = Some(probs[k].clone());
            }
        }
    } else {
        let mut sums = vec![vec![0f32; classes]; frames];
        let mut counts = vec![0u32; frames];
        for (&s, p) in starts.iter().zip(probs) {
            // The `window` frames centred on the label frame.
            let from = opts.label.frame(s, opts.window).saturating_sub(opts.window / 2);
            for t in from..(from + opts.window).min(frames) {
                sums[t].iter_mut().zip(p).for_each(|(a, b)| *a += b);
                counts[t] += 1;
            }
        }
        let spoken: Vec<usize> = (0..frames).filter(|&t| counts[t] > 0).collect();
        for (t, fp) in frame_probs.iter_mut().enumerate() {
            // The frame itself, or the nearest one a window speaks for.
            let k = spoken.partition_point(|&u| u < t);
            let near = match (k.checked_sub(1).map(|j| spoken[j]), spoken.get(k).copied()) {
                (_, Some(u)) if u == t => Some(u),
                (Some(a), Some(b)) => Some(if t - a <= b - t { a } else { b }),
                (a, b) => a.or(b),
            };
            if let Some(u) = near {
                *fp = Some(sums[u].iter().map(|v| v / counts[u] as f32).collect());
            }
        }
    }
    frame_probs
}

/// Per-frame labels from per-frame probabilities: the most probable class (`fallback` where a
/// frame has none), smoothed as `opts` says.
pub fn labels_of(frame_probs: &[Option<Vec<f32>>], fallback: usize, opts: &SegmentOptions) -> FrameLabels {
    let raw: Vec<usize> = frame_probs.iter().map(|p| p.as_ref().map_or(fallback, |p| argmax(p).unwrap_or(fallback))).collect();
    let labels = if opts.min_segment <= 1 {
        raw.clone()
    } else if opts.online {
        debounce(&raw, opts.min_segment)
    } else {
        remove_short_segments(&raw, opts.min_segment)
    };
    let confidence = labels.iter().zip(frame_probs).map(|(&l, p)| p.as_ref().map_or(0.0, |p| p[l])).collect();
    FrameLabels { labels, raw, confidence }
}

/// The most probable class (the first of equal ones).
pub fn argmax(p: &[f32]) -> Option<usize> {
    p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0))).map(|(k, _)| k)
}

/// A segment decided while a stream runs: its class, frames `start..=end`, mean probability of
/// its class over them, and the frame at which it was decided (the input frame whose window
/// made the next segment start; the last frame for the segment a stream ends in).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DecidedSegment {
    pub class: usize,
    pub start_frame: usize,
    pub end_frame: usize,
    pub confidence: f64,
    pub decided_frame: usize,
}

impl DecidedSegment {
    /// The segment as the printed lines give it: `{"class", "start_frame", "end_frame",
    /// "confidence", "decided_frame"}` (0-based, end inclusive; `classes` names the class).
    pub fn to_json(&self, classes: &[String]) -> serde_json::Value {
        serde_json::json!({"class": classes[self.class], "start_frame": self.start_frame, "end_frame": self.end_frame,
                           "confidence": self.confidence, "decided_frame": self.decided_frame})
    }
}

/// Segments decided as a stream's window outputs come, by the online rule of [`label_frames`]
/// and the causal smoothing of [`debounce`]: the segments it gives are exactly those of
/// `segment --online` on the same windows. A segment is decided when the next one has lasted
/// `min_segment` frames (the delay the smoothing adds).
#[derive(Debug, Clone)]
pub struct OnlineSegmenter {
    min_segment: usize,
    fallback: usize,
    /// The next frame to label, and the latest window's probabilities.
    next: usize,
    latest: Option<Vec<f32>>,
    last_raw: Option<usize>,
    streak: usize,
    /// The open segment: class, first frame, summed probability of its class.
    open: Option<(usize, usize, f64)>,
}

impl OnlineSegmenter {
    /// `fallback` labels the frames before the first window ends.
    pub fn new(min_segment: usize, fallback: usize) -> Self {
        Self { min_segment, fallback, next: 0, latest: None, last_raw: None, streak: 0, open: None }
    }

    /// The window that ends at frame `end` gave `probs`: the frames up to `end` are labelled
    /// (those before it by the window before), and the segments this decides are returned.
    pub fn push_window(&mut self, end: usize, probs: &[f32]) -> Vec<DecidedSegment> {
        let mut out = Vec::new();
        while self.next < end {
            self.label_next(&mut out);
        }
        if self.next == end {
            self.latest = Some(probs.to_vec());
            self.label_next(&mut out);
        }
        out
    }

    /// The segment not yet decided: its class and first frame; and the frames labelled so far.
    pub fn open(&self) -> (Option<(usize, usize)>, usize) {
        (self.open.map(|(class, start, _)| (class, start)), self.next)
    }

    /// The stream ended after `frames` frames: the rest are labelled and the open segment is
    /// decided too.
    pub fn finish(&mut self, frames: usize) -> Vec<DecidedSegment> {
        let mut out = Vec::new();
        while self.next < frames {
            self.label_next(&mut out);
        }
        if let Some((class, start, sum)) = self.open.take() {
            let end = self.next.saturating_sub(1);
            out.push(DecidedSegment { class, start_frame: start, end_frame: end, confidence: sum / (end + 1 - start) as f64, decided_frame: end });
        }
        out
    }

    fn label_next(&mut self, out: &mut Vec<DecidedSegment>) {
        let t = self.next;
        let raw = self.latest.as_deref().and_then(argmax).unwrap_or(self.fallback);
        self.streak = if self.last_raw == Some(raw) { self.streak + 1 } else { 1 };
        self.last_raw = Some(raw);
        match self.open {
            None => self.open = Some((raw, t, 0.0)),
            Some((class, start, sum)) if raw != class && self.streak >= self.min_segment.max(1) => {
                out.push(DecidedSegment { class, start_frame: start, end_frame: t - 1, confidence: sum / (t - start) as f64, decided_frame: t });
                self.open = Some((raw, t, 0.0));
            }
            Some(_) => {}
        }
        if let (Some((class, _, sum)), Some(p)) = (self.open.as_mut(), self.latest.as_ref()) {
            *sum += p[*class] as f64;
        }
        self.next += 1;
    }
}

/// Labels every frame of `clip` (a whole recording, assembled under the run's selection).
pub fn segment_clip(model: &Classifier, enc: &EncoderState, clip: &Clip, fallback: usize, opts: &SegmentOptions) -> Result<(FrameLabels, SegmentTiming)> {
    let (probs, timing) = clip_probabilities(model, enc, clip, opts)?;
    Ok((labels_of(&probs, fallback, opts), timing))
}

/// The per-frame probabilities of `clip` (a whole recording, assembled under the run's
/// selection), before labelling.
pub fn clip_probabilities(model: &Classifier, enc: &EncoderState, clip: &Clip, opts: &SegmentOptions) -> Result<(Vec<Option<Vec<f32>>>, SegmentTiming)> {
    let frames = clip.body.frames();
    let starts = window_starts(frames, opts).map_err(|e| NnError::Config(format!("{}: {e}", clip.id)))?;
    let (probs, timing) = window_probabilities(model, enc, clip, &starts, opts)?;
    Ok((frame_probabilities(frames, &starts, &probs, opts), timing))
}

/// Per-frame probabilities with every frame filled: a frame without any takes `fallback` for
/// certain (what the labelling gives it).
pub fn filled(probs: &[Option<Vec<f32>>], classes: usize, fallback: usize) -> Vec<Vec<f32>> {
    probs
        .iter()
        .map(|p| {
            p.clone().unwrap_or_else(|| {
                let mut one = vec![0.0; classes];
                one[fallback] = 1.0;
                one
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(window: usize, stride: usize, online: bool) -> SegmentOptions {
        SegmentOptions { window, stride, online, label: WindowLabel::Centre, min_segment: 0, batch: 8, threads: 1 }
    }

    #[test]
    fn online_a_frame_takes_a_window_that_ended_less_than_a_stride_before_it() {
        // Each window's probabilities name it, so a frame's confidence says which window spoke.
        for (frames, window, stride) in [(50, 8, 3), (41, 5, 5), (30, 6, 1), (33, 4, 7)] {
            let o = opts(window, stride, true);
            let starts = window_starts(frames, &o).unwrap();
            let probs: Vec<Vec<f32>> = (0..starts.len()).map(|k| vec![k as f32, 0.0]).collect();
            let got = label_frames(frames, &starts, &probs, 1, &o);
            for t in window - 1..frames {
                let k = got.confidence[t] as usize;
                let end = starts[k] + window - 1;
                assert!(end <= t && t - end < stride, "frame {t}: window ending {end} (stride {stride})");
            }
        }
    }

    #[test]
    fn the_online_segmenter_decides_the_segments_of_the_online_labels() {
        // Pseudo-random window outputs over three classes; the segmenter, fed window by window,
        // gives the segments of `label_frames` online and `debounce`, and their confidences.
        for (frames, window, stride, min) in [(120, 8, 3, 4), (97, 5, 1, 6), (60, 12, 5, 1), (40, 6, 2, 30)] {
            let mut o = opts(window, stride, true);
            o.min_segment = min;
            let starts = window_starts(frames, &o).unwrap();
            let probs: Vec<Vec<f32>> = (0..starts.len())
                .map(|k| {
                    let c = (k * 7 / 5 + k / 4) % 3;
                    (0..3).map(|j| if j == c { 0.6 } else { 0.2 } + 0.01 * ((k + j) % 3) as f32).collect()
                })
                .collect();
            let want = label_frames(frames, &starts, &probs, 2, &o);
            let mut seg = OnlineSegmenter::new(min, 2);
            let mut got = Vec::new();
            for (k, &s) in starts.iter().enumerate() {
                got.extend(seg.push_window(s + window - 1, &probs[k]));
            }
            got.extend(seg.finish(frames));
            let expect = skelfuse_core::segmentation::segments(&want.labels);
            assert_eq!(got.len(), expect.len(), "{frames} {window} {stride} {min}");
            for (g, e) in got.iter().zip(&expect) {
                assert_eq!((g.class, g.start_frame, g.end_frame), (e.class, e.start, e.end));
                let mean = want.confidence[e.start..=e.end].iter().map(|&v| v as f64).sum::<f64>() / e.len() as f64;
                assert!((g.confidence - mean).abs() < 1e-6, "{} vs {mean}", g.confidence);
                assert!(g.decided_frame >= g.end_frame && g.decided_frame <= g.end_frame + min.max(1));
            }
        }
    }

    #[test]
    fn windows_cover_every_frame_offline() {
        assert_eq!(window_starts(10, &opts(4, 3, false)).unwrap(), [0, 3, 6]);
        assert_eq!(window_starts(11, &opts(4, 3, false)).unwrap(), [0, 3, 6, 7]);
        assert_eq!(window_starts(11, &opts(4, 3, true)).unwrap(), [0, 3, 6]);
        assert!(window_starts(3, &opts(4, 1, false)).is_err());
    }

    #[test]
    fn offline_frames_average_their_windows_and_online_frames_take_the_last_ended_window() {
        // Windows of 4 at 0 and 2 over 6 frames; two classes.
        let probs = vec![vec![0.9, 0.1], vec![0.2, 0.8]];
        let off = label_frames(6, &[0, 2], &probs, 0, &opts(4, 2, false));
        // Frames 2 and 3 average (0.55, 0.45).
        assert_eq!(off.labels, [0, 0, 0, 0, 1, 1]);
        assert!((off.confidence[2] - 0.55).abs() < 1e-6 && (off.confidence[5] - 0.8).abs() < 1e-6);
        // Labelled by their last frames (3 and 5), the windows speak for frames 1-4 and 3-6: frame 0
        // takes frame 1's, frames 3 and 4 average, frame 5 is the second window's.
        let last = SegmentOptions { label: WindowLabel::Last, ..opts(4, 2, false) };
        let shifted = label_frames(6, &[0, 2], &probs, 1, &last);
        assert_eq!(shifted.labels, [0, 0, 0, 0, 0, 1]);
        assert!((shifted.confidence[0] - 0.9).abs() < 1e-6 && (shifted.confidence[4] - 0.55).abs() < 1e-6);
        assert!((shifted.confidence[5] - 0.8).abs() < 1e-6);
        let on = label_frames(6, &[0, 2], &probs, 1, &opts(4, 2, true));
        // Frames 0-2: no window has ended (fallback 1); 3-4: window 0; 5: window 1.
        assert_eq!(on.labels, [1, 1, 1, 0, 0, 1]);
        assert_eq!(on.confidence[..3], [0.0, 0.0, 0.0]);
        assert!((on.confidence[3] - 0.9).abs() < 1e-6);
    }
}
