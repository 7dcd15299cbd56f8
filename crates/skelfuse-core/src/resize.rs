//! Bilinear resize equal to PyTorch's
//! `F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False, antialias=False)`.
//!
//! For each output index `i` along an axis of input length `n_in` and output length `n_out`:
//! `src = max((i + 0.5) * n_in / n_out - 0.5, 0)`, `i0 = min(floor(src), n_in - 1)`,
//! `i1 = min(i0 + 1, n_in - 1)`, `l = src - i0`, value `(1 - l) * x[i0] + l * x[i1]`, applied
//! along both axes. Weights and sums are computed in f64 and rounded to f32 once, so the result
//! equals PyTorch's float64 result to f32 precision; PyTorch's own float32 kernel rounds on the
//! way and differs from its float64 result by up to about 1e-3 on values in 0-255 (see the
//! reference test). There is no antialiasing when shrinking, as in PyTorch's default.

/// Per output index: the two source indices and their weights.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tap {
    i0: usize,
    i1: usize,
    w0: f64,
    w1: f64,
}

fn taps(n_in: usize, n_out: usize) -> Vec<Tap> {
    let scale = n_in as f64 / n_out as f64;
    (0..n_out)
        .map(|i| {
            let src = (scale * (i as f64 + 0.5) - 0.5).max(0.0);
            let i0 = (src.floor() as usize).min(n_in - 1);
            let l = (src - i0 as f64).clamp(0.0, 1.0);
            let i1 = if i0 < n_in - 1 { i0 + 1 } else { i0 };
            Tap { i0, i1, w0: 1.0 - l, w1: l }
        })
        .collect()
}

/// Resizes a `[channels, h_in, w_in]` row-major image to `[channels, h_out, w_out]`.
///
/// Each source row is first interpolated along the width once (`top`/`bottom` terms of every
/// output row that uses it), then output rows mix two such rows: the same f64 operations in the
/// same order as interpolating each output pixel from its four source pixels, so the result is
/// identical, with the inner loops running over contiguous rows.
///
/// # Panics
/// If a size is zero or `src.len() != channels * h_in * w_in` (internal contract).
pub fn resize_bilinear(src: &[f32], channels: usize, h_in: usize, w_in: usize, h_out: usize, w_out: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; channels * h_out * w_out];
    resize_bilinear_into(src, channels, h_in, w_in, h_out, w_out, &mut out, h_out * w_out, |v| v);
    out
}

/// [`resize_bilinear`] written into `dst`, channel `c` at `dst[c * plane_stride..]`
/// (`plane_stride >= h_out * w_out`, so an image can land inside a taller one), with `post`
/// applied to each value after its rounding to f32.
///
/// # Panics
/// As [`resize_bilinear`], and if `dst` is too short (internal contract).
#[allow(clippy::too_many_arguments)]
pub fn resize_bilinear_into(
    src: &[f32],
    channels: usize,
    h_in: usize,
    w_in: usize,
    h_out: usize,
    w_out: usize,
    dst: &mut [f32],
    plane_stride: usize,
    post: impl Fn(f32) -> f32,
) {
    assert!(h_in > 0 && w_in > 0 && h_out > 0 && w_out > 0, "resize: zero size");
    assert_eq!(src.len(), channels * h_in * w_in, "resize: input length");
    assert!(plane_stride >= h_out * w_out && dst.len() >= (channels - 1) * plane_stride + h_out * w_out, "resize: output length");
    let ty = taps(h_in, h_out);
    let tx = taps(w_in, w_out);
    // Width-interpolated source rows of one channel.
    let mut rows = vec![0.0f64; h_in * w_out];
    for c in 0..channels {
        let plane = &src[c * h_in * w_in..(c + 1) * h_in * w_in];
        for (r, dst) in rows.chunks_exact_mut(w_out).enumerate() {
            let line = &plane[r * w_in..(r + 1) * w_in];
            for (v, s) in dst.iter_mut().zip(&tx) {
                *v = s.w0 * line[s.i0] as f64 + s.w1 * line[s.i1] as f64;
            }
        }
        let out = &mut dst[c * plane_stride..c * plane_stride + h_out * w_out];
        for (row, t) in out.chunks_exact_mut(w_out).zip(&ty) {
            let top = &rows[t.i0 * w_out..(t.i0 + 1) * w_out];
            let bottom = &rows[t.i1 * w_out..(t.i1 + 1) * w_out];
            for ((v, &a), &b) in row.iter_mut().zip(top).zip(bottom) {
                *v = (t.w0 * a + t.w1 * b) as f32;
            }
            // Separately, while the row is in cache: keeps the loop above vectorizable.
            row.iter_mut().for_each(|v| *v = post(*v));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_size_is_a_copy() {
        let x: Vec<f32> = (0..12).map(|v| v as f32).collect();
        assert_eq!(resize_bilinear(&x, 1, 3, 4, 3, 4), x);
    }

    #[test]
    fn upscaling_two_pixels_by_two_is_hand_computable() {
        // 1x2 -> 1x4: src = 0.5*(i+0.5)-0.5 = -0.25(->0), 0.25, 0.75, 1.25(->i0=1)
        let out = resize_bilinear(&[0.0, 4.0], 1, 1, 2, 1, 4);
        assert_eq!(out, vec![0.0, 1.0, 3.0, 4.0]);
    }

    #[test]
    fn constant_images_stay_constant() {
        let x = vec![7.5f32; 2 * 5 * 9];
        let out = resize_bilinear(&x, 2, 5, 9, 13, 4);
        assert!(out.iter().all(|&v| (v - 7.5).abs() < 1e-5));
    }
}
