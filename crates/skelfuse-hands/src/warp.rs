//! Model inputs cut out of images: the palm model's letterboxed square and the landmark model's
//! rotated hand crop, as MediaPipe's `ImageToTensorCalculator` makes them on the CPU with
//! OpenCV: the rectangle's corners map onto the output's corners, bilinear sampling at
//! positions rounded to 1/32 pixel (OpenCV's `INTER_LINEAR` table), the warped image rounded to
//! 8 bits, then RGB scaled to [0, 1].

use crate::roi::Rect;
use image::RgbImage;

/// What lies outside the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// Black (the palm model's letterbox).
    Zero,
    /// The nearest edge pixel (the landmark model's crop).
    Replicate,
}

/// `v / 255` for every byte `v`.
const UNIT: [f32; 256] = {
    let mut t = [0f32; 256];
    let mut v = 0;
    while v < 256 {
        t[v] = v as f32 / 255.0;
        v += 1;
    }
    t
};

/// `v.round()` (half away from zero) as an integer, for `|v|` below 2^23, without the libm
/// call `f32::round` is on x86-64's baseline: the truncation and the remainder `v - t` are
/// exact there.
#[inline]
fn round(v: f32) -> i64 {
    let t = v as i64;
    let r = v - t as f32;
    t + (r >= 0.5) as i64 - (r <= -0.5) as i64
}

/// Bilinear sample at pixel coordinates `(gx / 32, gy / 32)` (pixel centres on integers; the
/// position rounded to 1/32 pixel) of the `w` x `h` RGB pixels `px`, each channel rounded to 8
/// bits (half away from zero).
///
/// With `kx = 32 (x - floor x)` and `ky` likewise,
/// `32 top = 32 a + (b - a) kx`, `32 bottom = 32 c + (d - c) kx` and
/// `1024 value = 32 (32 top) + (32 bottom - 32 top) ky` are exact integers: the same bytes as
/// interpolating in f32 (where every one of these steps is exact too), with integer arithmetic.
#[inline]
fn sample(px: &[u8], w: i64, h: i64, gx: i64, gy: i64, border: Border) -> [u8; 3] {
    let (x0, y0) = (gx >> 5, gy >> 5);
    let (kx, ky) = ((gx & 31) as i32, (gy & 31) as i32);
    let at = |xi: i64, yi: i64| ((yi * w + xi) * 3) as usize;
    let lerp = |a: i32, b: i32, c: i32, d: i32| -> u8 {
        let top = 32 * a + (b - a) * kx;
        let bottom = 32 * c + (d - c) * kx;
        // value >= 0 and at most 255 * 1024: round half up is round half away from zero.
        ((32 * top + (bottom - top) * ky + 512) >> 10) as u8
    };
    let mut out = [0u8; 3];
    if x0 >= 0 && y0 >= 0 && x0 + 1 < w && y0 + 1 < h {
        let i = at(x0, y0);
        let j = i + (w * 3) as usize;
        let (top, bottom) = (&px[i..i + 6], &px[j..j + 6]);
        for k in 0..3 {
            out[k] = lerp(top[k] as i32, top[k + 3] as i32, bottom[k] as i32, bottom[k + 3] as i32);
        }
        return out;
    }
    // At or beyond the edge: a zero border has no index (None), a replicated one the nearest
    // pixel's.
    let idx = |xi: i64, yi: i64| -> Option<usize> {
        let inside = xi >= 0 && yi >= 0 && xi < w && yi < h;
        (inside || border == Border::Replicate).then(|| at(xi.clamp(0, w - 1), yi.clamp(0, h - 1)))
    };
    let v = |i: Option<usize>, k: usize| i.map_or(0, |i| px[i + k] as i32);
    let (ia, ib, ic, id) = (idx(x0, y0), idx(x0 + 1, y0), idx(x0, y0 + 1), idx(x0 + 1, y0 + 1));
    for k in 0..3 {
        out[k] = lerp(v(ia, k), v(ib, k), v(ic, k), v(id, k));
    }
    out
}

/// The `size` x `size` crop of `rect` as `[size, size, 3]` (NHWC without the batch) in [0, 1].
/// Output pixel `(i, j)` samples the image at the rectangle point `(j / size, i / size)`, so the
/// rectangle's corners land on the output's corners as with OpenCV's perspective warp.
pub fn crop(img: &RgbImage, rect: &Rect, size: usize, border: Border) -> Vec<f32> {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let px = img.as_raw();
    let (s, c) = rect.rotation.sin_cos();
    // Rect::to_image, `cx + c dx - s dy` and `cy + s dx + c dy`, with the terms of each
    // column (dx) and row (dy) taken once: the same f32 operations in the same order.
    let dxs = (0..size).map(|j| (j as f32 / size as f32 - 0.5) * rect.w);
    let (xs, ys): (Vec<f32>, Vec<f32>) = dxs.map(|dx| (rect.cx + c * dx, rect.cy + s * dx)).unzip();
    let mut out = vec![0f32; size * size * 3];
    let mut grid = vec![(0i64, 0i64); size];
    for (i, row) in out.chunks_exact_mut(size * 3).enumerate() {
        let dy = (i as f32 / size as f32 - 0.5) * rect.h;
        let (sdy, cdy) = (s * dy, c * dy);
        for ((g, &x), &y) in grid.iter_mut().zip(&xs).zip(&ys) {
            *g = (round((x - sdy) * 32.0), round((y + cdy) * 32.0));
        }
        for (o, &(gx, gy)) in row.chunks_exact_mut(3).zip(&grid) {
            let p = sample(px, w, h, gx, gy, border);
            for k in 0..3 {
                o[k] = UNIT[p[k] as usize];
            }
        }
    }
    out
}

/// The region of a `w` x `h` image that a letterboxed square input shows: the image centred in
/// a square of its long side.
pub fn letterbox_rect(w: usize, h: usize) -> Rect {
    let side = w.max(h) as f32;
    Rect { cx: w as f32 / 2.0, cy: h as f32 / 2.0, w: side, h: side, rotation: 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unrotated_crop_of_the_whole_image_samples_its_pixels() {
        let mut img = RgbImage::new(4, 4);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(x * 60) as u8, (y * 60) as u8, 255]);
        }
        let r = Rect { cx: 2.0, cy: 2.0, w: 4.0, h: 4.0, rotation: 0.0 };
        let c = crop(&img, &r, 4, Border::Zero);
        // Output (i, j) samples (j, i): exactly the pixels.
        assert_eq!(&c[0..3], &[0.0, 0.0, 1.0]);
        let at = |i: usize, j: usize| &c[(i * 4 + j) * 3..(i * 4 + j) * 3 + 3];
        assert!((at(1, 2)[0] - 120.0 / 255.0).abs() < 1e-6 && (at(1, 2)[1] - 60.0 / 255.0).abs() < 1e-6);
        // Halfway between pixels: the mean.
        let r2 = Rect { cx: 2.5, cy: 2.0, w: 4.0, h: 4.0, rotation: 0.0 };
        let c2 = crop(&img, &r2, 4, Border::Replicate);
        assert!((c2[0] - 30.0 / 255.0).abs() < 1e-6);
        // Outside: zero or the edge.
        let r3 = Rect { cx: 0.0, cy: 0.0, w: 4.0, h: 4.0, rotation: 0.0 };
        assert_eq!(&crop(&img, &r3, 4, Border::Zero)[0..3], &[0.0, 0.0, 0.0]);
        assert_eq!(&crop(&img, &r3, 4, Border::Replicate)[0..3], &[0.0, 0.0, 1.0]);
    }

    #[test]
    fn a_quarter_turn_crop_reads_the_image_rotated() {
        let mut img = RgbImage::new(3, 3);
        img.put_pixel(2, 1, image::Rgb([255, 0, 0]));
        // Rotated by +90 degrees, the crop's "up" is the image's +x: the red pixel right of the
        // centre appears above the crop's centre.
        let r = Rect { cx: 1.0, cy: 1.0, w: 2.0, h: 2.0, rotation: std::f32::consts::FRAC_PI_2 };
        let c = crop(&img, &r, 2, Border::Zero);
        // Output (0, 1) samples rect point (0.5, 0): 1 px "up" = image (2, 1).
        assert!((c[3] - 1.0).abs() < 1e-5, "{:?}", c);
    }

    /// The crop as first written (a pixel at a time through `Rect::to_image` and `get_pixel`):
    /// the faster one must give the same bytes.
    fn crop_reference(img: &RgbImage, rect: &Rect, size: usize, border: Border) -> Vec<f32> {
        let (w, h) = (img.width() as i64, img.height() as i64);
        let mut out = Vec::with_capacity(size * size * 3);
        for i in 0..size {
            for j in 0..size {
                let (x, y) = rect.to_image(j as f32 / size as f32, i as f32 / size as f32);
                let (x, y) = ((x * 32.0).round() / 32.0, (y * 32.0).round() / 32.0);
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = (x - x0, y - y0);
                let (x0, y0) = (x0 as i64, y0 as i64);
                let px = |xi: i64, yi: i64| -> [f32; 3] {
                    let inside = xi >= 0 && yi >= 0 && xi < w && yi < h;
                    if !inside && border == Border::Zero {
                        return [0.0; 3];
                    }
                    let p = img.get_pixel(xi.clamp(0, w - 1) as u32, yi.clamp(0, h - 1) as u32).0;
                    [p[0] as f32, p[1] as f32, p[2] as f32]
                };
                let (a, b, c, d) = (px(x0, y0), px(x0 + 1, y0), px(x0, y0 + 1), px(x0 + 1, y0 + 1));
                for k in 0..3 {
                    let top = a[k] + (b[k] - a[k]) * fx;
                    let bottom = c[k] + (d[k] - c[k]) * fx;
                    out.push((top + (bottom - top) * fy).round().clamp(0.0, 255.0) / 255.0);
                }
            }
        }
        out
    }

    #[test]
    fn crops_equal_the_pixel_by_pixel_reference() {
        let mut img = RgbImage::new(37, 23);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(x * 7 % 256) as u8, (y * 11 % 256) as u8, ((x * y) % 256) as u8]);
        }
        let rects = [
            Rect { cx: 18.0, cy: 11.0, w: 30.0, h: 30.0, rotation: 0.0 },
            Rect { cx: 5.3, cy: 20.7, w: 17.2, h: 17.2, rotation: 0.7 },
            Rect { cx: 30.1, cy: -3.0, w: 44.0, h: 40.0, rotation: -2.1 },
            Rect { cx: 18.5, cy: 11.5, w: 60.0, h: 60.0, rotation: 3.0 },
        ];
        for r in &rects {
            for border in [Border::Zero, Border::Replicate] {
                for size in [16, 31] {
                    assert_eq!(crop(&img, r, size, border), crop_reference(&img, r, size, border), "{r:?} {border:?} {size}");
                }
            }
        }
    }

    #[test]
    fn rounding_is_f32_round() {
        for v in [0.0f32, 0.5, -0.5, 1.5, -1.5, 2.4999998, -2.4999998, 0.49999997, 1e6 + 0.5, -7.25, 31.75, -1e-9] {
            assert_eq!(round(v), v.round() as i64, "{v}");
        }
        let mut v = -3000.0f32;
        while v < 3000.0 {
            assert_eq!(round(v), v.round() as i64, "{v}");
            v += 0.013;
        }
    }

    #[test]
    fn letterbox_rects_are_centred_squares() {
        assert_eq!(letterbox_rect(640, 480), Rect { cx: 320.0, cy: 240.0, w: 640.0, h: 640.0, rotation: 0.0 });
    }
}
