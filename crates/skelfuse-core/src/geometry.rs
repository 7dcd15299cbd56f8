//! Geometry shared by synthesis, import and hand estimation: pinhole projection of 3D joints
//! into an image, and moving a hand-centred 3D hand into the body's metric camera frame.

use crate::error::{CoreError, Result};
use crate::layout::{LayoutKind, Side};
use crate::sequence::{CoordSpace, LengthUnit, Sequence};
use serde::{Deserialize, Serialize};

/// Pinhole camera intrinsics of an image `width` x `height` pixels (no lens distortion).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
}

impl Intrinsics {
    /// Typical Azure Kinect colour camera intrinsics at 1920x1080.
    pub fn azure_kinect_color_1080p() -> Self {
        Self { fx: 913.0, fy: 913.0, cx: 960.0, cy: 550.0, width: 1920, height: 1080 }
    }
}

/// A rigid transform from the 3D frame of the skeleton into the camera frame of the image:
/// `p_cam = rotation * p + translation`, with `translation` in the skeleton's unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extrinsics {
    /// Row-major 3x3 rotation.
    pub rotation: [[f32; 3]; 3],
    pub translation: [f32; 3],
}

impl Extrinsics {
    pub fn identity() -> Self {
        Self { rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], translation: [0.0; 3] }
    }

    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let r = &self.rotation;
        let mut out = self.translation;
        for (i, o) in out.iter_mut().enumerate() {
            *o += r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2];
        }
        out
    }
}

/// Projects one camera-frame point to pixels; `None` behind or on the camera plane.
pub fn project_point(p: [f32; 3], k: &Intrinsics) -> Option<[f32; 2]> {
    if p[2] <= 0.0 || !p.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some([k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy])
}

/// Projects a 3D camera-frame sequence into image pixels. Joints that are missing, or that lie
/// behind the camera, are missing in the result; confidences are kept otherwise.
pub fn project(seq: &Sequence, k: &Intrinsics, extrinsics: Option<&Extrinsics>) -> Result<Sequence> {
    if !matches!(seq.space, CoordSpace::Camera { .. }) {
        return Err(CoreError::Incompatible(format!("projection needs camera-frame 3D joints, got {:?}", seq.space)));
    }
    let (t_n, j_n) = (seq.frames(), seq.joints());
    let mut coords = Vec::with_capacity(t_n * j_n * 2);
    let mut conf = Vec::with_capacity(t_n * j_n);
    for t in 0..t_n {
        for j in 0..j_n {
            let xyz = seq.joint(t, j);
            let mut p = [xyz[0], xyz[1], xyz[2]];
            if let Some(e) = extrinsics {
                p = e.apply(p);
            }
            match project_point(p, k).filter(|_| seq.is_present(t, j)) {
                Some(uv) => {
                    coords.extend(uv);
                    conf.push(seq.conf()[t * j_n + j]);
                }
                None => {
                    coords.extend([0.0, 0.0]);
                    conf.push(0.0);
                }
            }
        }
    }
    Sequence::new(seq.layout, CoordSpace::ImagePixels { width: k.width, height: k.height }, t_n, coords, conf)
}

/// Moves a hand-centred 3D hand into the body's metric camera frame: per frame, the hand is
/// converted to the body's unit and translated so that its wrist joint lies on the body's wrist
/// joint of `side`. Orientation is kept (hand-centred landmarks use camera-aligned axes).
///
/// A hand frame becomes missing where the hand's wrist or the body's wrist is missing.
pub fn hand_into_body_frame(hand: &Sequence, body: &Sequence, side: Side) -> Result<Sequence> {
    let CoordSpace::HandCentred { unit: hand_unit } = hand.space else {
        return Err(CoreError::Incompatible(format!("hand must be hand-centred 3D, got {:?}", hand.space)));
    };
    let CoordSpace::Camera { unit: body_unit } = body.space else {
        return Err(CoreError::Incompatible(format!("body must be camera-frame 3D, got {:?}", body.space)));
    };
    let hl = hand.layout.layout();
    let bl = body.layout.layout();
    let (Some(hw), LayoutKind::Hand) = (hl.hand_wrist, hl.kind) else {
        return Err(CoreError::Incompatible(format!("{} is not a hand layout", hand.layout)));
    };
    let bw = bl.wrist(side).ok_or_else(|| CoreError::Incompatible(format!("{} is not a body layout", body.layout)))?;
    if hand.frames() != body.frames() {
        return Err(CoreError::Shape(format!("hand has {} frames, body {}", hand.frames(), body.frames())));
    }
    let scale = hand_unit.factor_to(body_unit);
    let (t_n, j_n) = (hand.frames(), hand.joints());
    let mut coords = vec![0.0; t_n * j_n * 3];
    let mut conf = vec![0.0; t_n * j_n];
    for t in 0..t_n {
        if !hand.is_present(t, hw) || !body.is_present(t, bw) {
            continue;
        }
        let target = body.joint(t, bw);
        let wrist = hand.joint(t, hw);
        for j in 0..j_n {
            if !hand.is_present(t, j) {
                continue;
            }
            let src = hand.joint(t, j);
            for d in 0..3 {
                coords[(t * j_n + j) * 3 + d] = target[d] + (src[d] - wrist[d]) * scale;
            }
            conf[t * j_n + j] = hand.conf()[t * j_n + j];
        }
    }
    Sequence::new(hand.layout, CoordSpace::Camera { unit: body_unit }, t_n, coords, conf)
}

/// Converts metric coordinates between units (any metric space), keeping the frame.
pub fn convert_unit(seq: &Sequence, unit: LengthUnit) -> Result<Sequence> {
    let (space, from) = match seq.space {
        CoordSpace::Camera { unit: u } => (CoordSpace::Camera { unit }, u),
        CoordSpace::HandCentred { unit: u } => (CoordSpace::HandCentred { unit }, u),
        CoordSpace::World { unit: u } => (CoordSpace::World { unit }, u),
        other => return Err(CoreError::Incompatible(format!("{other:?} has no length unit"))),
    };
    let f = from.factor_to(unit);
    let coords = seq.coords().iter().map(|v| v * f).collect();
    Sequence::new(seq.layout, space, seq.frames(), coords, seq.conf().to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::LayoutId;

    #[test]
    fn projection_matches_a_hand_computed_case() {
        let k = Intrinsics { fx: 500.0, fy: 400.0, cx: 320.0, cy: 240.0, width: 640, height: 480 };
        // (100, -50, 1000) mm -> u = 500 * 0.1 + 320 = 370, v = 400 * -0.05 + 240 = 220.
        assert_eq!(project_point([100.0, -50.0, 1000.0], &k), Some([370.0, 220.0]));
        assert_eq!(project_point([0.0, 0.0, -1.0], &k), None);
        let e = Extrinsics { translation: [-100.0, 50.0, 0.0], ..Extrinsics::identity() };
        let mut coords = vec![0.0; 32 * 3];
        coords[..3].copy_from_slice(&[100.0, -50.0, 1000.0]);
        coords[3..6].copy_from_slice(&[0.0, 0.0, -5.0]);
        let s = Sequence::from_coords(LayoutId::AzureKinect32, CoordSpace::Camera { unit: LengthUnit::Mm }, 1, coords).unwrap();
        let p = project(&s, &k, Some(&e)).unwrap();
        assert_eq!(p.joint(0, 0), &[320.0, 240.0]);
        assert!(!p.is_present(0, 1), "behind the camera becomes missing");
    }

    #[test]
    fn hand_wrist_lands_on_the_body_wrist_in_body_units() {
        let mut body = vec![0.0; 32 * 3];
        body[14 * 3..14 * 3 + 3].copy_from_slice(&[200.0, 100.0, 1500.0]);
        let body = Sequence::from_coords(LayoutId::AzureKinect32, CoordSpace::Camera { unit: LengthUnit::Mm }, 1, body).unwrap();
        let mut hand = vec![0.0; 21 * 3];
        hand[..3].copy_from_slice(&[0.01, 0.02, 0.0]); // wrist
        hand[8 * 3..8 * 3 + 3].copy_from_slice(&[0.01, -0.08, 0.03]); // index tip
        let hand = Sequence::from_coords(LayoutId::MediaPipeHand21, CoordSpace::HandCentred { unit: LengthUnit::M }, 1, hand).unwrap();
        let moved = hand_into_body_frame(&hand, &body, Side::Right).unwrap();
        assert_eq!(moved.space, CoordSpace::Camera { unit: LengthUnit::Mm });
        assert_eq!(moved.joint(0, 0), &[200.0, 100.0, 1500.0]);
        let tip = moved.joint(0, 8);
        for (a, b) in tip.iter().zip([200.0, 0.0, 1530.0]) {
            assert!((a - b).abs() < 1e-3, "{tip:?}");
        }
        assert!(hand_into_body_frame(&body, &body, Side::Left).is_err());
    }
}
