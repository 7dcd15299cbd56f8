//! Recordings as the estimation commands (`skelfuse hands`, `pose`, `holistic`) and the Python
//! package read them: a recording's frames ([`Source`]: image files in name order, or a video
//! streamed from ffmpeg), decoded ahead ([`decoded`]) or estimated several at a time
//! ([`map_frames`]), and sets of recordings ([`list`]) estimated a few at a time, each written
//! whole when done ([`run_set`]).

use crate::frame::{decode_rgb, VideoFrames};
use crate::{HandsError, Result};
use image::RgbImage;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::sync_channel;
use std::sync::Mutex;

/// Video file extensions a recording folder's listing takes (besides folders of frames).
pub const VIDEO_EXTENSIONS: &[&str] = &["mp4", "avi", "mkv", "mov", "webm", "m4v", "mpg", "mpeg"];

/// A recording's frames: image files in frame order, or a video file streamed from ffmpeg
/// ([`VideoFrames`]: no frame stored on disk).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    Files(Vec<PathBuf>),
    Video(PathBuf),
}

/// A frame that could not be read or estimated.
pub fn frame_error(recording: &str, t: usize, place: &Path, msg: impl std::fmt::Display) -> HandsError {
    HandsError::Frame { recording: recording.to_string(), frame: t + 1, place: place.to_path_buf(), msg: msg.to_string() }
}

impl Source {
    /// A folder's PNG/JPEG files in name order, or a video file.
    pub fn of(input: &Path) -> Result<Self> {
        let bad = |msg: String| HandsError::Input { path: input.to_path_buf(), msg };
        if input.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(input)
                .map_err(|e| bad(e.to_string()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| ["png", "jpg", "jpeg"].contains(&x.to_string_lossy().to_lowercase().as_str())))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(bad("no PNG or JPEG frames".into()));
            }
            return Ok(Source::Files(files));
        }
        if !input.exists() {
            return Err(bad("no such folder or video".into()));
        }
        Ok(Source::Video(input.to_path_buf()))
    }

    /// The number of frames, where known before decoding (frame files).
    pub fn known_len(&self) -> Option<usize> {
        match self {
            Source::Files(f) => Some(f.len()),
            Source::Video(_) => None,
        }
    }

    /// The numbers of frame files as the recording's tools number them (the numbers in their
    /// names, [`skelfuse_core::hands_file::numbers_in_names`]); `None` where the names carry none
    /// and for a video, whose frames are numbered by position from 0.
    pub fn file_numbers(&self) -> Option<Vec<u64>> {
        match self {
            Source::Files(f) => skelfuse_core::hands_file::numbers_in_names(f),
            Source::Video(_) => None,
        }
    }

    /// Frame `t`'s name in the output: its file name; in a video `frame_NNNNNN.png`, its
    /// 1-based number as ffmpeg numbers the images it extracts.
    pub fn frame_name(&self, t: usize) -> String {
        match self {
            Source::Files(f) => f[t].file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            Source::Video(_) => VideoFrames::frame_name(t),
        }
    }

    /// Where frame `t` is read from (errors name it): its file, or the video.
    pub fn place(&self, t: usize) -> &Path {
        match self {
            Source::Files(f) => &f[t.min(f.len().saturating_sub(1))],
            Source::Video(v) => v,
        }
    }

    /// Whether the frames are consecutive frames of a video by default (a video file), rather
    /// than images that need not be (a folder).
    pub fn is_video(&self) -> bool {
        matches!(self, Source::Video(_))
    }
}

/// Frame `t`'s pixels from its file (JPEG through libjpeg-turbo's decoder, as MediaPipe's users
/// read it).
pub fn decode_file(recording: &str, t: usize, file: &Path) -> Result<RgbImage> {
    let bytes = std::fs::read(file).map_err(|e| frame_error(recording, t, file, e))?;
    decode_rgb(&bytes).map_err(|e| frame_error(recording, t, file, e))
}

/// The frames of `source` in order, decoded ahead of their use: frame files on `decoders`
/// threads of `scope` (frame k on thread k mod `decoders`, each handing its frames over through
/// a channel two deep), a video by ffmpeg with a thread keeping up to two frames read. A bad
/// frame is an item naming the recording and frame; the iterator ends after it.
pub fn decoded<'scope, 'env>(
    scope: &'scope std::thread::Scope<'scope, 'env>,
    recording: &'env str,
    source: &'env Source,
    decoders: usize,
) -> Result<Box<dyn Iterator<Item = Result<RgbImage>> + 'scope>> {
    match source {
        Source::Files(files) => {
            let n = files.len();
            let decoders = decoders.clamp(1, n.max(1));
            let mut rx = Vec::with_capacity(decoders);
            for k in 0..decoders {
                let (tx, r) = sync_channel::<Result<RgbImage>>(2);
                rx.push(r);
                scope.spawn(move || {
                    for t in (k..n).step_by(decoders) {
                        if tx.send(decode_file(recording, t, &files[t])).is_err() {
                            break;
                        }
                    }
                });
            }
            let mut failed = false;
            Ok(Box::new((0..n).map_while(move |t| {
                if failed {
                    return None;
                }
                let r = rx[t % decoders].recv().unwrap_or_else(|_| Err(frame_error(recording, t, &files[t], "a decoding thread ended early")));
                failed = r.is_err();
                Some(r)
            })))
        }
        Source::Video(path) => {
            let frames = VideoFrames::open(path).map_err(|e| HandsError::Input { path: path.clone(), msg: format!("{recording}: {e}") })?;
            let (tx, rx) = sync_channel(2);
            scope.spawn(move || {
                for f in frames {
                    if tx.send(f).is_err() {
                        break;
                    }
                }
            });
            Ok(Box::new(rx.into_iter().enumerate().map(move |(t, r)| r.map_err(|e| frame_error(recording, t, path, e)))))
        }
    }
}

/// `f(t, frame)` for every frame of `source`, `threads` frames in flight (files decoded on the
/// thread that estimates them; a video's frames taken from ffmpeg in turn); the results in frame
/// order. The first error in frame order ends it (frames after a bad one are not started).
pub fn map_frames<R: Send, E: From<HandsError> + Send>(
    recording: &str,
    source: &Source,
    threads: usize,
    f: impl Fn(usize, RgbImage) -> std::result::Result<R, E> + Sync,
) -> std::result::Result<Vec<R>, E> {
    let next = AtomicUsize::new(0);
    let video = match source {
        Source::Video(path) => {
            Some(Mutex::new(VideoFrames::open(path).map_err(|e| HandsError::Input { path: path.clone(), msg: format!("{recording}: {e}") })?.enumerate()))
        }
        Source::Files(_) => None,
    };
    let take = || -> Option<(usize, Result<RgbImage>)> {
        match (source, &video) {
            (Source::Files(files), _) => {
                let t = next.fetch_add(1, Ordering::Relaxed);
                (t < files.len()).then(|| (t, decode_file(recording, t, &files[t])))
            }
            (Source::Video(path), Some(v)) => {
                let (t, r) = v.lock().expect("no frame reader panicked").next()?;
                Some((t, r.map_err(|e| frame_error(recording, t, path, e))))
            }
            (Source::Video(_), None) => unreachable!("a video is opened above"),
        }
    };
    let done: Mutex<std::collections::BTreeMap<usize, std::result::Result<R, E>>> = Mutex::new(Default::default());
    let failed = AtomicBool::new(false);
    let threads = threads.clamp(1, source.known_len().unwrap_or(usize::MAX).max(1));
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                while !failed.load(Ordering::Relaxed) {
                    let Some((t, img)) = take() else { break };
                    let r = img.map_err(E::from).and_then(|img| f(t, img));
                    failed.fetch_or(r.is_err(), Ordering::Relaxed);
                    done.lock().expect("no estimating thread panicked").insert(t, r);
                }
            });
        }
    });
    // The frames taken are the first ones, each with its result: the first error in frame
    // order, else all of them.
    done.into_inner().expect("no estimating thread panicked").into_values().collect()
}

/// The recordings of a set: (name, path) in order. A folder lists its videos and frame
/// folders by name; a list file has one path per line (relative to the list's folder; `#`
/// comments). Names (file stems) must be unique: each names its output file.
pub fn list(videos: &Path) -> Result<Vec<(String, PathBuf)>> {
    let bad = |msg: String| HandsError::Input { path: videos.to_path_buf(), msg };
    let mut paths = Vec::new();
    if videos.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(videos).map_err(|e| bad(e.to_string()))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
        entries.sort();
        for p in entries {
            let is_video = p.extension().is_some_and(|x| VIDEO_EXTENSIONS.contains(&x.to_string_lossy().to_lowercase().as_str()));
            if p.is_dir() || is_video {
                paths.push(p);
            }
        }
        if paths.is_empty() {
            return Err(bad(format!("no videos ({}) or folders of frames", VIDEO_EXTENSIONS.join(", "))));
        }
    } else {
        let text = std::fs::read_to_string(videos).map_err(|e| bad(format!("reading the recording list: {e}")))?;
        let base = videos.parent().unwrap_or(Path::new("."));
        for line in text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')) {
            paths.push(base.join(line));
        }
        if paths.is_empty() {
            return Err(bad("the recording list is empty".into()));
        }
    }
    let mut seen: std::collections::BTreeMap<String, PathBuf> = std::collections::BTreeMap::new();
    let mut out = Vec::with_capacity(paths.len());
    for p in paths {
        let name = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if let Some(first) = seen.insert(name.clone(), p.clone()) {
            return Err(bad(format!("recordings {} and {} share the name {name:?} (their output would be {name}.jsonl)", first.display(), p.display())));
        }
        out.push((name, p));
    }
    Ok(out)
}

/// Frames of a recording without decoding a video: its frame files, or ffprobe's frame count.
pub fn frame_count(path: &Path) -> Option<u64> {
    if path.is_dir() {
        return Source::of(path).ok().and_then(|s| s.known_len()).map(|n| n as u64);
    }
    let out = std::process::Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-count_packets", "-show_entries", "stream=nb_read_packets", "-of", "csv=p=0"])
        .arg(path)
        .output()
        .ok()?;
    String::from_utf8_lossy(&out.stdout).trim().parse().ok()
}

/// What [`run_set`] did.
#[derive(Debug)]
pub struct SetOutcome<E> {
    /// Frames of the recordings finished.
    pub frames: usize,
    /// The recordings that failed, by index into the set, in order, with their errors.
    pub failures: Vec<(usize, E)>,
}

/// Runs `one(name, path)` (which estimates a recording, writes its output whole and returns its
/// frame count) over `todo` with `in_flight` workers taking recordings in list order.
/// `skip_bad`: a failing recording is reported through `on_skip` and the others go on; else the
/// first failure stops new ones from starting (those under way finish and are kept).
/// `started(k, name)` is called as recording k starts.
pub fn run_set<E: Send>(
    todo: &[(String, PathBuf)],
    in_flight: usize,
    skip_bad: bool,
    started: impl Fn(usize, &str) + Sync,
    on_skip: impl Fn(&str, &E) + Sync,
    one: impl Fn(&str, &Path) -> std::result::Result<usize, E> + Sync,
) -> SetOutcome<E> {
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let frames = AtomicUsize::new(0);
    let failures: Mutex<Vec<(usize, E)>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..in_flight.clamp(1, todo.len().max(1)) {
            scope.spawn(|| loop {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some((name, path)) = todo.get(k) else { break };
                started(k, name);
                match one(name, path) {
                    Ok(n) => {
                        frames.fetch_add(n, Ordering::Relaxed);
                    }
                    Err(e) => {
                        if skip_bad {
                            on_skip(name, &e);
                        } else {
                            stop.store(true, Ordering::Relaxed);
                        }
                        failures.lock().expect("no worker panicked holding the list").push((k, e));
                    }
                }
            });
        }
    });
    let mut failures = failures.into_inner().expect("no worker panicked holding the list");
    failures.sort_by_key(|(k, _)| *k);
    SetOutcome { frames: frames.into_inner(), failures }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_runs_every_recording_once_and_reports_failures_in_order() {
        let todo: Vec<(String, PathBuf)> = (0..7).map(|k| (format!("r{k}"), PathBuf::from(format!("r{k}")))).collect();
        let seen = Mutex::new(Vec::new());
        let out = run_set(
            &todo,
            3,
            true,
            |_, _| {},
            |_, _: &String| {},
            |name, _| {
                seen.lock().unwrap().push(name.to_string());
                if name == "r2" || name == "r5" {
                    Err(format!("{name} is bad"))
                } else {
                    Ok(10)
                }
            },
        );
        assert_eq!(out.frames, 50);
        assert_eq!(out.failures.iter().map(|(k, _)| *k).collect::<Vec<_>>(), [2, 5]);
        let mut seen = seen.into_inner().unwrap();
        seen.sort();
        assert_eq!(seen.len(), 7);
        // Without skip_bad, the first failure stops new recordings from starting.
        let out = run_set(&todo, 1, false, |_, _| {}, |_, _: &String| {}, |name, _| if name == "r1" { Err("bad".to_string()) } else { Ok(1) });
        assert_eq!(out.frames, 1);
        assert_eq!(out.failures.len(), 1);
    }
}
