//! `stream --camera DEVICE | --video FILE`: live recognition from frames. Three threads:
//!
//! - the reader: ffmpeg decodes the camera (`v4l2`) or the video (at its own frame rate with
//!   `--realtime`) into a bounded frame queue; when the queue is full the oldest frame is dropped
//!   (counted), so a slow estimator sees the newest frames and memory stays flat. A video without
//!   `--realtime` is read as fast as it is estimated: no frame is dropped.
//! - the estimator: pose or holistic in video mode (what the run reads), the frame line of the
//!   run's views, the window schedule of `stream`; due windows go to the mailbox (the newest
//!   replaces one still waiting, as for frame lines), and with `--http` the newest frame is
//!   handed to the live view.
//! - with `--http`, the live view: while a page is connected, the newest frame scaled down to
//!   640 px wide, its skeletons and the current class drawn, JPEG-encoded at the lowest CPU
//!   priority, at most 15 a second and no faster than the page fetches them.
//! - this thread: the model, one window at a time; predictions printed as `stream` prints them.

use super::live::Live;
use super::segments::Segments;
use super::server::{Ended, Job, Mailbox};
use super::StreamArgs;
use crate::cmd::pose::{Estimator, Kind};
use crate::cmd::predict::top_of;
use crate::overlay::Painter;
use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use skelfuse_hands::frame::VideoFrames;
use skelfuse_nn::infer::stream::{FrameLine, Streamer};
use skelfuse_nn::infer::video::{Estimation, VideoViews};
use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A decoded frame waiting for estimation: the image and [`Captured`].
type Frame = (image::RgbImage, Captured);

/// When and how a frame was decoded.
struct Captured {
    /// Its number among the frames decoded (dropped ones included), 0-based.
    index: u64,
    at: Instant,
    /// Reading it from ffmpeg ([`VideoFrames::last_read`]).
    decode: Duration,
}

#[derive(Default)]
struct QueueState {
    items: VecDeque<Frame>,
    dropped: u64,
    /// None while frames come; then Ok at the end or Err with why decoding stopped.
    end: Option<std::result::Result<(), String>>,
}

/// The bounded frame queue between the reader and the estimator.
struct FrameQueue {
    state: Mutex<QueueState>,
    cv: Condvar,
    capacity: usize,
    /// Wait for room instead of dropping (a video read as fast as it is estimated).
    lossless: bool,
}

impl FrameQueue {
    fn lock(&self) -> std::sync::MutexGuard<'_, QueueState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues a frame; false once the queue has ended (the reader stops).
    fn push(&self, f: Frame) -> bool {
        let mut s = self.lock();
        while self.lossless && s.items.len() >= self.capacity && s.end.is_none() {
            s = self.cv.wait(s).unwrap_or_else(|e| e.into_inner());
        }
        if s.end.is_some() {
            return false;
        }
        if s.items.len() >= self.capacity {
            s.items.pop_front();
            s.dropped += 1;
        }
        s.items.push_back(f);
        self.cv.notify_all();
        true
    }

    fn finish(&self, end: std::result::Result<(), String>) {
        let mut s = self.lock();
        s.end.get_or_insert(end);
        self.cv.notify_all();
    }

    /// The oldest waiting frame; None at the end.
    fn pop(&self) -> Option<std::result::Result<Frame, String>> {
        let mut s = self.lock();
        loop {
            if let Some(c) = s.items.pop_front() {
                self.cv.notify_all();
                return Some(Ok(c));
            }
            match &s.end {
                Some(Err(e)) => {
                    let e = e.clone();
                    s.end = Some(Ok(()));
                    return Some(Err(e));
                }
                Some(Ok(())) => return None,
                None => s = self.cv.wait(s).unwrap_or_else(|e| e.into_inner()),
            }
        }
    }

    fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    /// Whether estimation keeps up with the frames as they come: none waits for it (a video
    /// read as fast as it is estimated always keeps up; its frames wait by design).
    fn keeping_up(&self) -> bool {
        self.lossless || self.lock().items.is_empty()
    }
}

/// Most live-view frames drawn a second.
const VIEW_FPS: f64 = 15.0;

/// A frame for the live view.
struct Shown {
    img: image::RgbImage,
    pose: skelfuse_core::pose_file::FramePose,
    label: Option<String>,
    index: u64,
    /// The frame in the run's views, for the page's canvas.
    frame: Value,
}

/// The newest frame for the live view (one slot: a newer frame replaces one not yet drawn).
#[derive(Default)]
struct ViewSlot {
    slot: Mutex<(Option<Shown>, bool)>,
    cv: Condvar,
}

impl ViewSlot {
    fn put(&self, s: Shown) {
        self.slot.lock().unwrap_or_else(|e| e.into_inner()).0 = Some(s);
        self.cv.notify_all();
    }

    fn close(&self) {
        self.slot.lock().unwrap_or_else(|e| e.into_inner()).1 = true;
        self.cv.notify_all();
    }

    /// The newest frame not yet drawn, once `ready` says to draw one (a page is connected and
    /// estimation keeps up); once closed, the last frame not yet drawn (whether watched or not,
    /// for a page opened later), then None. `ready` is asked as each frame is put.
    fn take_when(&self, ready: impl Fn() -> bool) -> Option<Shown> {
        let mut g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if g.1 || (g.0.is_some() && ready()) {
                return g.0.take();
            }
            // Nobody notifies this slot when a page connects: look again shortly.
            g = self.cv.wait_timeout(g, Duration::from_millis(50)).unwrap_or_else(|e| e.into_inner()).0;
        }
    }
}

/// Widest live-view frame drawn, px: larger frames are scaled down to it before drawing and
/// JPEG encoding (the page shows them no larger).
pub const VIEW_WIDTH: u32 = 640;

/// `img` scaled down to at most [`VIEW_WIDTH`] wide (each pixel the mean of the pixels it
/// covers), and the factor its pixels were scaled by.
fn for_view<'a>(resizer: &mut fast_image_resize::Resizer, img: &'a image::RgbImage) -> Result<(std::borrow::Cow<'a, image::RgbImage>, f32)> {
    use fast_image_resize::{FilterType, ResizeAlg, ResizeOptions};
    let (w, h) = img.dimensions();
    if w <= VIEW_WIDTH {
        return Ok((std::borrow::Cow::Borrowed(img), 1.0));
    }
    let scale = VIEW_WIDTH as f32 / w as f32;
    let nh = ((h as f32 * scale).round() as u32).max(1);
    let mut small = image::RgbImage::new(VIEW_WIDTH, nh);
    resizer.resize(img, &mut small, &ResizeOptions::new().resize_alg(ResizeAlg::Convolution(FilterType::Box)))?;
    Ok((std::borrow::Cow::Owned(small), scale))
}

/// A live-view frame as JPEG, quality 80.
fn view_jpeg(img: &image::RgbImage) -> Result<Vec<u8>> {
    let (w, h) = img.dimensions();
    let (w16, h16) = (u16::try_from(w), u16::try_from(h));
    let (Ok(w16), Ok(h16)) = (w16, h16) else { bail!("a live-view frame of {w} x {h} is too large for JPEG") };
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 80).encode(img.as_raw(), w16, h16, jpeg_encoder::ColorType::Rgb)?;
    Ok(jpeg)
}

/// Gives the calling thread the lowest CPU priority, so that the live view only gets the time
/// estimation and the model leave (Linux: a thread's nice value is its own).
fn lowest_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority has no memory effects; `who` 0 is the calling thread on Linux.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, 19);
    }
}

/// Mean of the last values of a stage, in milliseconds.
#[derive(Default, Clone)]
struct Recent(VecDeque<f64>);

impl Recent {
    fn add(&mut self, d: Duration) {
        if self.0.len() == 30 {
            self.0.pop_front();
        }
        self.0.push_back(d.as_secs_f64() * 1000.0);
    }

    fn mean(&self) -> Option<f64> {
        (!self.0.is_empty()).then(|| self.0.iter().sum::<f64>() / self.0.len() as f64)
    }
}

/// Per-stage times, shared by the estimator (decode, pose, hands, view) and the model thread
/// (encode, model).
#[derive(Default)]
struct Stages {
    decode: Recent,
    pose: Recent,
    hands: Recent,
    view: Recent,
    encode: Recent,
    model: Recent,
    /// Instants of the last frames estimated, for the frame rate.
    done: VecDeque<Instant>,
    frames: u64,
    label: Option<String>,
}

impl Stages {
    fn json(&self, dropped: u64) -> Value {
        let fps = match (self.done.front(), self.done.back()) {
            (Some(a), Some(b)) if self.done.len() > 1 => (self.done.len() - 1) as f64 / b.duration_since(*a).as_secs_f64().max(1e-9),
            _ => 0.0,
        };
        json!({
            "fps": fps,
            "frames": self.frames,
            "frames_dropped": dropped,
            "stages_ms": {
                "decode": self.decode.mean(), "pose": self.pose.mean(), "hands": self.hands.mean(),
                "view": self.view.mean(), "encode": self.encode.mean(), "model": self.model.mean(),
            },
        })
    }
}

/// The current frame in the run's views for the live view's canvas (null: a missing joint).
fn frame_json(line: &FrameLine) -> Value {
    let part = |pts: &Option<Vec<Vec<f32>>>, conf: &Option<Vec<f32>>| -> Value {
        match pts {
            None => Value::Null,
            Some(p) => p.iter().enumerate().map(|(j, q)| if conf.as_ref().is_none_or(|c| c[j] > 0.0) { json!(q) } else { Value::Null }).collect(),
        }
    };
    json!({
        "body": part(&Some(line.body.clone()), &line.body_conf),
        "left_hand": part(&line.left_hand, &line.left_hand_conf),
        "right_hand": part(&line.right_hand, &line.right_hand_conf),
    })
}

/// ffmpeg's input for `--camera` or `--video`, and the frame rate windows are timed by (None:
/// the wall clock).
fn input(a: &StreamArgs) -> Result<(VideoFrames, Option<f64>, String)> {
    if let Some(dev) = &a.camera {
        if !dev.exists() {
            let found: Vec<String> = std::fs::read_dir("/dev")
                .map(|d| d.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.starts_with("video")).collect())
                .unwrap_or_default();
            let found = if found.is_empty() { "none".to_string() } else { found.iter().map(|n| format!("/dev/{n}")).collect::<Vec<_>>().join(", ") };
            bail!("--camera {}: no such camera device (video devices here: {found})", dev.display());
        }
        let mut opts: Vec<String> = vec!["-f".into(), "v4l2".into()];
        if let Some(size) = &a.camera_size {
            opts.extend(["-video_size".into(), size.clone()]);
        }
        if let Some(fps) = a.camera_fps {
            opts.extend(["-framerate".into(), fps.to_string()]);
        }
        let opts: Vec<&str> = opts.iter().map(String::as_str).collect();
        return Ok((VideoFrames::input(dev, &opts, dev.as_os_str())?, None, format!("camera {}", dev.display())));
    }
    let video = a.video.as_ref().expect("--camera or --video");
    if !video.is_file() {
        bail!("--video {}: no such video file", video.display());
    }
    let fps = skelfuse_hands::frame::frame_rate(video).unwrap_or(30.0);
    let opts: &[&str] = if a.realtime { &["-re"] } else { &[] };
    Ok((VideoFrames::input(video, opts, video.as_os_str())?, Some(fps), format!("video {}", video.display())))
}

/// Holistic's frames in flight live (see `Holistic::ahead`).
pub const LIVE_AHEAD: usize = 2;

/// What the reader, the estimator, the live view and the classifier of one camera or video
/// share: the decoded frames' queue, the stages' times, the windows' mailbox and the newest
/// frame for the live view.
#[derive(Clone)]
struct Shared {
    queue: Arc<FrameQueue>,
    stages: Arc<Mutex<Stages>>,
    mailbox: Mailbox,
    view: Arc<ViewSlot>,
}

pub fn run(a: &StreamArgs, enc: &skelfuse_nn::run::encoder::EncoderState, model: &crate::cmd::classifier::Classifier, live: Option<Live>) -> Result<()> {
    let views = VideoViews::of(enc).with_context(|| format!("run {}", a.run.display()))?;
    let streamer = Streamer::new(enc.clone(), a.window, a.stride)?;
    anyhow::ensure!(a.frame_queue > 0, "--frame-queue must be at least 1");
    let kind = match views.estimation() {
        Estimation::Pose => Kind::Pose,
        Estimation::Holistic => Kind::Holistic,
    };
    let mut est = Estimator::load(&a.estimation, kind, 1, true, Estimator::video_sessions(kind))?;
    let lossless = a.video.is_some() && !a.realtime;
    if !lossless {
        // Live, the frames held in the estimation beside the queue stay few, so that where it
        // falls behind the queue drops frames rather than the labels lagging.
        est.set_ahead(LIVE_AHEAD);
    }
    // The estimation keeps the cores busy; libtorch's own thread pool beside it would
    // oversubscribe them.
    skelfuse_nn::infer::classifier::one_torch_thread();
    let (frames, fps, source) = input(a)?;
    let sh = Shared {
        queue: Arc::new(FrameQueue { state: Default::default(), cv: Condvar::new(), capacity: a.frame_queue, lossless }),
        stages: Arc::new(Mutex::new(Stages::default())),
        mailbox: Mailbox::default(),
        view: Arc::new(ViewSlot::default()),
    };
    let started = Instant::now();
    eprintln!("recognizing from {source} ({} estimation{})", kind_name(kind), if a.http.is_some() { ", live view" } else { "" });
    // Not scoped: a camera's reader may be blocked on its next frame when estimation fails, and
    // is then left to end with the process (its ffmpeg with it).
    let reader = spawn_reader(frames, sh.queue.clone());
    std::thread::scope(|scope| -> Result<()> {
        let estimator = {
            let (sh, live, est, source, no_drop) = (sh.clone(), live.clone(), &est, source.clone(), a.no_drop);
            scope.spawn(move || estimate(est, views, streamer, &sh, live, &source, Timing { fps, started }, no_drop))
        };
        let viewer = live.clone().map(|live| {
            let (sh, source) = (sh.clone(), source.clone());
            scope.spawn(move || draw_view(&live, &sh, &source))
        });
        classify(a, enc, model, &sh, live.as_ref())?;
        // The estimator has ended (the mailbox is closed): stop the reader if it still runs.
        let result = estimator.join().map_err(|_| anyhow::anyhow!("the estimation thread panicked"))?;
        if let Some(v) = viewer {
            v.join().map_err(|_| anyhow::anyhow!("the live view thread panicked"))??;
        }
        // The reader stops at its next frame.
        sh.queue.finish(Ok(()));
        result.with_context(|| source.clone())
    })?;
    // Estimation ended with the frames, so the reader has ended too.
    let _ = reader.join();
    let s = lock(&sh.stages);
    eprintln!("{source}: {} frames estimated, {} dropped", s.frames, sh.queue.dropped());
    Ok(())
}

/// The decoding thread: every frame into the queue, stamped with its index and time, until
/// the input ends or fails (the queue says so) or the queue is closed.
fn spawn_reader(mut frames: VideoFrames, q: Arc<FrameQueue>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut index = 0;
        loop {
            match frames.next() {
                Some(Ok(img)) => {
                    if !q.push((img, Captured { index, at: Instant::now(), decode: frames.last_read() })) {
                        return;
                    }
                    index += 1;
                }
                Some(Err(e)) => return q.finish(Err(e)),
                None => return q.finish(Ok(())),
            }
        }
    })
}

/// How a frame's timestamp is known: from the video's frame rate, or (a camera) from the time
/// it was captured since the stream started.
#[derive(Clone, Copy)]
struct Timing {
    fps: Option<f64>,
    started: Instant,
}

/// The estimation thread: each queued frame's skeletons estimated, turned into the run's frame
/// line and pushed into the windows; each due window posted to the mailbox, the stages' times
/// kept, the newest frame left for the live view. Closes the mailbox and the view at the end.
#[allow(clippy::too_many_arguments)]
fn estimate(
    est: &Estimator,
    views: VideoViews,
    mut streamer: Streamer,
    sh: &Shared,
    live: Option<Live>,
    source: &str,
    timing: Timing,
    no_drop: bool,
) -> Result<()> {
    let holistic = est.is_holistic();
    let frames = std::iter::from_fn(|| sh.queue.pop()).map(|r| r.map_err(anyhow::Error::msg));
    let run = est.track(frames, |_, img, cap, e| {
        let f = e.line(skelfuse_hands::frame::VideoFrames::frame_name(cap.index as usize), &img, holistic);
        let timestamp = match timing.fps {
            Some(fps) => cap.index as f64 / fps,
            None => cap.at.duration_since(timing.started).as_secs_f64(),
        };
        let line = views.line(&f, timestamp).map_err(anyhow::Error::msg)?;
        let shown = live.as_ref().map(|_| frame_json(&line));
        if let Some(window) = streamer.push_line(line)? {
            sh.mailbox.post(0, Job { window, arrived: cap.at, reply: None, source: source.to_string() }, no_drop);
        }
        let label = {
            let mut s = lock(&sh.stages);
            s.decode.add(cap.decode);
            s.pose.add(e.times.pose);
            if holistic {
                s.hands.add(e.times.hands);
            }
            s.frames += 1;
            if s.done.len() == 30 {
                s.done.pop_front();
            }
            s.done.push_back(Instant::now());
            s.label.clone()
        };
        if let Some(frame) = shown {
            sh.view.put(Shown { img, pose: f, label, index: cap.index, frame });
        }
        Ok(())
    });
    sh.mailbox.leave(0, Ended { source: source.to_string(), frames: streamer.frames() });
    sh.mailbox.close();
    sh.view.close();
    run
}

/// The live view's frames, drawn on a thread of their own at the lowest priority, from the
/// newest estimated frame scaled down to `VIEW_WIDTH`, only while a page is connected, at most
/// `VIEW_FPS` a second, once the page has fetched the last one, and live only while no decoded
/// frame waits for estimation (where it falls behind, the page's frames stop first, and with
/// them the browser's work on them): the estimator never waits, and nothing is drawn for nobody.
fn draw_view(live: &Live, sh: &Shared, source: &str) -> Result<()> {
    lowest_priority();
    let mut painter = Painter::default();
    let mut resizer = fast_image_resize::Resizer::new();
    while let Some(s) = sh.view.take_when(|| live.watching() && sh.queue.keeping_up()) {
        let t0 = Instant::now();
        let (small, scale) = for_view(&mut resizer, &s.img)?;
        let drawn = painter.draw_scaled(&small, &s.pose, s.label.as_deref(), scale)?;
        let jpeg = view_jpeg(&drawn)?;
        live.set_image(jpeg);
        let took = t0.elapsed();
        let video = {
            let mut st = lock(&sh.stages);
            st.view.add(took);
            st.json(sh.queue.dropped())
        };
        live.merge(&json!({"source": source, "image": s.index + 1, "video": video, "frame": s.frame}));
        live.wait_fetched(Duration::from_secs(1));
        std::thread::sleep(Duration::from_secs_f64(1.0 / VIEW_FPS).saturating_sub(t0.elapsed()));
    }
    Ok(())
}

/// Each window the mailbox hands out encoded and classified: its line on stdout (and the
/// segments it decides), the live page told. Returns when the estimator has closed the mailbox.
fn classify(
    a: &StreamArgs,
    enc: &skelfuse_nn::run::encoder::EncoderState,
    model: &crate::cmd::classifier::Classifier,
    sh: &Shared,
    live: Option<&Live>,
) -> Result<()> {
    use std::io::Write;
    let mut predictions = 0u64;
    let stdout = std::io::stdout();
    let mut segments = a.segments.then(|| Segments::new(&enc.classes, a.min_segment));
    while let Some((job, dropped)) = super::segments::next_window(&sh.mailbox, &mut segments)? {
        let t0 = Instant::now();
        let images = enc.encode(&job.window.clip)?;
        let t1 = Instant::now();
        let probs = model.probabilities_of(&images)?;
        let top = top_of(&probs, &enc.classes, a.top);
        let label = top.first().map(|(c, p)| format!("{c} {:.0}%", 100.0 * p));
        let video = {
            let mut s = lock(&sh.stages);
            s.encode.add(t1 - t0);
            s.model.add(t1.elapsed());
            s.label = label;
            s.json(sh.queue.dropped())
        };
        predictions += 1;
        let top: Vec<Value> = top.into_iter().map(|(c, p)| json!({"class": c, "probability": p})).collect();
        let out = json!({
            "timestamp": job.window.last_timestamp,
            "window": [job.window.first_timestamp, job.window.last_timestamp],
            "top": top,
            "latency_ms": job.arrived.elapsed().as_secs_f64() * 1000.0,
            "dropped": dropped,
            "frames_dropped": video["frames_dropped"],
            "stages_ms": video["stages_ms"],
        });
        let decided = segments.as_mut().map(|s| s.window(&job.source, job.window.last_frame, &probs)).unwrap_or_default();
        if let Some(live) = live {
            let mut ev = out.clone();
            ev["source"] = job.source.clone().into();
            ev["predictions"] = predictions.into();
            ev["video"] = video;
            if let Some(s) = &segments {
                ev["segments"] = s.live(&job.source);
            }
            live.merge(&ev);
        }
        writeln!(stdout.lock(), "{out}")?;
        for line in decided {
            writeln!(stdout.lock(), "{line}")?;
        }
    }
    Ok(())
}

fn lock(s: &Mutex<Stages>) -> std::sync::MutexGuard<'_, Stages> {
    s.lock().unwrap_or_else(|e| e.into_inner())
}

fn kind_name(k: Kind) -> &'static str {
    match k {
        Kind::Pose => "pose",
        Kind::Holistic => "holistic",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1280 x 720 frame of 2 x 2 blocks, each of one value and its neighbours' mean known.
    fn blocks() -> image::RgbImage {
        image::RgbImage::from_fn(1280, 720, |x, y| {
            let v = ((x / 2 + 3 * (y / 2)) % 200) as u8;
            image::Rgb([v, 255 - v, if (x + y) % 2 == 0 { 100 } else { 200 }])
        })
    }

    #[test]
    fn a_wide_frame_is_scaled_to_the_view_width_each_pixel_the_mean_it_covers() {
        let img = blocks();
        let mut resizer = fast_image_resize::Resizer::new();
        let (small, scale) = for_view(&mut resizer, &img).unwrap();
        assert_eq!(small.dimensions(), (VIEW_WIDTH, 360));
        assert_eq!(scale, 0.5);
        // Each view pixel covers one 2 x 2 block: its value, and 150 (the mean of 100 and 200)
        // in blue; box weights are exact here up to rounding.
        for (x, y) in [(0, 0), (17, 5), (639, 359), (320, 180)] {
            let v = ((x + 3 * y) % 200) as i32;
            let p = small.get_pixel(x, y).0;
            assert!((p[0] as i32 - v).abs() <= 1 && (p[1] as i32 - (255 - v)).abs() <= 1 && (p[2] as i32 - 150).abs() <= 1, "({x}, {y}): {p:?}, want {v}");
        }
        let narrow = image::RgbImage::new(640, 480);
        let (same, scale) = for_view(&mut resizer, &narrow).unwrap();
        assert!(matches!(same, std::borrow::Cow::Borrowed(_)) && scale == 1.0);
    }

    #[test]
    fn a_view_frame_encodes_to_a_jpeg_that_decodes_to_it() {
        let img = image::RgbImage::from_fn(640, 360, |x, y| image::Rgb([(x / 3) as u8, (y / 2) as u8, 128]));
        let jpeg = view_jpeg(&img).unwrap();
        let back = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg).unwrap().to_rgb8();
        assert_eq!(back.dimensions(), img.dimensions());
        let mean_err: f64 = back.as_raw().iter().zip(img.as_raw()).map(|(a, b)| (*a as f64 - *b as f64).abs()).sum::<f64>() / img.as_raw().len() as f64;
        assert!(mean_err < 2.0, "mean abs error {mean_err}");
        assert!(view_jpeg(&image::RgbImage::new(70_000, 1)).is_err());
    }
}
