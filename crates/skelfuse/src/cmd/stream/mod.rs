//! `skelfuse stream`: live recognition on JSON-line frames (stdin or TCP), or on a camera or
//! video, estimating the skeletons as frames come (`camera`).

mod camera;
mod live;
mod segments;
mod server;

use super::predict::top_of;
use anyhow::{Context, Result};
use clap::Args;
use server::{Mailbox, ReaderSettings};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct StreamArgs {
    /// Run directory (its best model, selection and normalization are used).
    #[arg(long)]
    pub run: PathBuf,
    /// Frames per window.
    #[arg(long, default_value_t = 48)]
    pub window: usize,
    /// Predict every K frames, the first time once --window frames have come.
    #[arg(long, default_value_t = 8)]
    pub stride: usize,
    /// Listen on a TCP address (e.g. 127.0.0.1:7878) instead of reading stdin; several clients
    /// at once, each with its own window; predictions go to stdout and back to the client. An
    /// address other machines can reach needs --token-file.
    #[arg(long)]
    pub listen: Option<String>,
    /// Clients served at once over TCP; one more is refused with a line saying so.
    #[arg(long, default_value_t = 4)]
    pub max_clients: usize,
    /// Seconds a TCP client may send nothing before it is disconnected.
    #[arg(long, default_value_t = 60.0)]
    pub idle_timeout: f64,
    /// Longest frame line accepted, in bytes; a longer one is reported and skipped without
    /// being held in memory (stdin and TCP).
    #[arg(long, default_value_t = 1 << 20)]
    pub max_line_bytes: usize,
    /// A file holding the token that a TCP client's first line must carry (the token itself or
    /// {"token": "..."}); required for a non-loopback --listen.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Also serve a live view on this loopback address (e.g. 127.0.0.1:8080): a page with the
    /// current skeletons, the top classes and latency, updated from every stream received; from
    /// a camera or video, the current frame drawn, only while a page is open (scaled to 640 px
    /// wide, at most 15 frames/s, at the lowest CPU priority).
    #[arg(long)]
    pub http: Option<String>,
    #[command(flatten)]
    pub model: crate::cmd::classifier::ModelRuntimeArgs,
    /// With --http and stdin, --video or --camera input: seconds to keep the live view up after
    /// the input ends.
    #[arg(long, requires = "http")]
    pub http_linger: Option<f64>,
    /// Classes per prediction.
    #[arg(long, default_value_t = 3)]
    pub top: usize,
    /// Also print segment lines as segments are decided, per source: `{"segment": {"class",
    /// "start_frame", "end_frame", "confidence", "decided_frame"}, "source"}` (frames 0-based
    /// among the source's accepted frames, end inclusive), by the online rule and smoothing of
    /// `segment --online`: a frame takes the latest window that ended at or before it, and a new
    /// class is taken on after --min-segment frames of it (the delay this adds). A source's open
    /// segment is decided when it ends. Frames before the first window take the run's last class
    /// (its background, for a run trained on windows). The live page shows them as a timeline.
    /// With dropped windows, frames take the latest window predicted (--no-drop predicts all).
    #[arg(long)]
    pub segments: bool,
    /// With --segments: segments shorter than N frames are not taken on.
    #[arg(long, value_name = "N", default_value_t = 8, requires = "segments")]
    pub min_segment: usize,
    /// Predict every window even when frames arrive faster than the model runs (reading waits);
    /// by default a window not yet predicted is replaced by the newer one (dropped, counted).
    #[arg(long)]
    pub no_drop: bool,
    /// Recognize from a camera instead of frame lines: a video device read by ffmpeg's v4l2
    /// input (Linux), e.g. /dev/video0. The skeletons the run reads are estimated in video mode
    /// (pose, or holistic where the run reads hands).
    #[arg(long, value_name = "DEVICE", conflicts_with_all = ["listen", "video"])]
    pub camera: Option<PathBuf>,
    /// With --camera: the frame size to ask the camera for, e.g. 640x480.
    #[arg(long, value_name = "WxH", requires = "camera")]
    pub camera_size: Option<String>,
    /// With --camera: the frame rate to ask the camera for.
    #[arg(long, value_name = "FPS", requires = "camera")]
    pub camera_fps: Option<f64>,
    /// Recognize from a video file instead of frame lines, as from a camera (see --camera); every
    /// frame is estimated unless --realtime.
    #[arg(long, value_name = "FILE", conflicts_with = "listen")]
    pub video: Option<PathBuf>,
    /// With --video: play it at its own frame rate, as a camera delivers frames; frames that
    /// arrive while estimation is behind are dropped (oldest first, counted).
    #[arg(long, requires = "video")]
    pub realtime: bool,
    /// With --camera or --video: decoded frames waiting for estimation; when it falls behind, the
    /// oldest is dropped. Live, holistic estimation holds at most 2 more frames in its work.
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub frame_queue: usize,
    #[command(flatten)]
    pub estimation: super::pose::EstimationArgs,
}

pub fn run(a: StreamArgs) -> Result<()> {
    // Beside a camera's or video's estimation, ONNX Runtime gets one thread (as libtorch does).
    let live_frames = a.camera.is_some() || a.video.is_some();
    let (enc, model) = super::classifier::load(&a.run, a.model.model_runtime, skelfuse_nn::run::config::DeviceChoice::Cpu, live_frames.then_some(1))?;
    // Validate the window settings once, before any input.
    skelfuse_nn::infer::stream::Streamer::new(enc.clone(), a.window, a.stride)?;
    let token = match &a.token_file {
        Some(p) => {
            let t = std::fs::read_to_string(p).with_context(|| format!("reading the token file {}", p.display()))?.trim().to_string();
            if t.is_empty() {
                anyhow::bail!("the token file {} is empty", p.display());
            }
            Some(t)
        }
        None => None,
    };
    if let Some(addr) = &a.listen {
        server::check_access(addr, token.as_deref())?;
    }
    if a.max_clients == 0 || a.max_line_bytes == 0 || a.idle_timeout <= 0.0 {
        anyhow::bail!("--max-clients, --max-line-bytes and --idle-timeout must be positive");
    }
    let mailbox = Mailbox::default();
    let settings = ReaderSettings {
        enc: enc.clone(),
        window: a.window,
        stride: a.stride,
        no_drop: a.no_drop,
        listen: a.listen.clone(),
        max_clients: a.max_clients,
        idle_timeout: std::time::Duration::from_secs_f64(a.idle_timeout),
        max_line_bytes: a.max_line_bytes,
        token,
    };
    let live = live::Live::default();
    if let Some(addr) = &a.http {
        server::check_access(addr, None)
            .map_err(|_| anyhow::anyhow!("--http {addr} is reachable from other machines; the live view has no access control, serve it on 127.0.0.1"))?;
        let bound = live::spawn(addr, &enc, live.clone())?;
        eprintln!("live view on http://{bound}/");
    }
    if a.camera.is_some() || a.video.is_some() {
        let r = camera::run(&a, &enc, &model, a.http.is_some().then(|| live.clone()));
        ended(&a, &live, &r);
        linger(&a)?;
        return r;
    }
    let reader = server::spawn_reader(settings, mailbox.clone());
    let stdout = std::io::stdout();
    let mut predictions = 0u64;
    let mut segments = a.segments.then(|| segments::Segments::new(&enc.classes, a.min_segment));
    while let Some((job, dropped)) = segments::next_window(&mailbox, &mut segments)? {
        let probs = model.probabilities_of(&enc.encode(&job.window.clip)?)?;
        let top: Vec<_> = top_of(&probs, &enc.classes, a.top).into_iter().map(|(c, p)| serde_json::json!({"class": c, "probability": p})).collect();
        let out = serde_json::json!({
            "timestamp": job.window.last_timestamp,
            "window": [job.window.first_timestamp, job.window.last_timestamp],
            "top": top,
            "latency_ms": job.arrived.elapsed().as_secs_f64() * 1000.0,
            "dropped": dropped,
        })
        .to_string();
        predictions += 1;
        let decided = segments.as_mut().map(|s| s.window(&job.source, job.window.last_frame, &probs)).unwrap_or_default();
        if a.http.is_some() {
            let mut ev: serde_json::Value = serde_json::from_str(&out).expect("just made");
            ev["source"] = job.source.clone().into();
            ev["predictions"] = predictions.into();
            ev["frame"] = live::last_frame(&job.window.clip);
            if let Some(s) = &segments {
                ev["segments"] = s.live(&job.source);
            }
            live.publish(&ev);
        }
        writeln!(stdout.lock(), "{out}")?;
        for line in &decided {
            writeln!(stdout.lock(), "{line}")?;
        }
        if let Some(r) = &job.reply {
            // A client that went away or does not read does not stop the server.
            server::send_reply(r, out, &job.source);
            for line in decided {
                server::send_reply(r, line.to_string(), &job.source);
            }
        }
    }
    let r = reader.join().map_err(|_| anyhow::anyhow!("the reader thread panicked")).and_then(|r| r);
    ended(&a, &live, &r);
    linger(&a)?;
    r
}

/// With --http: tells the live page that the input has ended, or why it stopped.
fn ended(a: &StreamArgs, live: &live::Live, r: &Result<()>) {
    if a.http.is_some() {
        live.merge(&match r {
            Ok(()) => serde_json::json!({"state": "ended", "message": ""}),
            Err(e) => serde_json::json!({"state": "error", "message": format!("{e:#}")}),
        });
    }
}

/// With --http and --http-linger: the input has ended; keeps the live view up for a while
/// (showing the last event).
fn linger(a: &StreamArgs) -> Result<()> {
    if let (Some(_), Some(linger)) = (&a.http, a.http_linger) {
        std::thread::sleep(std::time::Duration::from_secs_f64(linger));
    }
    Ok(())
}
