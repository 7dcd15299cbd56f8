//! Clip lists: which frames of which recording form a clip.
//!
//! CSV with the columns `recording,start_frame,end_frame,label,person[,hand]` (a header row
//! with these names is optional). Frames are the recording's frame numbers as its importer
//! defines them (OpenPose: the numbers in the file names; Azure Kinect: 0-based positions in
//! `frames[]`) and `end_frame` is inclusive. `hand` is `left`, `right` or `both` for per-hand labels (as in
//! ATTACH); it becomes part of the clip id.
//!
//! Classes are the lines of a class-list file (one name per line, in label order) where one is
//! given, so that a label missing from it is an error; otherwise the sorted distinct labels.

use super::parse_error;
use crate::error::{DataError, Result};
use skelfuse_core::Sequence;
use std::collections::BTreeSet;
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct ClipSpec {
    /// 1-based line in the clip list.
    pub line: usize,
    pub recording: String,
    pub start: usize,
    /// Inclusive.
    pub end: usize,
    pub label: String,
    pub person: String,
    pub hand: Option<String>,
}

impl ClipSpec {
    pub fn id(&self) -> String {
        match &self.hand {
            Some(h) => format!("{}_{}-{}_{h}", self.recording, self.start, self.end),
            None => format!("{}_{}-{}", self.recording, self.start, self.end),
        }
    }

    /// The clip's frames out of a whole recording, with an error naming the clip list line.
    pub fn cut(&self, list: &Path, seq: &Sequence) -> Result<Sequence> {
        if self.end >= seq.frames() {
            return Err(parse_error(
                list,
                format!("line {}", self.line),
                format!("frames {}..={} lie outside recording {} ({} frames)", self.start, self.end, self.recording, seq.frames()),
            ));
        }
        seq.slice(self.start, self.end + 1).map_err(|e| parse_error(list, format!("line {}", self.line), e))
    }
}

/// Reads a clip list.
pub fn read_clip_list(path: &Path) -> Result<Vec<ClipSpec>> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse_clip_list(path, &bytes)
}

/// Parses a clip list's bytes; errors name `path`.
pub fn parse_clip_list(path: &Path, bytes: &[u8]) -> Result<Vec<ClipSpec>> {
    parse_clip_list_with(path, bytes, true)
}

/// [`parse_clip_list`]; without `person_required`, the person column may be left out
/// (`recording,start,end,label`) and is then empty.
pub fn parse_clip_list_with(path: &Path, bytes: &[u8], person_required: bool) -> Result<Vec<ClipSpec>> {
    let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).comment(Some(b'#')).from_reader(bytes);
    let mut out = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| parse_error(path, format!("record {}", i + 1), e))?;
        let line = rec.position().map(|p| p.line() as usize).unwrap_or(i + 1);
        let at = format!("line {line}");
        if i == 0 && rec.get(0).is_some_and(|r| r.eq_ignore_ascii_case("recording")) {
            continue;
        }
        if person_required && rec.len() != 5 && rec.len() != 6 {
            return Err(parse_error(path, &at, format!("{} fields, expected recording,start_frame,end_frame,label,person[,hand]", rec.len())));
        }
        if !person_required && !(4..=5).contains(&rec.len()) {
            return Err(parse_error(path, &at, format!("{} fields, expected recording,start,end,label[,person]", rec.len())));
        }
        let num = |k: usize, name: &str| -> Result<usize> {
            let v = &rec[k];
            v.parse::<usize>().map_err(|_| parse_error(path, &at, format!("{name} {v:?} is not a frame number (0 or more)")))
        };
        let (start, end) = (num(1, "start_frame")?, num(2, "end_frame")?);
        if end < start {
            return Err(parse_error(path, &at, format!("end_frame {end} is before start_frame {start}")));
        }
        let hand = match rec.get(5) {
            None | Some("") => None,
            Some(h @ ("left" | "right" | "both")) => Some(h.to_string()),
            Some(other) => return Err(parse_error(path, &at, format!("hand {other:?} is not left, right or both"))),
        };
        if rec[3].is_empty() || rec[0].is_empty() {
            return Err(parse_error(path, &at, "empty recording or label"));
        }
        out.push(ClipSpec {
            line,
            recording: rec[0].to_string(),
            start,
            end,
            label: rec[3].to_string(),
            person: rec.get(4).unwrap_or_default().to_string(),
            hand,
        });
    }
    if out.is_empty() {
        return Err(parse_error(path, "file", "no clips listed"));
    }
    Ok(out)
}

/// Reads a class-list file: one class name per line, in label order (blank lines ignored).
pub fn read_class_list(path: &Path) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    Ok(text.lines().map(str::trim).filter(|l| !l.is_empty()).map(String::from).collect())
}

/// The class list: from `classes` (one name per line) where given, checking every label of
/// `specs` is in it; else the sorted distinct labels.
pub fn classes(classes: Option<&Path>, list: &Path, specs: &[ClipSpec]) -> Result<Vec<String>> {
    match classes {
        Some(path) => {
            let names = read_class_list(path)?;
            for s in specs {
                if !names.contains(&s.label) {
                    return Err(parse_error(list, format!("line {}", s.line), format!("label {:?} is not in the class list {}", s.label, path.display())));
                }
            }
            Ok(names)
        }
        None => Ok(specs.iter().map(|s| s.label.clone()).collect::<BTreeSet<_>>().into_iter().collect()),
    }
}

/// A recording's label per frame from its clips (None where no clip covers a frame), its frame
/// `t` being the clip list's frame `first + t`; why not, where its clips overlap or are per hand.
pub fn frame_labels(clips: &[&ClipSpec], first: usize, frames: usize) -> std::result::Result<Vec<Option<String>>, String> {
    let mut labels: Vec<Option<String>> = vec![None; frames];
    for c in clips {
        if c.hand.is_some() {
            return Err(format!("line {} labels one hand; a frame gets one label", c.line));
        }
        let (from, to) = (c.start.saturating_sub(first), (c.end + 1).saturating_sub(first).min(frames));
        for l in labels.iter_mut().take(to).skip(from) {
            if l.is_some() {
                return Err(format!("line {} overlaps an earlier clip", c.line));
            }
            *l = Some(c.label.clone());
        }
    }
    Ok(labels)
}

/// Every view of one whole recording.
pub type WholeViews = std::collections::BTreeMap<crate::dataset::ViewKey, Sequence>;

/// A recording's views whole, and the clip list's frame number of its first frame.
pub struct Whole {
    pub views: WholeViews,
    pub first: usize,
}

/// Makes a loaded recording's [`Whole`].
pub type MakeWhole<'a, R> = dyn Fn(&R) -> Result<Whole> + 'a;

impl Whole {
    /// Views whose first frame is the clip list's frame 0.
    pub fn from_zero(views: WholeViews) -> Self {
        Self { views, first: 0 }
    }
}

/// Views of one recording, or why they could not be read.
pub type RecordingViews = Result<std::collections::BTreeMap<crate::dataset::ViewKey, Sequence>>;

/// The frames of clip `s` out of every view of a whole recording.
pub fn cut_views(list: &Path, s: &ClipSpec, views: &std::collections::BTreeMap<crate::dataset::ViewKey, Sequence>) -> RecordingViews {
    views.iter().map(|(k, seq)| s.cut(list, seq).map(|c| (*k, c))).collect()
}

/// Cuts every listed clip, in list order, out of its recording and hands it to `sink`. A
/// recording is read with `load` when its first clip comes and dropped after its last one,
/// so memory holds one recording at a time where the list is grouped by recording; `cut` makes
/// a clip's views out of it ([`cut_views`] for whole-recording views). A recording that fails
/// to load (or is missing) goes to `errors` once and its clips are skipped; a clip that cannot
/// be cut (frames outside its recording) goes to `errors`.
///
/// Where `whole` gives a recording's views whole, the recording also goes to `sink` after its
/// last clip, labelled per frame by its listed clips (the frames no clip covers as the
/// background); a recording whose clips overlap or carry a `hand` (two labels for one frame),
/// or whose whole views cannot be made, is not kept whole: the returned notes say which and why.
pub fn stream_clips<R>(
    list: &Path,
    specs: &[ClipSpec],
    errors: &mut Vec<super::Skipped>,
    load: &dyn Fn(&ClipSpec) -> (std::path::PathBuf, Result<R>),
    cut: &dyn Fn(&ClipSpec, &R) -> RecordingViews,
    whole: Option<&MakeWhole<'_, R>>,
    sink: &mut dyn super::ClipSink,
) -> Result<Vec<String>> {
    let mut not_whole = Vec::new();
    let mut of_recording: std::collections::BTreeMap<&str, Vec<&ClipSpec>> = std::collections::BTreeMap::new();
    for s in specs {
        of_recording.entry(s.recording.as_str()).or_default().push(s);
    }
    let mut last_use = std::collections::BTreeMap::new();
    for (i, s) in specs.iter().enumerate() {
        last_use.insert(s.recording.as_str(), i);
    }
    // Recordings read and still needed.
    let mut open: std::collections::BTreeMap<&str, Result<R>> = std::collections::BTreeMap::new();
    for (i, s) in specs.iter().enumerate() {
        let rec = s.recording.as_str();
        if !open.contains_key(rec) {
            let (path, r) = load(s);
            if let Err(e) = &r {
                errors.push(super::Skipped { path, reason: e.to_string() });
            }
            open.insert(rec, r);
        }
        match &open[rec] {
            // The recording's own error is reported once, above.
            Err(_) => {}
            Ok(recording) => match cut(s, recording) {
                Ok(views) => sink.push(super::RawClip {
                    id: s.id(),
                    label: s.label.clone(),
                    person: Some(s.person.clone()),
                    source: format!("{}:{}..={}{}", s.recording, s.start, s.end, s.hand.as_ref().map(|h| format!(" ({h} hand)")).unwrap_or_default()),
                    origin: Some(super::Origin { recording: s.recording.clone(), start: s.start }),
                    views,
                })?,
                Err(e) => errors.push(super::Skipped { path: list.to_path_buf(), reason: e.to_string() }),
            },
        }
        if last_use[rec] == i {
            if let (Some(whole), Some(Ok(recording))) = (whole, open.remove(rec)) {
                let made = whole(&recording).map_err(|e| e.to_string()).and_then(|w| {
                    let frames = w.views.values().next().map_or(0, Sequence::frames);
                    Ok((frame_labels(&of_recording[rec], w.first, frames)?, w))
                });
                match made {
                    Ok((labels, w)) => sink.push_recording(super::RawRecording {
                        id: rec.to_string(),
                        person: Some(s.person.clone()).filter(|p| !p.is_empty()),
                        source: match w.first {
                            0 => format!("{} ({})", rec, list.display()),
                            f => format!("{} from its frame {f} ({})", rec, list.display()),
                        },
                        labels,
                        background: None,
                        split: None,
                        views: w.views,
                    })?,
                    Err(why) => not_whole.push(format!("{rec}: {why}")),
                }
            }
            open.remove(rec);
        }
    }
    Ok(not_whole)
}
