//! Hand skeletons estimated separately (the hand-estimation step's output), attached to
//! imported body clips by recording and frame.
//!
//! File format (JSON):
//!
//! ```text
//! {"format": "skelfuse-hands", "version": 1, "layout": "mediapipe_hand_21",
//!  "image": {"width": 1920, "height": 1080},
//!  "recordings": {"<recording>": [{"frame": 0,
//!                                  "left":  {"image": [[x, y] x 21], "world": [[x, y, z] x 21], "score": 0.93},
//!                                  "right": null}, ...]}}
//! ```
//!
//! `image` landmarks are pixels of the recording's image, `world` landmarks metres centred on
//! the hand (MediaPipe's world landmarks; optional), `score` in (0, 1] is the confidence. A
//! frame that is not listed, or a `null` hand, is a missing hand.
//!
//! Also read: what `skelfuse hands` writes, JSON lines with one object per frame
//! (`{"frame": NAME, "width": W, "height": H, "world_frame": "hand"|"body", "hands": [{"side":
//! "left"|"right", "score", "landmarks": [[x, y, z] x 21], "world": [[x, y, z] x 21], "filled"}]}`),
//! one file per recording named `<recording>.jsonl` (or a folder of them); line k is frame k.
//! World landmarks in the body's frame (`world_frame` "body") become a camera-frame view in
//! metres instead of a hand-centred one. Attaching adds
//! `left_hand_2d`, `right_hand_2d` and, where any hand has `world` landmarks,
//! `left_hand_3d`, `right_hand_3d` (missing where a hand has no `world`) to every clip; a clip's
//! frame t is recording frame
//! `start_frame + t`.

use super::{parse_error, Parsed, RawClip, Skipped};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use serde::Deserialize;
use skelfuse_core::hands_file::{FrameHands as LineFrame, HandSide, WorldFrame};
use skelfuse_core::{CoordSpace, LayoutId, LayoutKind, LengthUnit, Part, Sequence};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
struct HandFile {
    format: String,
    version: u32,
    layout: LayoutId,
    image: ImageSize,
    recordings: BTreeMap<String, Vec<FrameHands>>,
}

#[derive(Debug, Deserialize)]
struct ImageSize {
    width: u32,
    height: u32,
}

#[derive(Debug, Deserialize)]
struct FrameHands {
    frame: usize,
    #[serde(default)]
    left: Option<Hand>,
    #[serde(default)]
    right: Option<Hand>,
}

#[derive(Debug, Deserialize)]
struct Hand {
    image: Vec<[f32; 2]>,
    #[serde(default)]
    world: Option<Vec<[f32; 3]>>,
    score: f32,
}

/// Reads `skelfuse hands` JSON lines (the file stem is the recording) into the JSON form.
fn from_lines(files: &[(String, std::path::PathBuf, Vec<u8>)]) -> Result<(HandFile, bool)> {
    let mut recordings = BTreeMap::new();
    let (mut width, mut height, mut body_frame) = (0, 0, false);
    for (rec, path, bytes) in files {
        let text = std::str::from_utf8(bytes).map_err(|_| parse_error(path, "file", "not UTF-8 text"))?;
        let mut frames = Vec::new();
        for (k, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let f: LineFrame = serde_json::from_str(line).map_err(|e| parse_error(path, format!("line {}", k + 1), e))?;
            if f.width == 0 || f.height == 0 {
                return Err(parse_error(path, format!("line {}", k + 1), "no frame width and height"));
            }
            if (width, height) != (0, 0) && (width, height) != (f.width, f.height) {
                return Err(parse_error(path, format!("line {}", k + 1), format!("frame size {}x{} differs from {width}x{height}", f.width, f.height)));
            }
            (width, height) = (f.width, f.height);
            body_frame |= f.world_frame == WorldFrame::Body;
            let mut fh = FrameHands { frame: frames.len(), left: None, right: None };
            for h in f.hands {
                let world = (!h.world.is_empty()).then_some(h.world);
                let hand = Some(Hand { image: h.landmarks.iter().map(|p| [p[0], p[1]]).collect(), world, score: h.score });
                let slot = match h.side {
                    HandSide::Left => &mut fh.left,
                    HandSide::Right => &mut fh.right,
                };
                if slot.is_some() {
                    return Err(parse_error(path, format!("line {}", k + 1), format!("the {:?} hand is listed twice", h.side)));
                }
                *slot = hand;
            }
            frames.push(fh);
        }
        recordings.insert(rec.clone(), frames);
    }
    Ok((
        HandFile { format: "skelfuse-hands".into(), version: 1, layout: LayoutId::MediaPipeHand21, image: ImageSize { width, height }, recordings },
        body_frame,
    ))
}

/// Adds the hands of `path` to every clip of `parsed`: a skelfuse-hands JSON file, a
/// `skelfuse hands` JSON-lines file (`<recording>.jsonl`), or a folder of those.
pub fn attach(parsed: &mut Parsed, path: &Path) -> Result<()> {
    HandAttacher::open(path)?.attach_all(parsed)
}

/// [`attach`] from the file's bytes; errors name `path`.
pub fn attach_bytes(parsed: &mut Parsed, path: &Path, bytes: &[u8]) -> Result<()> {
    HandAttacher::from_bytes(path, bytes)?.attach_all(parsed)
}

/// A checked, indexed hand file that adds hand views to one clip at a time (what a streaming
/// import applies to each clip as it is parsed).
pub struct HandAttacher {
    path: PathBuf,
    layout: LayoutId,
    /// Recording -> frame number -> hands.
    frames: BTreeMap<String, BTreeMap<usize, FrameHands>>,
    has_world: bool,
    pix: CoordSpace,
    world: CoordSpace,
}

impl HandAttacher {
    /// Reads and checks the hands of `path` (a file or a folder of `<recording>.jsonl`).
    pub fn open(path: &Path) -> Result<Self> {
        if path.is_dir() {
            let mut files = Vec::new();
            let entries = std::fs::read_dir(path).map_err(|e| DataError::io(path, e))?;
            let mut paths: Vec<_> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "jsonl")).collect();
            paths.sort();
            for p in paths {
                let bytes = std::fs::read(&p).map_err(|e| DataError::io(&p, e))?;
                files.push((p.file_stem().unwrap_or_default().to_string_lossy().into_owned(), p, bytes));
            }
            if files.is_empty() {
                return Err(parse_error(path, "folder", "no <recording>.jsonl hand files"));
            }
            let (file, body) = from_lines(&files)?;
            return Self::new(path, file, body);
        }
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
        Self::from_bytes(path, &bytes)
    }

    /// [`HandAttacher::open`] from a file's bytes; errors name `path`.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self> {
        let first_line = bytes.split(|&b| b == b'\n').next().unwrap_or_default();
        let is_lines = serde_json::from_slice::<LineFrame>(first_line).is_ok();
        if is_lines {
            let rec = path.file_stem().unwrap_or_default().to_string_lossy().into_owned();
            let (file, body) = from_lines(&[(rec, path.to_path_buf(), bytes.to_vec())])?;
            return Self::new(path, file, body);
        }
        let file: HandFile = serde_json::from_slice(bytes).map_err(|e| DataError::Json { path: path.to_path_buf(), source: e })?;
        Self::new(path, file, false)
    }

    /// Checks a parsed hand file; `body_frame`: its world landmarks are in the body's camera
    /// frame (metres), not hand-centred.
    fn new(path: &Path, file: HandFile, body_frame: bool) -> Result<Self> {
        if file.format != "skelfuse-hands" || file.version != 1 {
            return Err(parse_error(path, "format", format!("{:?} version {} is not skelfuse-hands version 1", file.format, file.version)));
        }
        let layout = file.layout;
        if layout.layout().kind != LayoutKind::Hand {
            return Err(parse_error(path, "layout", format!("{layout} is not a hand layout")));
        }
        let j_n = layout.num_joints();
        // Check every hand once, and index frames.
        let mut index: BTreeMap<String, BTreeMap<usize, FrameHands>> = BTreeMap::new();
        let mut has_world = false;
        for (rec, frames) in file.recordings {
            let map = index.entry(rec.clone()).or_default();
            for (k, f) in frames.into_iter().enumerate() {
                for (side, h) in [("left", &f.left), ("right", &f.right)] {
                    let Some(h) = h else { continue };
                    let at = format!("recordings.{rec}[{k}].{side}");
                    if h.image.len() != j_n || h.world.as_ref().is_some_and(|w| w.len() != j_n) {
                        return Err(parse_error(path, &at, format!("expected {j_n} landmarks for {layout}")));
                    }
                    let finite = h.image.iter().flatten().chain(h.world.iter().flatten().flatten()).all(|v| v.is_finite());
                    // Written so that a NaN score fails too.
                    let score_ok = h.score > 0.0 && h.score <= 1.0;
                    if !finite || !score_ok {
                        return Err(parse_error(path, &at, "landmarks must be finite and score in (0, 1]"));
                    }
                    has_world |= h.world.is_some();
                }
                let frame = f.frame;
                if map.insert(frame, f).is_some() {
                    return Err(parse_error(path, format!("recordings.{rec}[{k}]"), format!("frame {frame} listed twice")));
                }
            }
        }
        let pix = CoordSpace::ImagePixels { width: file.image.width, height: file.image.height };
        let world = if body_frame { CoordSpace::Camera { unit: LengthUnit::M } } else { CoordSpace::HandCentred { unit: LengthUnit::M } };
        Ok(Self { path: path.to_path_buf(), layout, frames: index, has_world, pix, world })
    }

    /// Every clip of `parsed` with its hands; clips whose recording has none go to its errors.
    pub fn attach_all(&self, parsed: &mut Parsed) -> Result<()> {
        let mut keep = Vec::with_capacity(parsed.clips.len());
        for clip in std::mem::take(&mut parsed.clips) {
            if let Some(c) = self.attach(clip, &mut parsed.errors)? {
                keep.push(c);
            }
        }
        parsed.clips = keep;
        Ok(())
    }

    /// `clip` with its hand views added; `None` (the reason pushed to `errors`) where its
    /// recording is not in the hand file. A clip that already has hands, or no recording
    /// frames, is an error.
    pub fn attach(&self, mut clip: RawClip, errors: &mut Vec<Skipped>) -> Result<Option<RawClip>> {
        let path = self.path.as_path();
        let layout = self.layout;
        let j_n = layout.num_joints();
        if clip.views.keys().any(|k| k.part != Part::Body) {
            return Err(parse_error(path, format!("clip {}", clip.id), "the import already has hand views"));
        }
        let Some(origin) = clip.origin.clone() else {
            return Err(parse_error(path, format!("clip {}", clip.id), "this format gives no recording frames to attach hands by"));
        };
        let Some(frames) = self.frames.get(origin.recording.as_str()) else {
            let reason = parse_error(path, format!("clip {}", clip.id), format!("recording {} is not in the hand file", origin.recording)).to_string();
            errors.push(Skipped { path: path.to_path_buf(), reason });
            return Ok(None);
        };
        let t_n = clip.views.values().next().map(|s| s.frames()).unwrap_or(0);
        for (side, part) in [("left", Part::LeftHand), ("right", Part::RightHand)] {
            let (mut c2, mut c3, mut k, mut k3) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for t in 0..t_n {
                let h = frames.get(&(origin.start + t)).and_then(|f| if side == "left" { f.left.as_ref() } else { f.right.as_ref() });
                match h {
                    Some(h) => {
                        c2.extend(h.image.iter().flatten());
                        match &h.world {
                            Some(w) => {
                                c3.extend(w.iter().flatten());
                                k3.extend(std::iter::repeat_n(h.score, j_n));
                            }
                            None => {
                                c3.extend(std::iter::repeat_n(0.0, j_n * 3));
                                k3.extend(std::iter::repeat_n(0.0, j_n));
                            }
                        }
                        k.extend(std::iter::repeat_n(h.score, j_n));
                    }
                    None => {
                        c2.extend(std::iter::repeat_n(0.0, j_n * 2));
                        c3.extend(std::iter::repeat_n(0.0, j_n * 3));
                        k.extend(std::iter::repeat_n(0.0, j_n));
                        k3.extend(std::iter::repeat_n(0.0, j_n));
                    }
                }
            }
            let mk = |space, c, k| Sequence::new(layout, space, t_n, c, k).map_err(|e| parse_error(path, format!("clip {}", clip.id), e));
            clip.views.insert(ViewKey::new(part, 2), mk(self.pix, c2, k)?);
            if self.has_world {
                clip.views.insert(ViewKey::new(part, 3), mk(self.world, c3, k3)?);
            }
        }
        Ok(Some(clip))
    }
}
