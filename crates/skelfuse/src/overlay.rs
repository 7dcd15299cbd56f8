//! Skeletons and the current class drawn on video frames (`recognize --overlay`, the live view
//! of `stream --video/--camera`), and the ffmpeg encoder that writes them as a video.
//!
//! Lines and points are drawn with tiny-skia (anti-aliased); the label is an SVG text rendered
//! by resvg with the system's sans-serif font (as report PNGs), kept per text.

use anyhow::{anyhow, bail, Context, Result};
use resvg::tiny_skia::{Color, FillRule, IntSize, Paint, PathBuilder, Pixmap, PixmapPaint, Stroke, Transform};
use skelfuse_core::pose_file::FramePose;
use skelfuse_core::LayoutId;
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Pose landmarks drawn: those MediaPipe marks visible (as its drawing utilities do).
const VISIBLE: f32 = 0.5;

/// Colours of the body and of each hand (the person's own sides).
pub const BODY: (u8, u8, u8) = (0x00, 0xd8, 0xff);
pub const LEFT_HAND: (u8, u8, u8) = (0xff, 0x40, 0x30);
pub const RIGHT_HAND: (u8, u8, u8) = (0x30, 0xff, 0x60);

/// Draws frames; keeps rendered labels.
#[derive(Default)]
pub struct Painter {
    labels: HashMap<String, Pixmap>,
}

fn paint(rgb: (u8, u8, u8)) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(rgb.0, rgb.1, rgb.2, 255));
    p.anti_alias = true;
    p
}

/// Draws `points` (None: not drawn) joined as `layout`'s bones.
fn skeleton(pm: &mut Pixmap, layout: LayoutId, points: &[Option<[f32; 2]>], colour: (u8, u8, u8), width: f32) {
    let l = layout.layout();
    let mut bones = PathBuilder::new();
    for (j, p) in points.iter().enumerate() {
        let (Some(parent), Some(p)) = (l.parent(j), p) else { continue };
        let Some(Some(q)) = points.get(parent) else { continue };
        bones.move_to(q[0], q[1]);
        bones.line_to(p[0], p[1]);
    }
    let stroke = Stroke { width, ..Default::default() };
    if let Some(path) = bones.finish() {
        pm.stroke_path(&path, &paint(colour), &stroke, Transform::identity(), None);
    }
    let mut dots = PathBuilder::new();
    for p in points.iter().flatten() {
        dots.push_circle(p[0], p[1], width * 1.2);
    }
    if let Some(path) = dots.finish() {
        pm.fill_path(&path, &paint((255, 255, 255)), FillRule::Winding, Transform::identity(), None);
    }
}

/// An SVG text label on a dark band, rendered.
fn render_label(text: &str, height: u32) -> Result<Pixmap> {
    let font = (height as f32 * 0.62).round();
    let width = (text.chars().count() as f32 * font * 0.6 + 2.0 * font).ceil() as u32;
    let esc = text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
    let svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\"><rect width=\"{width}\" height=\"{height}\" fill=\"black\" fill-opacity=\"0.6\"/>\
         <text x=\"{x}\" y=\"{y}\" font-family=\"sans-serif\" font-size=\"{font}\" fill=\"white\">{esc}</text></svg>",
        x = font * 0.5,
        y = height as f32 * 0.72
    );
    let opt = resvg::usvg::Options { fontdb: crate::report::fonts().0.clone(), ..Default::default() };
    let tree = resvg::usvg::Tree::from_str(&svg, &opt).map_err(|e| anyhow!("a label: {e}"))?;
    let mut pm = Pixmap::new(width, height).ok_or_else(|| anyhow!("an empty label"))?;
    resvg::render(&tree, Transform::default(), &mut pm.as_mut());
    Ok(pm)
}

impl Painter {
    /// `img` with `pose`'s skeleton ([`BODY`], [`LEFT_HAND`], [`RIGHT_HAND`]) and `label` in its top left corner.
    pub fn draw(&mut self, img: &image::RgbImage, pose: &FramePose, label: Option<&str>) -> Result<image::RgbImage> {
        self.draw_scaled(img, pose, label, 1.0)
    }

    /// [`Painter::draw`] on `img` scaled by `scale` from the frame `pose`'s pixel coordinates
    /// belong to.
    pub fn draw_scaled(&mut self, img: &image::RgbImage, pose: &FramePose, label: Option<&str>, scale: f32) -> Result<image::RgbImage> {
        let (w, h) = img.dimensions();
        let rgba: Vec<u8> = img.pixels().flat_map(|p| [p.0[0], p.0[1], p.0[2], 255]).collect();
        let mut pm = Pixmap::from_vec(rgba, IntSize::from_wh(w, h).ok_or_else(|| anyhow!("an empty frame"))?).ok_or_else(|| anyhow!("a frame of {w} x {h}"))?;
        let line = (w.max(h) as f32 / 200.0).clamp(2.0, 8.0);
        if let Some(p) = &pose.pose {
            let pts: Vec<Option<[f32; 2]>> = p.landmarks.iter().map(|l| (l[3] > VISIBLE).then_some([l[0] * scale, l[1] * scale])).collect();
            skeleton(&mut pm, LayoutId::MediaPipePose33, &pts, BODY, line);
        }
        for hand in pose.hands.iter().flatten() {
            let colour = match hand.side {
                skelfuse_core::hands_file::HandSide::Left => LEFT_HAND,
                skelfuse_core::hands_file::HandSide::Right => RIGHT_HAND,
            };
            let pts: Vec<Option<[f32; 2]>> = hand.landmarks.iter().map(|l| Some([l[0] * scale, l[1] * scale])).collect();
            skeleton(&mut pm, LayoutId::MediaPipeHand21, &pts, colour, line * 0.7);
        }
        if let Some(text) = label {
            let band = (h / 14).clamp(18, 48);
            if !self.labels.contains_key(text) {
                if self.labels.len() > 256 {
                    self.labels.clear();
                }
                self.labels.insert(text.to_string(), render_label(text, band)?);
            }
            pm.draw_pixmap(0, 0, self.labels[text].as_ref(), &PixmapPaint::default(), Transform::identity(), None);
        }
        let rgb: Vec<u8> = pm.data().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        image::RgbImage::from_raw(w, h, rgb).ok_or_else(|| anyhow!("a drawn frame"))
    }
}

/// A video written frame by frame through ffmpeg (H.264, yuv420p) to a temporary file beside
/// `path`, renamed to it by [`VideoWriter::finish`]; dropped unfinished, the temporary file is
/// removed and `path` is untouched.
pub struct VideoWriter {
    path: PathBuf,
    tmp: PathBuf,
    child: Option<std::process::Child>,
    size: (u32, u32),
}

impl VideoWriter {
    /// Starts ffmpeg for frames of `width` x `height` at `fps`.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self> {
        let name = path.file_name().ok_or_else(|| anyhow!("--overlay {}: not a file name", path.display()))?.to_string_lossy();
        let ext = path.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_else(|| "mp4".into());
        let tmp = path.with_file_name(format!(".{name}.partial.{ext}"));
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let child = std::process::Command::new("ffmpeg")
            .args([
                "-nostdin",
                "-y",
                "-loglevel",
                "error",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
                "-s",
                &format!("{width}x{height}"),
                "-r",
                &format!("{fps}"),
                "-i",
                "-",
            ])
            .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p"])
            .arg(&tmp)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .map_err(|e| anyhow!("--overlay {}: running ffmpeg to encode it: {e} (install it, e.g. Debian's ffmpeg)", path.display()))?;
        Ok(Self { path: path.to_path_buf(), tmp, child: Some(child), size: (width, height) })
    }

    /// Appends a frame (of the first frame's size).
    pub fn push(&mut self, t: usize, img: &image::RgbImage) -> Result<()> {
        if img.dimensions() != self.size {
            bail!("--overlay: frame {} is {} x {}, the first frame {} x {}", t + 1, img.width(), img.height(), self.size.0, self.size.1);
        }
        let child = self.child.as_mut().expect("running until finished");
        let stdin = child.stdin.as_mut().expect("stdin is piped");
        if stdin.write_all(img.as_raw()).is_err() {
            let err = self.stop();
            bail!("--overlay {}: ffmpeg stopped: {err}", self.path.display());
        }
        Ok(())
    }

    /// ffmpeg's last error line, after it has ended.
    fn stop(&mut self) -> String {
        let Some(mut child) = self.child.take() else { return String::new() };
        drop(child.stdin.take());
        let mut text = String::new();
        if let Some(mut e) = child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut text);
        }
        let status = child.wait();
        let _ = std::fs::remove_file(&self.tmp);
        let said = text.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("no message").to_string();
        format!("{} ({said})", status.map(|s| s.to_string()).unwrap_or_default())
    }

    /// Ends the video and moves it into place.
    pub fn finish(mut self) -> Result<()> {
        let mut child = self.child.take().expect("running until finished");
        drop(child.stdin.take());
        let mut text = String::new();
        if let Some(mut e) = child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut text);
        }
        let status = child.wait()?;
        if !status.success() {
            let _ = std::fs::remove_file(&self.tmp);
            bail!("--overlay {}: ffmpeg failed ({status}): {}", self.path.display(), text.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("no message"));
        }
        std::fs::rename(&self.tmp, &self.path).with_context(|| format!("moving the overlay video to {}", self.path.display()))
    }
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skelfuse_core::pose_file::PoseRecord;

    #[test]
    fn the_skeleton_and_the_label_are_drawn_and_invisible_landmarks_are_not() {
        let img = image::RgbImage::from_pixel(200, 160, image::Rgb([0, 0, 0]));
        let mut landmarks: Vec<[f32; 5]> = (0..33).map(|j| [20.0 + 4.0 * j as f32, 80.0 + (j % 5) as f32 * 10.0, 0.0, 0.9, 0.9]).collect();
        // Landmark 32 far right, not visible: nothing drawn there.
        landmarks[32] = [190.0, 150.0, 0.0, 0.1, 0.9];
        let f = FramePose {
            frame: "f".into(),
            width: 200,
            height: 160,
            pose: Some(PoseRecord { score: 1.0, landmarks, world: vec![[0.0; 3]; 33] }),
            hands: None,
            world_frame: None,
        };
        let out = Painter::default().draw(&img, &f, Some("screw 87%")).unwrap();
        let blue = out.pixels().filter(|p| p.0[2] > 120 && p.0[1] > 100 && p.0[0] < 100).count();
        assert!(blue > 100, "{blue} bone pixels");
        assert_eq!(out.get_pixel(190, 150).0, [0, 0, 0]);
        // The label band darkens nothing on black, but its white text lights pixels in the corner.
        let text = (0..18).flat_map(|y| (0..100).map(move |x| (x, y))).filter(|&(x, y)| out.get_pixel(x, y).0[0] > 128).count();
        assert!(text > 10 || !crate::report::fonts().1, "{text} text pixels");
    }
}
