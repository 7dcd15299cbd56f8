//! `stream --segments`: segments decided as windows come, one online segmenter per source (the
//! rule and smoothing of `segment --online`, as `recognize --segments`), printed as lines and
//! shown on the live page as a timeline of the latest segments.

use super::server::{Ended, Job, Mailbox, Taken};
use serde_json::{json, Value};
use skelfuse_nn::infer::segment::OnlineSegmenter;
use std::collections::{BTreeMap, VecDeque};

/// Decided segments the live page shows per source.
const RECENT: usize = 16;

pub struct Segments {
    classes: Vec<String>,
    min_segment: usize,
    sources: BTreeMap<String, Source>,
}

struct Source {
    segmenter: OnlineSegmenter,
    recent: VecDeque<Value>,
}

impl Segments {
    /// Frames before a source's first window take the run's last class (its background, for a
    /// run trained on windows).
    pub fn new(classes: &[String], min_segment: usize) -> Self {
        Self { classes: classes.to_vec(), min_segment, sources: BTreeMap::new() }
    }

    fn source(&mut self, source: &str) -> &mut Source {
        let (min, fallback) = (self.min_segment, self.classes.len() - 1);
        self.sources.entry(source.to_string()).or_insert_with(|| Source { segmenter: OnlineSegmenter::new(min, fallback), recent: VecDeque::new() })
    }

    /// `source`'s window ending at its frame `last_frame` gave `probs`: the segment lines this
    /// decides, `{"segment": {...}, "source"}`.
    pub fn window(&mut self, source: &str, last_frame: usize, probs: &[f32]) -> Vec<Value> {
        let decided = self.source(source).segmenter.push_window(last_frame, probs);
        self.lines(source, decided)
    }

    /// `source` ended: its open segment is decided.
    pub fn ended(&mut self, end: &Ended) -> Vec<Value> {
        let decided = self.source(&end.source).segmenter.finish(end.frames);
        self.lines(&end.source, decided)
    }

    fn lines(&mut self, source: &str, decided: Vec<skelfuse_nn::infer::segment::DecidedSegment>) -> Vec<Value> {
        let classes = self.classes.clone();
        let s = self.source(source);
        decided
            .into_iter()
            .map(|d| {
                let seg = d.to_json(&classes);
                if s.recent.len() == RECENT {
                    s.recent.pop_front();
                }
                s.recent.push_back(seg.clone());
                json!({"segment": seg, "source": source})
            })
            .collect()
    }

    /// What the live page draws for `source`: `{"frames": labelled so far, "decided": the latest
    /// segments, "open": {"class", "start_frame"} or null}`.
    pub fn live(&self, source: &str) -> Value {
        let Some(s) = self.sources.get(source) else { return Value::Null };
        let (open, frames) = s.segmenter.open();
        json!({
            "frames": frames,
            "decided": s.recent,
            "open": open.map(|(c, start)| json!({"class": self.classes[c], "start_frame": start})),
        })
    }
}

/// The next window of `mailbox` and its client's drop count; the segment lines that the ends
/// of sources decide on the way are printed (an ended source has no client to send them to).
pub fn next_window(mailbox: &Mailbox, segments: &mut Option<Segments>) -> std::io::Result<Option<(Box<Job>, usize)>> {
    use std::io::Write;
    while let Some(taken) = mailbox.take() {
        match taken {
            Taken::Window(job, dropped) => return Ok(Some((job, dropped))),
            Taken::Ended(end) => {
                for line in segments.as_mut().map(|s| s.ended(&end)).unwrap_or_default() {
                    writeln!(std::io::stdout().lock(), "{line}")?;
                }
            }
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_are_segmented_apart_and_an_end_decides_the_open_segment() {
        let classes: Vec<String> = ["a", "b", "bg"].map(String::from).to_vec();
        let mut s = Segments::new(&classes, 2);
        let (pa, pb) = ([0.9, 0.05, 0.05], [0.1, 0.8, 0.1]);
        let mut lines = Vec::new();
        for f in 0..6 {
            lines.extend(s.window("x", f, &pa));
            lines.extend(s.window("y", f, &pb));
        }
        for f in 6..10 {
            lines.extend(s.window("x", f, &pb));
        }
        // x: a for frames 0-5, then b; b is taken on at its second frame (7), so frame 6 stays a
        // (causal), and a is decided there.
        assert_eq!(lines.len(), 1, "{lines:?}");
        let seg = &lines[0]["segment"];
        assert_eq!(
            (lines[0]["source"].as_str(), seg["class"].as_str(), seg["start_frame"].as_u64(), seg["end_frame"].as_u64(), seg["decided_frame"].as_u64()),
            (Some("x"), Some("a"), Some(0), Some(6), Some(7))
        );
        let want = (6.0 * 0.9f32 as f64 + 0.1f32 as f64) / 7.0;
        assert!((seg["confidence"].as_f64().unwrap() - want).abs() < 1e-9, "{seg}");
        let live = s.live("x");
        assert_eq!((live["frames"].as_u64(), &live["open"]), (Some(10), &json!({"class": "b", "start_frame": 7})));
        assert_eq!(live["decided"].as_array().unwrap().len(), 1);
        let end = s.ended(&Ended { source: "y".into(), frames: 8 });
        assert_eq!(end.len(), 1);
        assert_eq!((end[0]["segment"]["class"].as_str(), end[0]["segment"]["end_frame"].as_u64(), end[0]["source"].as_str()), (Some("b"), Some(7), Some("y")));
        assert!(s.live("z").is_null());
    }

    /// Windows the mailbox dropped (here those ending at frames 31 and 39) leave no frame
    /// unlabelled: the frames up to the next window that came take the window before the gap
    /// (causal), and the segments still cover every frame once, in order.
    #[test]
    fn dropped_windows_leave_no_gap_in_the_segments() {
        let classes: Vec<String> = ["a", "b", "bg"].map(String::from).to_vec();
        let mut s = Segments::new(&classes, 2);
        let (pa, pb) = ([0.9, 0.05, 0.05], [0.1, 0.8, 0.1]);
        let mut lines = Vec::new();
        for (end, p) in [(15, &pa), (23, &pa), (47, &pb), (55, &pb)] {
            lines.extend(s.window("x", end, p));
        }
        lines.extend(s.ended(&Ended { source: "x".into(), frames: 60 }));
        let got: Vec<(String, u64, u64)> = lines
            .iter()
            .map(|l| {
                (
                    l["segment"]["class"].as_str().unwrap().to_string(),
                    l["segment"]["start_frame"].as_u64().unwrap(),
                    l["segment"]["end_frame"].as_u64().unwrap(),
                )
            })
            .collect();
        // Frames 0-14 come before the first window (the run's last class); a is taken on at its
        // second frame (16), b at its second (48); frames 24-46 take the window ending at 23.
        assert_eq!(got, [("bg".to_string(), 0, 15), ("a".to_string(), 16, 47), ("b".to_string(), 48, 59)]);
    }
}
