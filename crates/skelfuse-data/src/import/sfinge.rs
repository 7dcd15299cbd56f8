//! SFINGE3D V1 dictionary: `Dictionary/<gesture 1..13>/<n>.txt`, one row per frame (20 fps) of
//! 140 `;`-separated floats: 20 Leap Motion joints x (x, y, z position, then a quaternion
//! x, y, z, w), joints in [`LayoutId::LeapMotion20`] order. Positions are taken as metres (the
//! recordings' palm-to-fingertip distances are about 0.1), quaternions are not imported.
//!
//! The dataset is hands only: the hand is stored as the `body_3d` view, so the `body` fusion
//! encodes it. It has no person ids, so the split is a seeded per-class split.
//!
//! Where the input folder also holds `Sequences/` with `sequencesGT.csv`, its continuous
//! sequences are kept as recordings (see [`import_sequences`]).

use super::{natural_key, parse_error, walk, ClipSink, Parsed, RawClip, RawRecording, Skipped, SplitRule};
use crate::dataset::ViewKey;
use crate::error::Result;
use skelfuse_core::{CoordSpace, LayoutId, LengthUnit, Part, Sequence};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const GESTURES: [&str; 13] = ["one", "two", "three", "four", "OK", "pinch", "grab", "expand", "tap", "swipe left", "swipe right", "swipe V", "swipe O"];

const JOINTS: usize = 20;
const FIELDS: usize = JOINTS * 7;

/// Parses one dictionary file from its text.
pub fn parse_text(path: &Path, text: &str) -> Result<Sequence> {
    let mut coords = Vec::new();
    let mut frames = 0;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        // The dictionary separates values by `;`, the sequences by `,`.
        let fields: Vec<&str> = line.trim_end_matches([';', ',']).split([';', ',']).collect();
        if fields.len() != FIELDS {
            return Err(parse_error(path, format!("line {}", n + 1), format!("{} values, expected {FIELDS} (20 joints x 7)", fields.len())));
        }
        for j in 0..JOINTS {
            for k in 0..3 {
                let f = fields[j * 7 + k].trim();
                let v: f32 = f.parse().map_err(|_| parse_error(path, format!("line {}, field {}", n + 1, j * 7 + k + 1), format!("not a number: {f:?}")))?;
                if !v.is_finite() {
                    return Err(parse_error(path, format!("line {}, field {}", n + 1, j * 7 + k + 1), format!("{v} is not finite")));
                }
                coords.push(v);
            }
        }
        frames += 1;
    }
    if frames == 0 {
        return Err(parse_error(path, "file", "no frames"));
    }
    Sequence::from_coords(LayoutId::LeapMotion20, CoordSpace::World { unit: LengthUnit::M }, frames, coords).map_err(|e| parse_error(path, "data", e))
}

/// Imports `input/Dictionary/<class>/<n>.txt` (or `input/<class>/<n>.txt`).
pub fn import(input: &Path) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, s))
}

/// Imports `input/Dictionary/<class>/<n>.txt` (or `input/<class>/<n>.txt`).
/// Streaming: each clip goes to `sink` as soon as it is parsed.
pub fn import_into(input: &Path, sink: &mut dyn ClipSink) -> Result<Parsed> {
    let dict = if input.join("Dictionary").is_dir() { input.join("Dictionary") } else { input.to_path_buf() };
    let mut errors = Vec::new();
    let mut found = 0;
    for (gi, name) in GESTURES.iter().enumerate() {
        let dir = dict.join((gi + 1).to_string());
        if !dir.is_dir() {
            continue;
        }
        let mut files: Vec<PathBuf> = walk(&dir, &|p| p.extension().is_some_and(|e| e == "txt"))?;
        files.sort_by_key(|p| natural_key(&p.file_name().unwrap_or_default().to_string_lossy()));
        for f in files {
            found += 1;
            let stem = f.file_stem().unwrap_or_default().to_string_lossy().into_owned();
            match std::fs::read_to_string(&f).map_err(|e| crate::DataError::io(&f, e)).and_then(|t| parse_text(&f, &t)) {
                Ok(seq) => sink.push(RawClip {
                    id: format!("g{:02}_{stem}", gi + 1),
                    label: name.to_string(),
                    person: None,
                    source: f.display().to_string(),
                    origin: None,
                    views: BTreeMap::from([(ViewKey::new(Part::Body, 3), seq)]),
                })?,
                Err(err) => errors.push(Skipped { path: f.clone(), reason: err.to_string() }),
            }
        }
    }
    if found == 0 {
        return Err(parse_error(input, "directory", "no Dictionary/<1..13>/<n>.txt file found"));
    }
    let sequences = input.join("Sequences");
    let (recordings, clipped) = if sequences.join("sequencesGT.csv").is_file() { import_sequences(&sequences, sink, &mut errors)? } else { (0, 0) };
    Ok(Parsed {
        name: "sfinge3d".into(),
        description: match recordings {
            0 => "SFINGE3D V1 dictionary, Leap Motion 20-joint hands (positions, m), stored as the body view".into(),
            n => format!(
                "SFINGE3D V1 dictionary, Leap Motion 20-joint hands (positions, m), stored as the body view; {n} continuous sequences as recordings (ground-truth frames 1-based; {clipped} gesture(s) ending one frame past their sequence end at its last frame)"
            ),
        },
        fps: 20.0,
        classes: GESTURES.iter().map(|s| s.to_string()).collect(),
        clips: Vec::new(),
        split: SplitRule::PerClassRandom,
        errors,
    })
}

/// The split of sequence `n`: every 4th test, every 8th from 1 validation, the rest train.
fn sequence_split(n: usize) -> &'static str {
    if n.is_multiple_of(4) {
        "test"
    } else if n % 8 == 1 {
        "val"
    } else {
        "train"
    }
}

/// SFINGE3D's continuous sequences as recordings: `dir/<n>.txt` (encoded as the dictionary) and
/// `dir/sequencesGT.csv`, a line per sequence: its number, its count of gestures, then per
/// gesture its number (1..13) and its first and last frame. Frames are taken as 1-based and
/// inclusive (the dataset's Matlab origin; no gesture starts at frame 0 and none ends past its
/// sequence); frames no gesture covers are the background. Recording ids are `seq<n>` (two
/// digits), splits by `sequence_split`. A malformed line is an error naming the file and line;
/// a sequence file that does not parse is skipped into `errors`. A gesture that ends one frame
/// past its sequence ends at its last frame. Returns the recordings kept and the gestures whose
/// end was taken back so.
pub fn import_sequences(dir: &Path, sink: &mut dyn ClipSink, errors: &mut Vec<Skipped>) -> Result<(usize, usize)> {
    let gt = dir.join("sequencesGT.csv");
    let text = std::fs::read_to_string(&gt).map_err(|e| crate::DataError::io(&gt, e))?;
    let (mut kept, mut clipped) = (0, 0);
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let at = format!("line {}", ln + 1);
        let v: Vec<usize> = line
            .split(',')
            .map(|f| f.trim().parse::<usize>().map_err(|_| parse_error(&gt, &at, format!("not a whole number: {:?}", f.trim()))))
            .collect::<Result<_>>()?;
        if v.len() < 2 || v.len() != 2 + 3 * v[1] {
            return Err(parse_error(&gt, &at, format!("{} values; expected the sequence's number, its gesture count and 3 values per gesture", v.len())));
        }
        let n = v[0];
        let path = dir.join(format!("{n}.txt"));
        let seq = match std::fs::read_to_string(&path).map_err(|e| crate::DataError::io(&path, e)).and_then(|t| parse_text(&path, &t)) {
            Ok(s) => s,
            Err(e) => {
                errors.push(Skipped { path, reason: e.to_string() });
                continue;
            }
        };
        let frames = seq.frames();
        let mut labels: Vec<Option<String>> = vec![None; frames];
        for g in v[2..].chunks(3) {
            let (gesture, start, end) = (g[0], g[1], g[2]);
            // Two of SFINGE3D's 278 gestures (sequences 29 and 31) end one frame past their
            // sequence's last frame: such an end is taken as the last frame.
            let end = if end == frames + 1 {
                clipped += 1;
                frames
            } else {
                end
            };
            if !(1..=GESTURES.len()).contains(&gesture) {
                return Err(parse_error(&gt, &at, format!("gesture {gesture}: gestures are 1 to {}", GESTURES.len())));
            }
            if start == 0 || start > end || end > frames {
                return Err(parse_error(&gt, &at, format!("frames {start}..={end} (1-based) do not lie in sequence {n}'s {frames} frames")));
            }
            for l in &mut labels[start - 1..end] {
                if l.is_some() {
                    return Err(parse_error(&gt, &at, format!("the gesture at frames {start}..={end} overlaps another")));
                }
                *l = Some(GESTURES[gesture - 1].to_string());
            }
        }
        sink.push_recording(RawRecording {
            id: format!("seq{n:02}"),
            person: None,
            source: path.display().to_string(),
            labels,
            background: None,
            split: Some(sequence_split(n).to_string()),
            views: BTreeMap::from([(ViewKey::new(Part::Body, 3), seq)]),
        })?;
        kept += 1;
    }
    Ok((kept, clipped))
}
