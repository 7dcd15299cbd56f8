//! Recordings labelled frame by frame, cut into clips (the array and BVH formats).
//!
//! - Labels: `<recording>.txt` beside the recording (or in a labels folder) with one label per
//!   line per frame, cut into clips where the label changes; runs shorter than `min_frames`
//!   and background labels are dropped. Or a segments CSV `recording,start,end,label[,person]`
//!   (0-based frames, `end` inclusive).
//! - Persons: a CSV `recording,person` where given; otherwise the segments list's person
//!   column, else the recording itself (so a seeded split is recording-disjoint). The split is
//!   seeded person-disjoint, or `--split-file` with recording, person or clip keys.
//! - Clip ids are `<recording>_<start>-<end>`; each clip keeps its recording and start frame.
//! - Each recording is also kept whole with a label per frame: its label, or the background
//!   for background labels and, with a segments list, for the frames no segment covers (a
//!   later segment's label wins where segments overlap).

use super::clip_list::{parse_clip_list_with, ClipSpec};
use super::{natural_key, parse_error, read_pairs, walk, ClipSink, Origin, RawClip, RawRecording, Skipped};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use skelfuse_core::Sequence;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Where a labelled recording set's labels and persons come from.
#[derive(Debug, Clone, Default)]
pub struct Labelling {
    /// Folder of the `<recording>.txt` label files (default: beside the recordings).
    pub labels: Option<PathBuf>,
    /// Segments CSV `recording,start,end,label[,person]` instead of per-frame labels.
    pub segments: Option<PathBuf>,
    /// CSV `recording,person`.
    pub persons: Option<PathBuf>,
    /// Shortest clip kept when cutting per-frame labels.
    pub min_frames: usize,
    /// Labels whose runs are dropped.
    pub background: Vec<String>,
}

/// What [`import_labelled`] found besides the clips it pushed.
#[derive(Debug)]
pub struct LabelledImport {
    pub errors: Vec<Skipped>,
    /// The distinct labels, in natural order.
    pub classes: Vec<String>,
    /// How the clips were cut, for the dataset's description.
    pub note: String,
}

/// Reads per-frame labels (one per line) for a recording of `frames` frames.
pub fn parse_frame_labels(path: &Path, text: &str, frames: usize, recording: &Path) -> Result<Vec<String>> {
    let mut lines: Vec<&str> = text.lines().map(str::trim).collect();
    while lines.last() == Some(&"") {
        lines.pop();
    }
    if let Some(i) = lines.iter().position(|l| l.is_empty()) {
        return Err(parse_error(path, format!("line {}", i + 1), "empty label"));
    }
    if lines.len() != frames {
        return Err(parse_error(
            path,
            "file",
            format!("{} labels, but recording {} has {frames} frames (one label per frame)", lines.len(), recording.display()),
        ));
    }
    Ok(lines.into_iter().map(String::from).collect())
}

/// Runs of equal labels as `(start, end inclusive, label)`, without background labels; the
/// second value counts runs dropped for being shorter than `min_frames`.
pub fn segments(labels: &[String], min_frames: usize, background: &[String]) -> (Vec<(usize, usize, String)>, usize) {
    let (mut out, mut short) = (Vec::new(), 0);
    let mut start = 0;
    for i in 1..=labels.len() {
        if i == labels.len() || labels[i] != labels[start] {
            if !background.contains(&labels[start]) {
                if i - start >= min_frames.max(1) {
                    out.push((start, i - 1, labels[start].clone()));
                } else {
                    short += 1;
                }
            }
            start = i;
        }
    }
    (out, short)
}

/// Reads a `recording,person` CSV.
pub fn read_persons(path: &Path) -> Result<BTreeMap<String, String>> {
    Ok(read_pairs(path, "recording,person")?.into_iter().map(|(_, r, p)| (r, p)).collect())
}

type Cut = (usize, usize, String, Option<String>);
type FrameLabels = Vec<Option<String>>;

/// Cuts every recording under `input` (files ending in one of `exts`, named by their stem) into
/// labelled clips; `read` turns a file into its views (all of the same length). A recording that
/// fails to read or whose labels do not fit goes to `errors`.
pub fn import_labelled(
    input: &Path,
    lab: &Labelling,
    exts: &[&str],
    read: &mut dyn FnMut(&Path) -> Result<BTreeMap<ViewKey, Sequence>>,
    sink: &mut dyn ClipSink,
) -> Result<LabelledImport> {
    let kinds = exts.iter().map(|e| format!("<recording>.{e}")).collect::<Vec<_>>().join(" or ");
    let side_files: BTreeSet<PathBuf> = [&lab.segments, &lab.persons].into_iter().flatten().filter_map(|p| p.canonicalize().ok()).collect();
    let files: Vec<PathBuf> = walk(input, &|p: &Path| p.extension().and_then(|x| x.to_str()).is_some_and(|x| exts.contains(&x)))?
        .into_iter()
        .filter(|p| !p.canonicalize().is_ok_and(|c| side_files.contains(&c)))
        .collect();
    if files.is_empty() {
        return Err(parse_error(input, "directory", format!("no {kinds} file found")));
    }
    let mut by_name: BTreeMap<String, PathBuf> = BTreeMap::new();
    for f in &files {
        let stem = f.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        if let Some(prev) = by_name.insert(stem.clone(), f.clone()) {
            return Err(parse_error(f, "file name", format!("recording {stem:?} also in {}", prev.display())));
        }
    }
    let persons = lab.persons.as_deref().map(read_persons).transpose()?;
    if let (Some(m), Some(p)) = (&persons, &lab.persons) {
        if let Some(r) = by_name.keys().find(|r| !m.contains_key(*r)) {
            return Err(parse_error(p, "recordings", format!("recording {r:?} has no person")));
        }
    }
    let mut specs: Option<BTreeMap<String, Vec<ClipSpec>>> = None;
    if let Some(seg) = &lab.segments {
        let bytes = std::fs::read(seg).map_err(|e| DataError::io(seg, e))?;
        let mut map: BTreeMap<String, Vec<ClipSpec>> = BTreeMap::new();
        for s in parse_clip_list_with(seg, &bytes, false)? {
            if !by_name.contains_key(&s.recording) {
                return Err(parse_error(seg, format!("line {}", s.line), format!("recording {:?} has no {kinds} file in {}", s.recording, input.display())));
            }
            map.entry(s.recording.clone()).or_default().push(s);
        }
        specs = Some(map);
    }
    let (mut errors, mut labels_seen, mut short, mut no_clips) = (Vec::new(), BTreeSet::new(), 0usize, 0usize);
    let mut names: Vec<&String> = by_name.keys().collect();
    names.sort_by_key(|n| natural_key(n));
    for rec in names {
        let path = &by_name[rec];
        let mut cut = || -> Result<(BTreeMap<ViewKey, Sequence>, Vec<Cut>, FrameLabels)> {
            let views = read(path)?;
            let frames = views.values().next().map(Sequence::frames).unwrap_or(0);
            let cuts = match &specs {
                Some(map) => {
                    let seg = lab.segments.as_deref().expect("specs come from the segments file");
                    let mut v = Vec::new();
                    let mut frame_labels: FrameLabels = vec![None; frames];
                    for s in map.get(rec).map(Vec::as_slice).unwrap_or_default() {
                        if s.end >= frames {
                            return Err(parse_error(
                                seg,
                                format!("line {}", s.line),
                                format!("frames {}..={} lie outside recording {rec} ({frames} frames)", s.start, s.end),
                            ));
                        }
                        v.push((s.start, s.end, s.label.clone(), (!s.person.is_empty()).then(|| s.person.clone())));
                        frame_labels[s.start..=s.end].iter_mut().for_each(|l| *l = Some(s.label.clone()));
                    }
                    (v, frame_labels)
                }
                None => {
                    let dir = lab.labels.as_deref().unwrap_or_else(|| path.parent().unwrap_or(input));
                    let lp = dir.join(format!("{rec}.txt"));
                    let text = std::fs::read_to_string(&lp).map_err(|e| DataError::io(&lp, e))?;
                    let labels = parse_frame_labels(&lp, &text, frames, path)?;
                    let (segs, s) = segments(&labels, lab.min_frames, &lab.background);
                    short += s;
                    let frame_labels = labels.into_iter().map(|l| (!lab.background.contains(&l)).then_some(l)).collect();
                    (segs.into_iter().map(|(a, b, l)| (a, b, l, None)).collect(), frame_labels)
                }
            };
            let (cuts, frame_labels) = cuts;
            Ok((views, cuts, frame_labels))
        };
        let (views, cuts, frame_labels) = match cut() {
            Ok(r) => r,
            Err(e) => {
                errors.push(Skipped { path: path.clone(), reason: e.to_string() });
                continue;
            }
        };
        if cuts.is_empty() {
            no_clips += 1;
        }
        let first_person = cuts.iter().find_map(|c| c.3.clone());
        for (a, b, label, person) in cuts {
            let mut clip_views = BTreeMap::new();
            for (k, seq) in &views {
                clip_views.insert(*k, seq.slice(a, b + 1).map_err(|e| parse_error(path, format!("frames {a}..={b}"), e))?);
            }
            let person = persons.as_ref().and_then(|m| m.get(rec).cloned()).or(person).unwrap_or_else(|| rec.clone());
            labels_seen.insert(label.clone());
            sink.push(RawClip {
                id: format!("{rec}_{a}-{b}"),
                label,
                person: Some(person),
                source: format!("{} frames {a}..={b}", path.display()),
                origin: Some(Origin { recording: rec.clone(), start: a }),
                views: clip_views,
            })?;
        }
        sink.push_recording(RawRecording {
            id: rec.clone(),
            person: Some(persons.as_ref().and_then(|m| m.get(rec).cloned()).or(first_person).unwrap_or_else(|| rec.clone())),
            source: path.display().to_string(),
            labels: frame_labels,
            background: lab.background.first().cloned(),
            split: None,
            views,
        })?;
    }
    let mut classes: Vec<String> = labels_seen.into_iter().collect();
    classes.sort_by_key(|c| natural_key(c));
    let mut note = match &lab.segments {
        Some(s) => format!("segments {}", s.display()),
        None => format!("per-frame labels (clips of at least {} frames; {short} shorter runs dropped)", lab.min_frames.max(1)),
    };
    if no_clips > 0 {
        note += &format!("; {no_clips} recording(s) without a clip");
    }
    Ok(LabelledImport { errors, classes, note })
}
