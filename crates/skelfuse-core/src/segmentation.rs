//! Temporal action segmentation of frame-labelled recordings: per-frame labels as segments,
//! and the field's metrics as MS-TCN's evaluation (Farha and Gall, CVPR 2019) defines them.
//!
//! - Frame-wise accuracy (MoF): the share of frames whose predicted class is the true one, over
//!   every frame of every recording, background included.
//! - Segmental edit score: `(1 - L / max(n_true, n_pred)) * 100` with `L` the Levenshtein
//!   distance between the recordings' class sequences of segments (background segments left
//!   out), averaged over recordings; 100 where both have no segments.
//! - F1@k (k = 10, 25, 50 percent overlap): each predicted segment (background left out) is
//!   matched to the true segment of its class with the largest IoU; it is a true positive where
//!   that IoU is at least k and that true segment was not matched before, else a false
//!   positive; true segments never matched are false negatives. Counts are summed over the
//!   recordings, then `F1 = 2PR / (P + R)` (0 where undefined).
//! - For online (causal) labelling, the detection delay: for each true segment (not
//!   background), the frames from its start to the first frame inside it where its class is
//!   predicted; segments where it never is are counted as missed. False starts: predicted
//!   segments (not background) that overlap no true segment of their class, per minute.
//!
//! Segments are 0-based with the end frame included. All scores are in percent.

use crate::{CoreError, Result};
use serde::{Deserialize, Serialize};

/// A run of frames with one class: frames `start..=end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    pub class: usize,
    pub start: usize,
    pub end: usize,
}

impl Segment {
    /// Frames in the segment.
    pub fn len(&self) -> usize {
        self.end + 1 - self.start
    }

    /// Never true: a segment holds at least one frame.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Intersection over union of the two frame ranges.
    pub fn iou(&self, o: &Segment) -> f64 {
        let inter = (self.end.min(o.end) + 1).saturating_sub(self.start.max(o.start));
        let union = self.end.max(o.end) + 1 - self.start.min(o.start);
        inter as f64 / union as f64
    }
}

/// The segments of per-frame labels, in order (consecutive frames of one class form one).
pub fn segments(labels: &[usize]) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::new();
    for (t, &c) in labels.iter().enumerate() {
        match out.last_mut() {
            Some(s) if s.class == c => s.end = t,
            _ => out.push(Segment { class: c, start: t, end: t }),
        }
    }
    out
}

/// Offline smoothing: while some segment is shorter than `min` frames (and there is more than
/// one), the shortest (the first of equal ones) takes the class of its longer neighbour (the
/// earlier one on a tie), merging with it.
pub fn remove_short_segments(labels: &[usize], min: usize) -> Vec<usize> {
    let mut segs = segments(labels);
    while segs.len() > 1 {
        let Some((i, _)) = segs.iter().enumerate().filter(|(_, s)| s.len() < min).min_by_key(|(i, s)| (s.len(), *i)) else { break };
        let left = i.checked_sub(1).map(|j| segs[j].len());
        let right = segs.get(i + 1).map(Segment::len);
        let to = match (left, right) {
            (Some(l), Some(r)) if r > l => i + 1,
            (Some(_), _) => i - 1,
            (None, _) => i + 1,
        };
        segs[i].class = segs[to].class;
        // Merge runs of one class again.
        let mut merged: Vec<Segment> = Vec::with_capacity(segs.len());
        for s in segs {
            match merged.last_mut() {
                Some(m) if m.class == s.class => m.end = s.end,
                _ => merged.push(s),
            }
        }
        segs = merged;
    }
    let mut out = Vec::with_capacity(labels.len());
    for s in &segs {
        out.extend(std::iter::repeat_n(s.class, s.len()));
    }
    out
}

/// Online (causal) smoothing: the output keeps its class until another class has been the
/// input for `min` consecutive frames, and switches at that frame (so a switch is decided
/// `min - 1` frames after the input changed; nothing later is looked at).
pub fn debounce(labels: &[usize], min: usize) -> Vec<usize> {
    let mut out = Vec::with_capacity(labels.len());
    let (mut current, mut streak) = (labels.first().copied().unwrap_or(0), 0usize);
    for (t, &c) in labels.iter().enumerate() {
        streak = if t > 0 && c == labels[t - 1] { streak + 1 } else { 1 };
        if c != current && streak >= min.max(1) {
            current = c;
        }
        out.push(current);
    }
    out
}

/// The overlaps F1 is reported at, in percent.
pub const F1_OVERLAPS: [u32; 3] = [10, 25, 50];

/// True positives, false positives and false negatives of segment matching at one overlap.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MatchCounts {
    pub tp: usize,
    pub fp: usize,
    pub fn_: usize,
}

impl MatchCounts {
    /// `2PR / (P + R)` in percent; 0 where precision or recall is undefined or both are 0.
    pub fn f1(&self) -> f64 {
        let p = if self.tp + self.fp > 0 { self.tp as f64 / (self.tp + self.fp) as f64 } else { 0.0 };
        let r = if self.tp + self.fn_ > 0 { self.tp as f64 / (self.tp + self.fn_) as f64 } else { 0.0 };
        if p + r > 0.0 {
            200.0 * p * r / (p + r)
        } else {
            0.0
        }
    }
}

/// What one recording contributes to the metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingScore {
    pub frames: usize,
    pub correct: usize,
    /// Segmental edit score of this recording (percent).
    pub edit: f64,
    /// Matching counts at each of [`F1_OVERLAPS`].
    pub matches: [MatchCounts; 3],
    /// Per class: (true frames, of them predicted right).
    pub class_frames: Vec<(usize, usize)>,
    /// Detection delays (frames) of the true segments whose class was predicted inside them.
    pub delays: Vec<usize>,
    /// True segments (not background) whose class was never predicted inside them.
    pub missed: usize,
    /// Predicted segments (not background) that overlap no true segment of their class.
    pub false_starts: usize,
    /// Per class, the matching counts of its segments alone at each of [`F1_OVERLAPS`]
    /// (segments match only within their class, so these sum to `matches`; zero for the
    /// background).
    #[serde(default)]
    pub class_matches: Vec<[MatchCounts; 3]>,
}

/// Scores one recording: `truth` and `pred` are per-frame class indices below `classes`;
/// `background`, where given, is left out of the segmental scores.
pub fn score(truth: &[usize], pred: &[usize], classes: usize, background: Option<usize>) -> Result<RecordingScore> {
    if truth.len() != pred.len() {
        return Err(CoreError::Shape(format!("{} predicted labels for {} frames", pred.len(), truth.len())));
    }
    if truth.is_empty() {
        return Err(CoreError::Empty("a recording without frames".into()));
    }
    if let Some((t, &c)) = truth.iter().chain(pred).enumerate().find(|(_, &c)| c >= classes) {
        let (which, frame) = if t < truth.len() { ("true", t) } else { ("predicted", t - truth.len()) };
        return Err(CoreError::Shape(format!("frame {frame}: {which} class {c} is not below the {classes} classes")));
    }
    let mut class_frames = vec![(0, 0); classes];
    for (&t, &p) in truth.iter().zip(pred) {
        class_frames[t].0 += 1;
        class_frames[t].1 += usize::from(t == p);
    }
    let correct = class_frames.iter().map(|c| c.1).sum();
    let keep = |s: &Segment| Some(s.class) != background;
    let ts: Vec<Segment> = segments(truth).into_iter().filter(keep).collect();
    let ps: Vec<Segment> = segments(pred).into_iter().filter(keep).collect();
    let edit = edit_score(&ts.iter().map(|s| s.class).collect::<Vec<_>>(), &ps.iter().map(|s| s.class).collect::<Vec<_>>());
    let matches = F1_OVERLAPS.map(|k| match_segments(&ts, &ps, k as f64 / 100.0));
    let (mut delays, mut missed) = (Vec::new(), 0);
    for s in &ts {
        match (s.start..=s.end).find(|&f| pred[f] == s.class) {
            Some(f) => delays.push(f - s.start),
            None => missed += 1,
        }
    }
    let false_starts = ps.iter().filter(|p| !ts.iter().any(|t| t.class == p.class && t.start <= p.end && p.start <= t.end)).count();
    let class_matches = (0..classes)
        .map(|c| {
            let of = |v: &[Segment]| v.iter().filter(|s| s.class == c).copied().collect::<Vec<_>>();
            let (tc, pc) = (of(&ts), of(&ps));
            F1_OVERLAPS.map(|k| match_segments(&tc, &pc, k as f64 / 100.0))
        })
        .collect();
    Ok(RecordingScore { frames: truth.len(), correct, edit, matches, class_frames, delays, missed, false_starts, class_matches })
}

/// `(1 - L / max(n, m)) * 100` for class sequences of `n` and `m` segments (100 where both
/// are empty).
pub fn edit_score(truth: &[usize], pred: &[usize]) -> f64 {
    let (n, m) = (truth.len(), pred.len());
    if n.max(m) == 0 {
        return 100.0;
    }
    let mut row: Vec<usize> = (0..=m).collect();
    for i in 1..=n {
        let mut prev = row[0];
        row[0] = i;
        for j in 1..=m {
            let here = row[j];
            row[j] = if truth[i - 1] == pred[j - 1] { prev } else { 1 + prev.min(row[j]).min(row[j - 1]) };
            prev = here;
        }
    }
    (1.0 - row[m] as f64 / n.max(m) as f64) * 100.0
}

/// Matches predicted to true segments at IoU `overlap` (a fraction), MS-TCN's rule.
fn match_segments(truth: &[Segment], pred: &[Segment], overlap: f64) -> MatchCounts {
    let mut hit = vec![false; truth.len()];
    let mut c = MatchCounts::default();
    for p in pred {
        // The first true segment of the largest IoU among those of p's class.
        let best =
            truth.iter().enumerate().filter(|(_, t)| t.class == p.class).map(|(i, t)| (i, p.iou(t))).fold(None, |b: Option<(usize, f64)>, (i, v)| match b {
                Some((_, bv)) if bv >= v => b,
                _ => Some((i, v)),
            });
        match best {
            Some((i, v)) if v >= overlap && !hit[i] => {
                c.tp += 1;
                hit[i] = true;
            }
            _ => c.fp += 1,
        }
    }
    c.fn_ = hit.iter().filter(|h| !**h).count();
    c
}

/// Metrics over a set of recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentationMetrics {
    pub recordings: usize,
    pub frames: usize,
    /// Frame-wise accuracy over all frames (percent).
    pub mof: f64,
    /// Mean of the recordings' edit scores (percent).
    pub edit: f64,
    /// F1 at 10, 25 and 50 percent overlap, from the summed counts (percent).
    pub f1: [f64; 3],
    /// Per class, the share of its true frames predicted right (percent); None for a class
    /// without true frames.
    pub class_recall: Vec<Option<f64>>,
    /// Per class, F1 at 10, 25 and 50 percent overlap of its segments alone (percent); None
    /// for the background and for a class with neither true nor predicted segments.
    pub class_f1: Vec<Option<[f64; 3]>>,
    /// Mean and median detection delay in frames (None where no segment was found).
    pub delay_mean: Option<f64>,
    pub delay_median: Option<f64>,
    /// True segments whose class was never predicted inside them, and all true segments.
    pub missed: usize,
    pub true_segments: usize,
    /// Predicted segments overlapping no true segment of their class, per minute at `fps`.
    pub false_starts_per_minute: f64,
}

/// Combines recordings' scores (MoF over all frames, edit averaged, F1 from summed counts);
/// `fps` turns false starts into a rate.
pub fn combine(scores: &[RecordingScore], fps: f64) -> Result<SegmentationMetrics> {
    let first = scores.first().ok_or_else(|| CoreError::Empty("no recordings to score".into()))?;
    let classes = first.class_frames.len();
    if scores.iter().any(|s| s.class_frames.len() != classes) {
        return Err(CoreError::Shape("recordings scored with different class counts".into()));
    }
    if fps.is_nan() || fps <= 0.0 {
        return Err(CoreError::Config(format!("{fps} is not a positive frame rate")));
    }
    let frames: usize = scores.iter().map(|s| s.frames).sum();
    let correct: usize = scores.iter().map(|s| s.correct).sum();
    let f1 = [0, 1, 2].map(|k| {
        let c = scores.iter().fold(MatchCounts::default(), |a, s| MatchCounts {
            tp: a.tp + s.matches[k].tp,
            fp: a.fp + s.matches[k].fp,
            fn_: a.fn_ + s.matches[k].fn_,
        });
        c.f1()
    });
    let class_recall = (0..classes)
        .map(|c| {
            let (n, ok) = scores.iter().fold((0, 0), |(n, ok), s| (n + s.class_frames[c].0, ok + s.class_frames[c].1));
            (n > 0).then(|| 100.0 * ok as f64 / n as f64)
        })
        .collect();
    let class_f1 = (0..classes)
        .map(|c| {
            let sum = [0, 1, 2].map(|k| {
                scores.iter().filter_map(|s| s.class_matches.get(c)).fold(MatchCounts::default(), |a, m| MatchCounts {
                    tp: a.tp + m[k].tp,
                    fp: a.fp + m[k].fp,
                    fn_: a.fn_ + m[k].fn_,
                })
            });
            (sum[0].tp + sum[0].fp + sum[0].fn_ > 0).then(|| sum.map(|c| c.f1()))
        })
        .collect();
    let mut delays: Vec<usize> = scores.iter().flat_map(|s| s.delays.iter().copied()).collect();
    delays.sort_unstable();
    let delay_mean = (!delays.is_empty()).then(|| delays.iter().sum::<usize>() as f64 / delays.len() as f64);
    let delay_median = (!delays.is_empty()).then(|| {
        let n = delays.len();
        if n % 2 == 1 {
            delays[n / 2] as f64
        } else {
            (delays[n / 2 - 1] + delays[n / 2]) as f64 / 2.0
        }
    });
    let missed = scores.iter().map(|s| s.missed).sum::<usize>();
    let minutes = frames as f64 / fps / 60.0;
    Ok(SegmentationMetrics {
        recordings: scores.len(),
        frames,
        mof: 100.0 * correct as f64 / frames as f64,
        edit: scores.iter().map(|s| s.edit).sum::<f64>() / scores.len() as f64,
        f1,
        class_recall,
        class_f1,
        delay_mean,
        delay_median,
        missed,
        true_segments: missed + delays.len(),
        false_starts_per_minute: scores.iter().map(|s| s.false_starts).sum::<usize>() as f64 / minutes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_segments_join_their_longer_neighbour() {
        // 3x0, 1x1, 5x2: the single 1 joins the 2s.
        assert_eq!(remove_short_segments(&[0, 0, 0, 1, 2, 2, 2, 2, 2], 2), [0, 0, 0, 2, 2, 2, 2, 2, 2]);
        // A tie goes to the earlier neighbour; merged runs count as one.
        assert_eq!(remove_short_segments(&[0, 0, 1, 0, 0], 2), [0, 0, 0, 0, 0]);
        assert_eq!(remove_short_segments(&[0, 0, 1, 2, 2], 2), [0, 0, 0, 2, 2]);
        // The shortest goes first: the 1 joins the 0s (3 frames against 2), then the 3s sit between
        // 4 and 4 frames and join the earlier.
        assert_eq!(remove_short_segments(&[0, 0, 0, 1, 3, 3, 4, 4, 4, 4], 3), [0, 0, 0, 0, 0, 0, 4, 4, 4, 4]);
        // A lone short segment stays; min 0 or 1 changes nothing.
        assert_eq!(remove_short_segments(&[5, 5], 10), [5, 5]);
        assert_eq!(remove_short_segments(&[0, 1, 0, 1], 1), [0, 1, 0, 1]);
        assert_eq!(remove_short_segments(&[], 3), Vec::<usize>::new());
    }

    #[test]
    fn debounce_switches_after_min_frames_of_the_new_class() {
        assert_eq!(debounce(&[0, 0, 1, 1, 1, 1, 0, 1, 1], 3), [0, 0, 0, 0, 1, 1, 1, 1, 1]);
        assert_eq!(debounce(&[0, 1, 0, 1, 0], 2), [0, 0, 0, 0, 0]);
        assert_eq!(debounce(&[2, 1, 1], 1), [2, 1, 1]);
        // Causal: a prefix's output does not depend on what follows.
        let x = [0, 0, 1, 1, 2, 2, 2, 0, 0, 0, 0];
        for n in 1..x.len() {
            assert_eq!(debounce(&x[..n], 3), debounce(&x, 3)[..n]);
        }
    }

    #[test]
    fn segments_of_labels() {
        assert_eq!(segments(&[]), []);
        let s = segments(&[0, 0, 2, 2, 2, 0]);
        assert_eq!(s, [Segment { class: 0, start: 0, end: 1 }, Segment { class: 2, start: 2, end: 4 }, Segment { class: 0, start: 5, end: 5 }]);
        assert_eq!(s[1].len(), 3);
        assert!((s[0].iou(&Segment { class: 0, start: 1, end: 2 }) - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn edit_distance_by_hand() {
        assert_eq!(edit_score(&[], &[]), 100.0);
        assert_eq!(edit_score(&[1, 2, 3], &[1, 2, 3]), 100.0);
        // One substitution in three.
        assert!((edit_score(&[1, 2, 3], &[1, 4, 3]) - 100.0 * 2.0 / 3.0).abs() < 1e-12);
        // kitten -> sitting: 3 edits over 7.
        let (a, b): (Vec<usize>, Vec<usize>) = ("kitten".bytes().map(usize::from).collect(), "sitting".bytes().map(usize::from).collect());
        assert!((edit_score(&a, &b) - 100.0 * (1.0 - 3.0 / 7.0)).abs() < 1e-12);
        assert_eq!(edit_score(&[1], &[]), 0.0);
    }

    #[test]
    fn a_perfect_prediction_scores_100_and_an_empty_one_0() {
        let truth = [0, 0, 1, 1, 1, 0, 2, 2, 0];
        let s = score(&truth, &truth, 3, Some(0)).unwrap();
        let m = combine(&[s], 30.0).unwrap();
        assert_eq!((m.mof, m.edit, m.f1), (100.0, 100.0, [100.0; 3]));
        assert_eq!((m.delay_mean, m.missed, m.true_segments, m.false_starts_per_minute), (Some(0.0), 0, 2, 0.0));
        // Background everywhere: the background frames right, no segment found.
        let s = score(&truth, &[0; 9], 3, Some(0)).unwrap();
        let m = combine(&[s], 30.0).unwrap();
        assert!((m.mof - 400.0 / 9.0).abs() < 1e-9);
        assert_eq!((m.edit, m.f1, m.missed, m.delay_mean), (0.0, [0.0; 3], 2, None));
    }

    #[test]
    fn late_detection_and_false_starts() {
        // Class 1 true on 2..=5, predicted from frame 4; a false class-2 segment at 7.
        let truth = [0, 0, 1, 1, 1, 1, 0, 0, 0, 0];
        let pred = [0, 0, 0, 0, 1, 1, 0, 2, 0, 0];
        let s = score(&truth, &pred, 3, Some(0)).unwrap();
        assert_eq!((s.delays.clone(), s.missed, s.false_starts), (vec![2], 0, 1));
        // 10 frames at 1 frame/s: a sixth of a minute.
        let m = combine(&[s], 1.0).unwrap();
        assert!((m.false_starts_per_minute - 6.0).abs() < 1e-9);
        // IoU 2/4 = 0.5: a hit at 10, 25 and 50; the class-2 segment is a false positive.
        assert_eq!(m.f1.map(|f| (f * 1000.0).round()), [66667.0; 3]);
    }

    #[test]
    fn bad_input_is_refused() {
        assert!(matches!(score(&[0, 1], &[0], 2, None), Err(CoreError::Shape(_))));
        assert!(matches!(score(&[], &[], 2, None), Err(CoreError::Empty(_))));
        let e = score(&[0, 1], &[0, 5], 2, None).unwrap_err().to_string();
        assert!(e.contains("frame 1") && e.contains("predicted class 5"), "{e}");
        assert!(combine(&[], 30.0).is_err());
    }
}
