//! MediaPipe's SSD detector post-processing, for the palm detector (settings of its
//! `palm_detection_cpu` graph, 192 x 192 models full and lite) and the pose detector
//! (`pose_detection_cpu`, 224 x 224): SSD anchors, box and keypoint decoding, score sigmoid and
//! threshold, weighted non-maximum suppression, letterbox removal.

/// One SSD anchor: centre and size, in [0, 1] of the model input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    pub x: f32,
    pub y: f32,
    pub w: f32,
    pub h: f32,
}

/// The anchor options of MediaPipe's `SsdAnchorsCalculator` that the palm models use.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorOptions {
    pub input_w: usize,
    pub input_h: usize,
    pub strides: Vec<usize>,
    pub offset: f32,
    /// Anchors per feature-map cell contributed by each layer.
    pub per_layer: usize,
}

impl AnchorOptions {
    /// 192 x 192, strides 8, 16, 16, 16, offset 0.5, fixed size, two anchors per layer and cell
    /// (aspect ratio 1 and the interpolated scale): 24 x 24 x 2 + 12 x 12 x 6 = 2016 anchors.
    pub fn palm() -> Self {
        Self { input_w: 192, input_h: 192, strides: vec![8, 16, 16, 16], offset: 0.5, per_layer: 2 }
    }

    /// 224 x 224, strides 8, 16, 32, 32, 32, otherwise as [`Self::palm`]:
    /// 28 x 28 x 2 + 14 x 14 x 2 + 7 x 7 x 6 = 2254 anchors.
    pub fn pose() -> Self {
        Self { input_w: 224, input_h: 224, strides: vec![8, 16, 32, 32, 32], offset: 0.5, per_layer: 2 }
    }
}

/// Anchors in MediaPipe's order: layers with the same stride are merged; within a merged layer,
/// row-major cells, each with all of its anchors. With a fixed anchor size every anchor is 1 x 1.
pub fn anchors(o: &AnchorOptions) -> Vec<Anchor> {
    let mut out = Vec::new();
    let mut layer = 0;
    while layer < o.strides.len() {
        let stride = o.strides[layer];
        let mut last = layer;
        while last < o.strides.len() && o.strides[last] == stride {
            last += 1;
        }
        let per_cell = (last - layer) * o.per_layer;
        let (fh, fw) = (o.input_h.div_ceil(stride), o.input_w.div_ceil(stride));
        for y in 0..fh {
            for x in 0..fw {
                for _ in 0..per_cell {
                    out.push(Anchor { x: (x as f32 + o.offset) / fw as f32, y: (y as f32 + o.offset) / fh as f32, w: 1.0, h: 1.0 });
                }
            }
        }
        layer = last;
    }
    out
}

/// A decoded detection: box and `K` keypoints in [0, 1] of the image it was decoded for (the
/// letterboxed model input, or after [`Letterbox::remove`] the original image), and its score.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection<const K: usize> {
    pub xmin: f32,
    pub ymin: f32,
    pub xmax: f32,
    pub ymax: f32,
    pub keypoints: [[f32; 2]; K],
    pub score: f32,
}

/// A palm: keypoint 0 is the wrist, 2 the middle finger's knuckle.
pub type Palm = Detection<7>;

/// A pose: keypoint 0 is the middle of the hips, 1 the point whose distance from it is half the
/// body's region and whose direction its rotation (2 and 3 the same for the upper body).
pub type PoseDetection = Detection<4>;

impl<const K: usize> Detection<K> {
    pub fn area(&self) -> f32 {
        (self.xmax - self.xmin).max(0.0) * (self.ymax - self.ymin).max(0.0)
    }

    pub fn iou(&self, o: &Self) -> f32 {
        let w = (self.xmax.min(o.xmax) - self.xmin.max(o.xmin)).max(0.0);
        let h = (self.ymax.min(o.ymax) - self.ymin.max(o.ymin)).max(0.0);
        let inter = w * h;
        let union = self.area() + o.area() - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }
}

pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Decodes the model's `[N, 4 + 2 K]` regressors and `[N]` score logits against `anchors`
/// (input size `scale` pixels): centre offsets and sizes divided by the input size, relative to
/// the anchor; logits clipped to +-100, sigmoid, kept at or above `min_score`.
pub fn decode<const K: usize>(raw: &[f32], logits: &[f32], anchors: &[Anchor], scale: f32, min_score: f32) -> Vec<Detection<K>> {
    let n = 4 + 2 * K;
    assert_eq!(raw.len(), anchors.len() * n, "detector regressors");
    assert_eq!(logits.len(), anchors.len(), "detector scores");
    let mut out = Vec::new();
    for (i, a) in anchors.iter().enumerate() {
        let score = sigmoid(logits[i].clamp(-100.0, 100.0));
        if score < min_score {
            continue;
        }
        let r = &raw[i * n..(i + 1) * n];
        let xc = r[0] / scale * a.w + a.x;
        let yc = r[1] / scale * a.h + a.y;
        let w = r[2] / scale * a.w;
        let h = r[3] / scale * a.h;
        let mut keypoints = [[0.0; 2]; K];
        for (k, kp) in keypoints.iter_mut().enumerate() {
            *kp = [r[4 + 2 * k] / scale * a.w + a.x, r[5 + 2 * k] / scale * a.h + a.y];
        }
        out.push(Detection { xmin: xc - w / 2.0, ymin: yc - h / 2.0, xmax: xc + w / 2.0, ymax: yc + h / 2.0, keypoints, score });
    }
    out
}

/// MediaPipe's weighted non-maximum suppression: take the best remaining detection, gather every
/// remaining one overlapping it by more than `iou` (itself included), and output the
/// score-weighted mean of their boxes and keypoints with the best one's score.
pub fn weighted_nms<const K: usize>(mut palms: Vec<Detection<K>>, iou: f32) -> Vec<Detection<K>> {
    palms.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out = Vec::new();
    while !palms.is_empty() {
        let best = palms[0].clone();
        let (group, rest): (Vec<Detection<K>>, Vec<Detection<K>>) = palms.into_iter().partition(|p| *p == best || p.iou(&best) > iou);
        palms = rest;
        let total: f32 = group.iter().map(|p| p.score).sum();
        let mut m = Detection { xmin: 0.0, ymin: 0.0, xmax: 0.0, ymax: 0.0, keypoints: [[0.0; 2]; K], score: best.score };
        for p in &group {
            let w = p.score / total;
            m.xmin += w * p.xmin;
            m.ymin += w * p.ymin;
            m.xmax += w * p.xmax;
            m.ymax += w * p.ymax;
            for k in 0..K {
                m.keypoints[k][0] += w * p.keypoints[k][0];
                m.keypoints[k][1] += w * p.keypoints[k][1];
            }
        }
        out.push(m);
    }
    out
}

/// The square letterbox that fits a `w` x `h` image into the square model input (scaled by
/// the long side, centred, zero padding), as MediaPipe's `ImageToTensorCalculator` with
/// `keep_aspect_ratio` pads the region of interest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Padding on each side, as a fraction of the padded square.
    pub pad_x: f32,
    pub pad_y: f32,
}

impl Letterbox {
    pub fn new(w: usize, h: usize) -> Self {
        let side = w.max(h) as f32;
        Self { pad_x: (side - w as f32) / side / 2.0, pad_y: (side - h as f32) / side / 2.0 }
    }

    /// A point in [0, 1] of the letterboxed input to [0, 1] of the image.
    pub fn remove(&self, x: f32, y: f32) -> (f32, f32) {
        ((x - self.pad_x) / (1.0 - 2.0 * self.pad_x), (y - self.pad_y) / (1.0 - 2.0 * self.pad_y))
    }

    pub fn remove_palm<const K: usize>(&self, p: &Detection<K>) -> Detection<K> {
        let (xmin, ymin) = self.remove(p.xmin, p.ymin);
        let (xmax, ymax) = self.remove(p.xmax, p.ymax);
        let mut keypoints = p.keypoints;
        for kp in keypoints.iter_mut() {
            let (x, y) = self.remove(kp[0], kp[1]);
            *kp = [x, y];
        }
        Detection { xmin, ymin, xmax, ymax, keypoints, score: p.score }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palm_anchors_are_mediapipes_2016() {
        let a = anchors(&AnchorOptions::palm());
        assert_eq!(a.len(), 2016);
        // First layer: 24 x 24 cells, 2 anchors each, centres at (x + 0.5) / 24.
        assert_eq!(a[0], Anchor { x: 0.5 / 24.0, y: 0.5 / 24.0, w: 1.0, h: 1.0 });
        assert_eq!(a[1], a[0]);
        assert_eq!(a[2].x, 1.5 / 24.0);
        assert_eq!(a[1151].x, 23.5 / 24.0);
        assert_eq!(a[1151].y, 23.5 / 24.0);
        // Then 12 x 12 cells with 6 anchors each.
        assert_eq!(a[1152], Anchor { x: 0.5 / 12.0, y: 0.5 / 12.0, w: 1.0, h: 1.0 });
        assert_eq!(a[1157], a[1152]);
        assert_eq!(a[1158].x, 1.5 / 12.0);
        assert_eq!(a[2015].x, 11.5 / 12.0);
    }

    #[test]
    fn pose_anchors_are_mediapipes_2254() {
        let a = anchors(&AnchorOptions::pose());
        assert_eq!(a.len(), 2254);
        assert_eq!(a[0], Anchor { x: 0.5 / 28.0, y: 0.5 / 28.0, w: 1.0, h: 1.0 });
        assert_eq!(a[1568], Anchor { x: 0.5 / 14.0, y: 0.5 / 14.0, w: 1.0, h: 1.0 });
        assert_eq!(a[1960], Anchor { x: 0.5 / 7.0, y: 0.5 / 7.0, w: 1.0, h: 1.0 });
        assert_eq!(a[1965], a[1960]);
        assert_eq!(a[2253].x, 6.5 / 7.0);
    }

    #[test]
    fn decoding_offsets_from_the_anchor_in_input_pixels() {
        let anchors = vec![Anchor { x: 0.25, y: 0.5, w: 1.0, h: 1.0 }, Anchor { x: 0.75, y: 0.5, w: 1.0, h: 1.0 }];
        let mut raw = vec![0.0; 36];
        // Anchor 0: centre +19.2 px (0.1), size 38.4 x 19.2 px, wrist keypoint -9.6 px in x.
        raw[0] = 19.2;
        raw[2] = 38.4;
        raw[3] = 19.2;
        raw[4] = -9.6;
        let logits = [0.0, -5.0];
        let p = decode::<7>(&raw, &logits, &anchors, 192.0, 0.5);
        assert_eq!(p.len(), 1, "sigmoid(0) = 0.5 is kept, sigmoid(-5) is not");
        let p = &p[0];
        assert!((p.xmin - (0.35 - 0.1)).abs() < 1e-6 && (p.xmax - (0.35 + 0.1)).abs() < 1e-6);
        assert!((p.ymin - 0.45).abs() < 1e-6 && (p.ymax - 0.55).abs() < 1e-6);
        assert!((p.keypoints[0][0] - 0.2).abs() < 1e-6 && (p.keypoints[0][1] - 0.5).abs() < 1e-6);
        assert_eq!(p.keypoints[1], [0.25, 0.5]);
        assert_eq!(p.score, 0.5);
        // Logits are clipped: no NaN or infinity from huge values.
        let p = decode::<7>(&raw, &[1e30, -1e30], &anchors, 192.0, 0.0);
        assert!(p.iter().all(|p| p.score.is_finite()));
    }

    fn palm(x: f32, score: f32) -> Palm {
        Palm { xmin: x, ymin: 0.0, xmax: x + 1.0, ymax: 1.0, keypoints: [[x, 0.0]; 7], score }
    }

    #[test]
    fn weighted_nms_averages_overlapping_palms_by_score() {
        // Two overlapping (IoU 0.6 / 1.4 = 0.43 > 0.3) and one apart.
        let out = weighted_nms(vec![palm(0.0, 0.6), palm(0.4, 0.9), palm(5.0, 0.7)], 0.3);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].score, 0.9);
        let want = (0.9 * 0.4 + 0.6 * 0.0) / 1.5;
        assert!((out[0].xmin - want).abs() < 1e-6, "{}", out[0].xmin);
        assert!((out[0].keypoints[3][0] - want).abs() < 1e-6);
        assert_eq!(out[1], palm(5.0, 0.7));
        // Below the threshold nothing merges: IoU 0.25 / 1.75.
        assert_eq!(weighted_nms(vec![palm(0.0, 0.6), palm(0.75, 0.9)], 0.3).len(), 2);
        assert!(weighted_nms::<7>(Vec::new(), 0.3).is_empty());
    }

    #[test]
    fn letterbox_removal_undoes_the_padding() {
        // 640 x 480 in a 640 square: 80 px bands above and below.
        let lb = Letterbox::new(640, 480);
        assert_eq!(lb.pad_x, 0.0);
        assert!((lb.pad_y - 80.0 / 640.0).abs() < 1e-7);
        let (x, y) = lb.remove(0.5, 80.0 / 640.0);
        assert!((x - 0.5).abs() < 1e-6 && y.abs() < 1e-6);
        let (_, y) = lb.remove(0.5, 560.0 / 640.0);
        assert!((y - 1.0).abs() < 1e-6);
    }
}
