//! Reading frames as MediaPipe's Python users read them: JPEG through libjpeg-turbo's decoder
//! (the one OpenCV's `imread` uses; here its mozjpeg fork, with the same integer IDCT, fancy
//! upsampling and colour conversion, so the pixels are the same), everything else (PNG, ...)
//! through the `image` crate; videos through ffmpeg, streamed ([`VideoFrames`]).

use crate::{HandsError, Result};
use image::RgbImage;
use std::path::Path;

/// Whether `bytes` start like a JPEG file (SOI marker).
pub fn is_jpeg(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0xFF, 0xD8, 0xFF])
}

/// The RGB pixels of the image file at `path`; errors name the file and say why.
pub fn read_rgb(path: &Path) -> Result<RgbImage> {
    let bytes = std::fs::read(path).map_err(|e| HandsError::Image { path: path.to_path_buf(), msg: e.to_string() })?;
    decode_rgb(&bytes).map_err(|msg| HandsError::Image { path: path.to_path_buf(), msg })
}

/// [`read_rgb`] of bytes in memory.
pub fn decode_rgb(bytes: &[u8]) -> std::result::Result<RgbImage, String> {
    if is_jpeg(bytes) {
        return decode_jpeg(bytes);
    }
    let img = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| e.to_string())?
        .decode()
        .map_err(|e| format!("cannot decode: {e}"))?;
    Ok(img.to_rgb8())
}

fn decode_jpeg(bytes: &[u8]) -> std::result::Result<RgbImage, String> {
    // libjpeg reports a corrupt stream by unwinding out of its error handler; the wrapper turns
    // that into an error, and catch_unwind keeps any other panic of the C side here.
    let run = || -> std::io::Result<(usize, usize, Vec<u8>)> {
        let mut started = mozjpeg::Decompress::new_mem(bytes)?.rgb()?;
        let (w, h) = (started.width(), started.height());
        let rows: Vec<[u8; 3]> = started.read_scanlines()?;
        started.finish()?;
        Ok((w, h, rows.into_iter().flatten().collect()))
    };
    let (w, h, pixels) =
        std::panic::catch_unwind(run).map_err(|_| "cannot decode: corrupt JPEG data".to_string())?.map_err(|e| format!("cannot decode JPEG: {e}"))?;
    RgbImage::from_raw(w as u32, h as u32, pixels).ok_or_else(|| "cannot decode JPEG: short pixel data".into())
}

/// The frames of a video file, decoded by ffmpeg (which must be installed) and streamed through
/// a pipe one at a time, so that no frame is stored: ffmpeg's decoder, every decoded frame in
/// order (none dropped or repeated, as OpenCV's `VideoCapture` gives them), converted to 8-bit
/// RGB by ffmpeg's default converter. Each item is the next frame, or why it cannot be had (a
/// stream cut short, or ffmpeg ending with an error, with its own message); after an error the
/// iterator ends. Dropping it stops ffmpeg.
pub struct VideoFrames {
    path: std::path::PathBuf,
    child: std::process::Child,
    out: std::io::BufReader<std::process::ChildStdout>,
    /// ffmpeg's error output, read beside the frames (a full pipe would stall it).
    errors: Option<std::thread::JoinHandle<String>>,
    done: bool,
    read: std::time::Duration,
}

impl VideoFrames {
    /// Starts decoding the video at `path`.
    pub fn open(path: &Path) -> Result<Self> {
        if !path.is_file() {
            return Err(HandsError::Image { path: path.to_path_buf(), msg: "no such video file".into() });
        }
        Self::input(path, &[], path.as_os_str())
    }

    /// Starts decoding ffmpeg's input `input` with the input options `options` before it (e.g.
    /// `-re` to read a file at its own frame rate, `-f v4l2` for a camera device); `label`
    /// names it in errors.
    pub fn input(label: &Path, options: &[&str], input: &std::ffi::OsStr) -> Result<Self> {
        let path = label;
        let image_err = |msg: String| HandsError::Image { path: path.to_path_buf(), msg };
        let mut child = std::process::Command::new("ffmpeg")
            .args(["-nostdin", "-loglevel", "error"])
            .args(options)
            .arg("-i")
            .arg(input)
            .args(["-map", "0:v:0", "-fps_mode", "passthrough", "-pix_fmt", "rgb24", "-c:v", "ppm", "-f", "image2pipe", "-"])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .map_err(|e| image_err(format!("running ffmpeg to decode it: {e} (install it, e.g. Debian's ffmpeg, or pass a folder of frames)")))?;
        let out = std::io::BufReader::with_capacity(1 << 20, child.stdout.take().expect("stdout is piped"));
        let mut err = child.stderr.take().expect("stderr is piped");
        let errors = std::thread::spawn(move || {
            let mut text = String::new();
            let _ = std::io::Read::read_to_string(&mut err, &mut text);
            text
        });
        Ok(Self { path: path.to_path_buf(), child, out, errors: Some(errors), done: false, read: Default::default() })
    }

    /// How long the last frame took to read from ffmpeg once its first byte had come (ffmpeg
    /// decodes in its own process, beside; waiting for a frame, as a live input makes one wait,
    /// is not counted).
    pub fn last_read(&self) -> std::time::Duration {
        self.read
    }

    /// The video's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frame `t`'s name (0-based `t`): `frame_NNNNNN.png`, its 1-based number as ffmpeg numbers
    /// the images it extracts (`ffmpeg -i VIDEO frame_%06d.png`).
    pub fn frame_name(t: usize) -> String {
        format!("frame_{:06}.png", t + 1)
    }

    /// ffmpeg's exit, once its output has ended: an error with its message unless it succeeded.
    fn finish(&mut self) -> std::result::Result<(), String> {
        let status = self.child.wait().map_err(|e| format!("waiting for ffmpeg: {e}"))?;
        let errors = self.errors.take().map(|h| h.join().unwrap_or_default()).unwrap_or_default();
        if status.success() {
            return Ok(());
        }
        let said = errors.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("no message");
        Err(format!("ffmpeg could not decode it ({status}): {said}"))
    }

    fn stop(&mut self) {
        if !self.done {
            self.done = true;
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

impl Iterator for VideoFrames {
    type Item = std::result::Result<RgbImage, String>;

    fn next(&mut self) -> Option<Self::Item> {
        use std::io::BufRead;
        if self.done {
            return None;
        }
        let ended = match self.out.fill_buf() {
            Ok(b) => b.is_empty(),
            Err(e) => {
                self.stop();
                return Some(Err(format!("reading ffmpeg's output: {e}")));
            }
        };
        if ended {
            self.done = true;
            return self.finish().err().map(Err);
        }
        let t0 = std::time::Instant::now();
        let frame = image::codecs::pnm::PnmDecoder::new(&mut self.out).and_then(image::DynamicImage::from_decoder);
        self.read = t0.elapsed();
        match frame {
            Ok(img) => Some(Ok(img.into_rgb8())),
            Err(e) => {
                // A frame cut short: ffmpeg's own message says why where it failed.
                self.stop();
                let said = self.errors.take().map(|h| h.join().unwrap_or_default()).unwrap_or_default();
                let said = said.lines().rfind(|l| !l.trim().is_empty()).map(|l| format!(" (ffmpeg: {l})")).unwrap_or_default();
                Some(Err(format!("a decoded frame cut short: {e}{said}")))
            }
        }
    }
}

/// A video's frame rate as ffprobe reports it (its average, else its base rate); None where
/// ffprobe is missing or gives none.
pub fn frame_rate(path: &Path) -> Option<f64> {
    let out = std::process::Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries", "stream=avg_frame_rate,r_frame_rate", "-of", "default=noprint_wrappers=1:nokey=1"])
        .arg(path)
        .stdin(std::process::Stdio::null())
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines().find_map(|l| {
        let (n, d) = l.trim().split_once('/').unwrap_or((l.trim(), "1"));
        let (n, d) = (n.parse::<f64>().ok()?, d.parse::<f64>().ok()?);
        (n > 0.0 && d > 0.0).then_some(n / d)
    })
}

impl Drop for VideoFrames {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jpeg_round_trip_keeps_its_size_and_a_corrupt_one_is_an_error() {
        let mut img = RgbImage::new(33, 17);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(x * 7) as u8, (y * 13) as u8, 128]);
        }
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95).encode_image(&img).unwrap();
        let back = decode_rgb(&jpeg).unwrap();
        assert_eq!(back.dimensions(), (33, 17));
        let close = back.pixels().zip(img.pixels()).all(|(a, b)| (0..3).all(|k| (a[k] as i32 - b[k] as i32).abs() <= 12));
        assert!(close, "a quality-95 JPEG decodes near its source");
        let err = decode_rgb(&jpeg[..jpeg.len() / 3].iter().chain(&[0u8; 64]).copied().collect::<Vec<u8>>());
        // A truncated stream either fails or (libjpeg pads missing data) decodes to the size.
        if let Ok(i) = &err {
            assert_eq!(i.dimensions(), (33, 17));
        }
        assert!(decode_rgb(&[0xFF, 0xD8, 0xFF, 0x00, 0x01]).is_err());
    }
}
