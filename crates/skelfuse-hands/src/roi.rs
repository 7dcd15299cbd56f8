//! Regions of interest and the landmark projection of MediaPipe's hand pipeline.
//!
//! A [`Rect`] is a rotated rectangle in pixels of the image it lies on. From a palm:
//! rotation from keypoint 0 (wrist) to keypoint 2 (middle knuckle) so that this direction
//! points up (target angle 90 degrees), shifted by -0.5 of its height along its own y axis,
//! squared on the long side and scaled by 2.6 (MediaPipe's `palm_detection_detection_to_roi`).
//! The landmark model sees the rectangle warped to 224 x 224; its outputs are projected back
//! by [`project_landmarks`] and [`rotate_world`].

use std::f32::consts::PI;

/// A rotated rectangle: centre and size in pixels, rotation in radians (clockwise on the
/// image, whose y axis points down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub cx: f32,
    pub cy: f32,
    pub w: f32,
    pub h: f32,
    pub rotation: f32,
}

/// Wraps an angle into [-pi, pi).
pub fn normalize_angle(a: f32) -> f32 {
    a - 2.0 * PI * ((a + PI) / (2.0 * PI)).floor()
}

impl Rect {
    /// The hand region of a palm whose box and keypoints are in pixels.
    pub fn from_palm(bbox: [f32; 4], wrist: [f32; 2], knuckle: [f32; 2]) -> Self {
        let [xmin, ymin, xmax, ymax] = bbox;
        let rotation = normalize_angle(PI / 2.0 - (-(knuckle[1] - wrist[1])).atan2(knuckle[0] - wrist[0]));
        let r = Rect { cx: (xmin + xmax) / 2.0, cy: (ymin + ymax) / 2.0, w: xmax - xmin, h: ymax - ymin, rotation };
        r.transformed(0.0, -0.5, 2.6, 2.6, true)
    }

    /// MediaPipe's `RectTransformationCalculator` in pixels: shift by fractions of the size
    /// along the rectangle's own axes, optionally square on the long side, then scale.
    pub fn transformed(&self, shift_x: f32, shift_y: f32, scale_x: f32, scale_y: f32, square_long: bool) -> Self {
        let (s, c) = self.rotation.sin_cos();
        let dx = self.w * shift_x * c - self.h * shift_y * s;
        let dy = self.w * shift_x * s + self.h * shift_y * c;
        let (mut w, mut h) = (self.w, self.h);
        if square_long {
            let long = w.max(h);
            w = long;
            h = long;
        }
        Rect { cx: self.cx + dx, cy: self.cy + dy, w: w * scale_x, h: h * scale_y, rotation: self.rotation }
    }

    /// Image position of the point at `(u, v)` in [0, 1] of the rectangle (0, 0 its top left
    /// corner before rotation).
    pub fn to_image(&self, u: f32, v: f32) -> (f32, f32) {
        let (s, c) = self.rotation.sin_cos();
        let (x, y) = ((u - 0.5) * self.w, (v - 0.5) * self.h);
        (self.cx + c * x - s * y, self.cy + s * x + c * y)
    }
}

/// Projects the landmark model's 21 x (x, y, z) outputs, in pixels of its `input` x `input`
/// crop of `rect`, onto the image: x, y in pixels; z as MediaPipe scales it (z / input / 0.4,
/// then times the rectangle's width in pixels, so z is in pixels of the image too).
pub fn project_landmarks(raw: &[f32], rect: &Rect, input: f32) -> Vec<[f32; 3]> {
    raw.chunks_exact(3)
        .map(|p| {
            let (x, y) = rect.to_image(p[0] / input, p[1] / input);
            [x, y, p[2] / input / 0.4 * rect.w]
        })
        .collect()
}

/// World landmarks (metres, origin near the hand's centre) rotated by the rectangle's rotation
/// about the z axis, as MediaPipe's `WorldLandmarkProjectionCalculator`.
pub fn rotate_world(raw: &[f32], rect: &Rect) -> Vec<[f32; 3]> {
    let (s, c) = rect.rotation.sin_cos();
    raw.chunks_exact(3).map(|p| [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-4
    }

    #[test]
    fn an_upright_palm_keeps_no_rotation_and_grows_upwards() {
        // Wrist below the knuckle: the hand points up, rotation 0.
        let r = Rect::from_palm([100.0, 100.0, 140.0, 160.0], [120.0, 160.0], [120.0, 100.0]);
        assert!(close(r.rotation, 0.0), "{}", r.rotation);
        // Shift by -0.5 x height 60 upwards, square on 60, scale 2.6.
        assert!(close(r.cx, 120.0) && close(r.cy, 130.0 - 30.0));
        assert!(close(r.w, 156.0) && close(r.h, 156.0));
    }

    #[test]
    fn a_palm_pointing_right_is_rotated_a_quarter_turn() {
        // Wrist left of the knuckle: the hand points right (+x); rotating the rectangle by
        // +90 degrees (clockwise on the image) makes its "up" point right.
        let r = Rect::from_palm([100.0, 100.0, 160.0, 140.0], [100.0, 120.0], [160.0, 120.0]);
        assert!(close(r.rotation, PI / 2.0), "{}", r.rotation);
        // The -0.5 height shift moves the centre along the hand's direction: +x.
        assert!(close(r.cx, 130.0 + 20.0) && close(r.cy, 120.0), "{:?}", r);
        // The rectangle's top centre lies in the pointing direction.
        let (x, y) = r.to_image(0.5, 0.0);
        assert!(x > r.cx && close(y, r.cy));
    }

    #[test]
    fn angles_wrap_into_minus_pi_to_pi() {
        assert!(close(normalize_angle(3.0 * PI / 2.0), -PI / 2.0));
        assert!(close(normalize_angle(-3.0 * PI / 2.0), PI / 2.0));
        assert!(close(normalize_angle(0.3), 0.3));
    }

    #[test]
    fn landmarks_project_through_the_rotated_crop() {
        let r = Rect { cx: 100.0, cy: 50.0, w: 80.0, h: 80.0, rotation: PI / 2.0 };
        // Crop centre -> rect centre; crop top centre (112, 0) -> 40 px to the right of it.
        let p = project_landmarks(&[112.0, 112.0, 22.4, 112.0, 0.0, 0.0], &r, 224.0);
        assert!(close(p[0][0], 100.0) && close(p[0][1], 50.0));
        assert!(close(p[0][2], 22.4 / 224.0 / 0.4 * 80.0));
        assert!(close(p[1][0], 140.0) && close(p[1][1], 50.0), "{:?}", p[1]);
        let w = rotate_world(&[0.01, 0.0, 0.02], &r);
        assert!(close(w[0][0], 0.0) && close(w[0][1], 0.01) && close(w[0][2], 0.02));
    }
}
