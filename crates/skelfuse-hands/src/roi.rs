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

/// The landmarks MediaPipe's `HandLandmarkLandmarksToRoi` keeps for the next frame's region
/// (wrist, the thumb's first joints, the knuckles and middle joints of the other fingers: the
/// ones that move least from frame to frame).
const STABLE: [usize; 12] = [0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18];

impl Rect {
    /// The next frame's hand region from a hand's 21 landmarks (pixels), as MediaPipe's video
    /// mode computes it: rotation from the wrist towards the mean of the index, middle and ring
    /// knuckles (the middle one weighted half), the box of the stable landmarks in that rotated
    /// frame, moved by -0.1 of its height along the hand, squared on the long side and scaled by 2.
    pub fn from_landmarks(landmarks: &[[f32; 3]]) -> Self {
        let p: Vec<[f32; 2]> = STABLE.iter().map(|&k| [landmarks[k][0], landmarks[k][1]]).collect();
        let (wrist, index, middle, ring) = (p[0], p[4], p[6], p[8]);
        let x1 = ((index[0] + ring[0]) / 2.0 + middle[0]) / 2.0;
        let y1 = ((index[1] + ring[1]) / 2.0 + middle[1]) / 2.0;
        let rotation = normalize_angle(PI / 2.0 - (-(y1 - wrist[1])).atan2(x1 - wrist[0]));
        let reverse = normalize_angle(-rotation);
        let (lo, hi) = p.iter().fold(([f32::MAX; 2], [f32::MIN; 2]), |(lo, hi), q| ([lo[0].min(q[0]), lo[1].min(q[1])], [hi[0].max(q[0]), hi[1].max(q[1])]));
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let (rs, rc) = reverse.sin_cos();
        let (plo, phi) = p.iter().fold(([f32::MAX; 2], [f32::MIN; 2]), |(lo, hi), q| {
            let (x, y) = (q[0] - centre[0], q[1] - centre[1]);
            let (u, v) = (x * rc - y * rs, x * rs + y * rc);
            ([lo[0].min(u), lo[1].min(v)], [hi[0].max(u), hi[1].max(v)])
        });
        let (pcx, pcy) = ((plo[0] + phi[0]) / 2.0, (plo[1] + phi[1]) / 2.0);
        let (s, c) = rotation.sin_cos();
        let r = Rect { cx: pcx * c - pcy * s + centre[0], cy: pcx * s + pcy * c + centre[1], w: phi[0] - plo[0], h: phi[1] - plo[1], rotation };
        r.transformed(0.0, -0.1, 2.0, 2.0, true)
    }

    /// Intersection over union of the two rectangles' unrotated boxes (centre and size, as
    /// MediaPipe's `AssociationNormRectCalculator` compares regions).
    pub fn iou(&self, o: &Rect) -> f32 {
        let ix = ((self.cx + self.w / 2.0).min(o.cx + o.w / 2.0) - (self.cx - self.w / 2.0).max(o.cx - o.w / 2.0)).max(0.0);
        let iy = ((self.cy + self.h / 2.0).min(o.cy + o.h / 2.0) - (self.cy - self.h / 2.0).max(o.cy - o.h / 2.0)).max(0.0);
        let inter = ix * iy;
        let union = self.w * self.h + o.w * o.h - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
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
    fn an_upright_hand_gives_an_upright_region_above_its_knuckles() {
        // Wrist at the bottom, every other stable landmark on a 40 px wide, 60 px tall box
        // above it: no rotation; the box (40 x 60 from y 100 to 160) moved up by 6, squared to
        // 60 and doubled.
        let mut lm = vec![[0.0f32; 3]; 21];
        lm[0] = [120.0, 160.0, 0.0];
        for (n, &k) in STABLE.iter().enumerate().skip(1) {
            lm[k] = [100.0 + 40.0 * (n % 2) as f32, 100.0 + 5.0 * n as f32, 0.0];
        }
        lm[5] = [100.0, 100.0, 0.0];
        lm[13] = [140.0, 100.0, 0.0];
        lm[9] = [120.0, 100.0, 0.0];
        let r = Rect::from_landmarks(&lm);
        assert!(close(r.rotation, 0.0), "{}", r.rotation);
        assert!(close(r.cx, 120.0) && close(r.cy, 130.0 - 6.0), "{r:?}");
        assert!(close(r.w, 120.0) && close(r.h, 120.0), "{r:?}");
    }

    #[test]
    fn overlap_is_measured_on_the_unrotated_boxes() {
        let a = Rect { cx: 0.0, cy: 0.0, w: 2.0, h: 2.0, rotation: 0.7 };
        assert!(close(a.iou(&a), 1.0));
        let b = Rect { cx: 1.0, cy: 0.0, w: 2.0, h: 2.0, rotation: 0.0 };
        assert!(close(a.iou(&b), 2.0 / 6.0));
        assert_eq!(a.iou(&Rect { cx: 5.0, ..b }), 0.0);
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
