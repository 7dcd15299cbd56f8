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
//! one file per recording named `<recording>.jsonl` (or a folder of them); a line is the frame
//! its `number` says (the recording's frame number: a video's from 0, the number in a frame
//! file's name), or, in files without numbers, the frame of its position (line k, frame k).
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

/// What the lines of `skelfuse hands` files say about all of them: the frame size, whether
/// world landmarks are in the body's frame, and whether any hand has world landmarks.
#[derive(Debug, Default, Clone, Copy)]
struct LinesInfo {
    width: u32,
    height: u32,
    body_frame: bool,
    has_world: bool,
}

impl LinesInfo {
    /// Takes one line's frame size and world frame; an error where the size differs.
    fn add(&mut self, path: &Path, at: &str, f: &LineFrame) -> Result<()> {
        if f.width == 0 || f.height == 0 {
            return Err(parse_error(path, at, "no frame width and height"));
        }
        if (self.width, self.height) != (0, 0) && (self.width, self.height) != (f.width, f.height) {
            return Err(parse_error(path, at, format!("frame size {}x{} differs from {}x{}", f.width, f.height, self.width, self.height)));
        }
        (self.width, self.height) = (f.width, f.height);
        self.body_frame |= f.world_frame == WorldFrame::Body;
        Ok(())
    }
}

/// A line's hands as frame `frame` (its position among the file's lines).
fn line_hands(path: &Path, at: &str, frame: usize, f: LineFrame) -> Result<FrameHands> {
    let mut fh = FrameHands { frame, left: None, right: None };
    for h in f.hands {
        let world = (!h.world.is_empty()).then_some(h.world);
        let hand = Some(Hand { image: h.landmarks.iter().map(|p| [p[0], p[1]]).collect(), world, score: h.score });
        let slot = match h.side {
            HandSide::Left => &mut fh.left,
            HandSide::Right => &mut fh.right,
        };
        if slot.is_some() {
            return Err(parse_error(path, at, format!("the {:?} hand is listed twice", h.side)));
        }
        *slot = hand;
    }
    Ok(fh)
}

/// Checks one frame's hands (landmark counts, finite values, score); returns whether one has
/// world landmarks.
fn check_frame(path: &Path, at: &str, f: &FrameHands, layout: LayoutId) -> Result<bool> {
    let j_n = layout.num_joints();
    let mut world = false;
    for (side, h) in [("left", &f.left), ("right", &f.right)] {
        let Some(h) = h else { continue };
        let at = format!("{at}.{side}");
        if h.image.len() != j_n || h.world.as_ref().is_some_and(|w| w.len() != j_n) {
            return Err(parse_error(path, &at, format!("expected {j_n} landmarks for {layout}")));
        }
        let finite = h.image.iter().flatten().chain(h.world.iter().flatten().flatten()).all(|v| v.is_finite());
        // Written so that a NaN score fails too.
        let score_ok = h.score > 0.0 && h.score <= 1.0;
        if !finite || !score_ok {
            return Err(parse_error(path, &at, "landmarks must be finite and score in (0, 1]"));
        }
        world |= h.world.is_some();
    }
    Ok(world)
}

/// The recording frame of a `skelfuse hands` line: its `number`, else `position` (the line's
/// place among the file's lines, in files written without numbers).
fn line_frame(path: &Path, at: &str, f: &LineFrame, position: usize) -> Result<usize> {
    f.number.map_or(Ok(position), |n| usize::try_from(n).map_err(|_| parse_error(path, at, format!("frame number {n} is too large"))))
}

/// Reads a `skelfuse hands` JSON-lines file line by line (never whole): `each(frame, place,
/// line)` for every non-empty line, `frame` its `number`, else its position among them.
fn read_lines(path: &Path, mut each: impl FnMut(usize, &str, LineFrame) -> Result<()>) -> Result<()> {
    use std::io::BufRead;
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let mut frame = 0;
    for (k, line) in std::io::BufReader::with_capacity(1 << 20, file).lines().enumerate() {
        let at = format!("line {}", k + 1);
        let line = line.map_err(|e| parse_error(path, &at, format!("unreadable (not UTF-8 text?): {e}")))?;
        if line.trim().is_empty() {
            continue;
        }
        let f: LineFrame = serde_json::from_str(&line).map_err(|e| parse_error(path, &at, e))?;
        each(line_frame(path, &at, &f, frame)?, &at, f)?;
        frame += 1;
    }
    Ok(())
}

/// One recording's hands from its JSON-lines file, by frame.
fn load_lines(path: &Path, layout: LayoutId) -> Result<BTreeMap<usize, FrameHands>> {
    let mut frames = BTreeMap::new();
    read_lines(path, |t, at, f| {
        let fh = line_hands(path, at, t, f)?;
        check_frame(path, at, &fh, layout)?;
        if frames.insert(t, fh).is_some() {
            return Err(parse_error(path, at, format!("frame {t} listed twice")));
        }
        Ok(())
    })?;
    Ok(frames)
}

/// Reads `skelfuse hands` JSON lines held in memory (the file stem is the recording) into the
/// JSON form.
fn from_lines(files: &[(String, std::path::PathBuf, Vec<u8>)]) -> Result<(HandFile, bool)> {
    let mut recordings = BTreeMap::new();
    let mut info = LinesInfo::default();
    for (rec, path, bytes) in files {
        let text = std::str::from_utf8(bytes).map_err(|_| parse_error(path, "file", "not UTF-8 text"))?;
        let mut frames = Vec::new();
        for (k, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let at = format!("line {}", k + 1);
            let f: LineFrame = serde_json::from_str(line).map_err(|e| parse_error(path, &at, e))?;
            info.add(path, &at, &f)?;
            let number = line_frame(path, &at, &f, frames.len())?;
            frames.push(line_hands(path, &at, number, f)?);
        }
        recordings.insert(rec.clone(), frames);
    }
    Ok((
        HandFile {
            format: "skelfuse-hands".into(),
            version: 1,
            layout: LayoutId::MediaPipeHand21,
            image: ImageSize { width: info.width, height: info.height },
            recordings,
        },
        info.body_frame,
    ))
}

/// Whether `path`'s first line is a `skelfuse hands` line (read without reading the file whole).
fn first_line_is_hands_line(path: &Path) -> Result<bool> {
    use std::io::BufRead;
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let mut first = Vec::new();
    // At most 1 MiB: a hands line is a few kB; a skelfuse-hands JSON document may have no line
    // break at all.
    std::io::Read::take(std::io::BufReader::new(file), 1 << 20).read_until(b'\n', &mut first).map_err(|e| DataError::io(path, e))?;
    Ok(serde_json::from_slice::<LineFrame>(&first).is_ok())
}

/// The space of world landmarks: the body's camera frame, or hand-centred.
fn world_space(body_frame: bool) -> CoordSpace {
    if body_frame {
        CoordSpace::Camera { unit: LengthUnit::M }
    } else {
        CoordSpace::HandCentred { unit: LengthUnit::M }
    }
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
    store: Store,
    has_world: bool,
    pix: CoordSpace,
    world: CoordSpace,
}

/// Where the hands are: parsed whole (a skelfuse-hands JSON file), or `<recording>.jsonl` files
/// checked line by line when opened and read again one recording at a time as its clips come, so
/// that memory holds one recording's hands, whatever the files' size.
enum Store {
    /// Recording -> frame number -> hands.
    Whole(BTreeMap<String, BTreeMap<usize, FrameHands>>),
    Lines {
        files: BTreeMap<String, PathBuf>,
        current: Option<(String, BTreeMap<usize, FrameHands>)>,
    },
}

impl HandAttacher {
    /// Reads and checks the hands of `path` (a file or a folder of `<recording>.jsonl`). JSON-lines
    /// files are read line by line and not kept: memory stays flat in their size.
    pub fn open(path: &Path) -> Result<Self> {
        let files: Vec<PathBuf> = if path.is_dir() {
            let entries = std::fs::read_dir(path).map_err(|e| DataError::io(path, e))?;
            let mut paths: Vec<_> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "jsonl")).collect();
            paths.sort();
            if paths.is_empty() {
                return Err(parse_error(path, "folder", "no <recording>.jsonl hand files"));
            }
            paths
        } else if first_line_is_hands_line(path)? {
            vec![path.to_path_buf()]
        } else {
            let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
            return Self::from_bytes(path, &bytes);
        };
        let layout = LayoutId::MediaPipeHand21;
        let mut info = LinesInfo::default();
        let mut by_recording = BTreeMap::new();
        for p in files {
            read_lines(&p, |t, at, f| {
                info.add(&p, at, &f)?;
                let fh = line_hands(&p, at, t, f)?;
                info.has_world |= check_frame(&p, at, &fh, layout)?;
                Ok(())
            })?;
            by_recording.insert(p.file_stem().unwrap_or_default().to_string_lossy().into_owned(), p);
        }
        Ok(Self {
            path: path.to_path_buf(),
            layout,
            store: Store::Lines { files: by_recording, current: None },
            has_world: info.has_world,
            pix: CoordSpace::ImagePixels { width: info.width, height: info.height },
            world: world_space(info.body_frame),
        })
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
        // Check every hand once, and index frames.
        let mut index: BTreeMap<String, BTreeMap<usize, FrameHands>> = BTreeMap::new();
        let mut has_world = false;
        for (rec, frames) in file.recordings {
            let map = index.entry(rec.clone()).or_default();
            for (k, f) in frames.into_iter().enumerate() {
                has_world |= check_frame(path, &format!("recordings.{rec}[{k}]"), &f, layout)?;
                let frame = f.frame;
                if map.insert(frame, f).is_some() {
                    return Err(parse_error(path, format!("recordings.{rec}[{k}]"), format!("frame {frame} listed twice")));
                }
            }
        }
        let pix = CoordSpace::ImagePixels { width: file.image.width, height: file.image.height };
        Ok(Self { path: path.to_path_buf(), layout, store: Store::Whole(index), has_world, pix, world: world_space(body_frame) })
    }

    /// Every clip of `parsed` with its hands; clips whose recording has none go to its errors.
    pub fn attach_all(&mut self, parsed: &mut Parsed) -> Result<()> {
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
    /// recording is not in the hand file. Hand views the format gave without any joint (OpenPose
    /// run without `--hand`: empty hand arrays) are replaced; a clip that already has hand
    /// joints, or no recording frames, is an error.
    pub fn attach(&mut self, mut clip: RawClip, errors: &mut Vec<Skipped>) -> Result<Option<RawClip>> {
        let path = self.path.clone();
        let path = path.as_path();
        let layout = self.layout;
        let j_n = layout.num_joints();
        if clip.views.iter().any(|(k, v)| k.part != Part::Body && v.conf().iter().any(|&c| c > 0.0)) {
            return Err(parse_error(path, format!("clip {}", clip.id), "the import already has hand joints"));
        }
        clip.views.retain(|k, _| k.part == Part::Body);
        let Some(origin) = clip.origin.clone() else {
            return Err(parse_error(path, format!("clip {}", clip.id), "this format gives no recording frames to attach hands by"));
        };
        let layout_id = self.layout;
        let frames = match &mut self.store {
            Store::Whole(index) => index.get(origin.recording.as_str()),
            Store::Lines { files, current } => {
                if current.as_ref().is_none_or(|(r, _)| *r != origin.recording) {
                    *current = match files.get(origin.recording.as_str()) {
                        Some(p) => Some((origin.recording.clone(), load_lines(p, layout_id)?)),
                        None => None,
                    };
                }
                current.as_ref().map(|(_, f)| f)
            }
        };
        let Some(frames) = frames else {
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
