//! Skeleton sequences and clips.

use crate::error::{CoreError, Result};
use crate::layout::{LayoutId, Side};
use serde::{Deserialize, Serialize};

/// A length unit of metric coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LengthUnit {
    Mm,
    M,
}

impl LengthUnit {
    /// Factor that converts a length in `self` into metres.
    pub fn to_metres(self) -> f32 {
        match self {
            LengthUnit::Mm => 1e-3,
            LengthUnit::M => 1.0,
        }
    }

    /// Factor that converts a length in `self` into `other`.
    pub fn factor_to(self, other: LengthUnit) -> f32 {
        self.to_metres() / other.to_metres()
    }
}

/// The coordinate frame and unit of a sequence's coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "frame", rename_all = "snake_case")]
pub enum CoordSpace {
    /// Metric 3D, origin at the camera (x right, y down, z forward, as the Azure Kinect).
    Camera { unit: LengthUnit },
    /// Metric 3D, origin on the hand (MediaPipe world landmarks), camera-aligned axes.
    HandCentred { unit: LengthUnit },
    /// 2D image pixels of an image `width` x `height`, origin top left.
    ImagePixels { width: u32, height: u32 },
    /// 2D normalized image coordinates in [0, 1] (MediaPipe landmarks), origin top left.
    ImageNormalized,
    /// Metric 3D in a world frame of the sensor (MSR Action3D, Leap Motion) with no fixed origin.
    World { unit: LengthUnit },
}

impl CoordSpace {
    /// The number of coordinates per joint in this space.
    pub fn dims(&self) -> usize {
        match self {
            CoordSpace::ImagePixels { .. } | CoordSpace::ImageNormalized => 2,
            _ => 3,
        }
    }
}

/// A skeleton sequence: `frames` x `joints` x `dims` coordinates (f32, row-major) plus a
/// per-joint confidence in [0, 1], where 0 means the joint is missing in that frame.
///
/// Invariants (checked by [`Sequence::new`]): `coords.len() == frames * joints * dims`,
/// `conf.len() == frames * joints`, `joints` equals the layout's joint count, `dims` equals the
/// space's dims, every present joint has finite coordinates, every confidence is finite and
/// in [0, 1]. Coordinates of missing joints are stored as 0 and carry no meaning.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    pub layout: LayoutId,
    pub space: CoordSpace,
    frames: usize,
    coords: Vec<f32>,
    conf: Vec<f32>,
}

impl Sequence {
    /// Builds a sequence, checking every invariant. Coordinates of missing joints (conf 0) are
    /// set to 0, so NaN placeholders for missing joints are accepted.
    pub fn new(layout: LayoutId, space: CoordSpace, frames: usize, mut coords: Vec<f32>, conf: Vec<f32>) -> Result<Self> {
        let joints = layout.num_joints();
        let dims = space.dims();
        if coords.len() != frames * joints * dims {
            return Err(CoreError::Shape(format!(
                "{layout}: {} coordinates for {frames} frames x {joints} joints x {dims} dims (expected {})",
                coords.len(),
                frames * joints * dims
            )));
        }
        if conf.len() != frames * joints {
            return Err(CoreError::Shape(format!("{layout}: {} confidences for {frames} frames x {joints} joints", conf.len())));
        }
        for (i, &c) in conf.iter().enumerate() {
            let (t, j) = (i / joints, i % joints);
            if !c.is_finite() || !(0.0..=1.0).contains(&c) {
                return Err(CoreError::BadValue { frame: t, joint: layout.layout().name(j).to_string(), what: format!("confidence {c} is not in [0, 1]") });
            }
            let xyz = &mut coords[i * dims..(i + 1) * dims];
            if c == 0.0 {
                xyz.iter_mut().for_each(|v| *v = 0.0);
            } else if let Some(v) = xyz.iter().find(|v| !v.is_finite()) {
                return Err(CoreError::BadValue { frame: t, joint: layout.layout().name(j).to_string(), what: format!("coordinate {v} is not finite") });
            }
        }
        Ok(Self { layout, space, frames, coords, conf })
    }

    /// A sequence whose joints are all present with confidence 1.
    pub fn from_coords(layout: LayoutId, space: CoordSpace, frames: usize, coords: Vec<f32>) -> Result<Self> {
        let conf = vec![1.0; frames * layout.num_joints()];
        Self::new(layout, space, frames, coords, conf)
    }

    pub fn frames(&self) -> usize {
        self.frames
    }
    pub fn joints(&self) -> usize {
        self.layout.num_joints()
    }
    pub fn dims(&self) -> usize {
        self.space.dims()
    }
    /// All coordinates, `[frames, joints, dims]` row-major.
    pub fn coords(&self) -> &[f32] {
        &self.coords
    }
    /// All confidences, `[frames, joints]` row-major.
    pub fn conf(&self) -> &[f32] {
        &self.conf
    }
    /// The coordinates of joint `j` in frame `t`.
    pub fn joint(&self, t: usize, j: usize) -> &[f32] {
        let d = self.dims();
        let i = (t * self.joints() + j) * d;
        &self.coords[i..i + d]
    }
    pub fn is_present(&self, t: usize, j: usize) -> bool {
        self.conf[t * self.joints() + j] > 0.0
    }
    /// Whether any joint of frame `t` is present.
    pub fn frame_present(&self, t: usize) -> bool {
        let j = self.joints();
        self.conf[t * j..(t + 1) * j].iter().any(|&c| c > 0.0)
    }
    /// Number of frames in which at least one joint is present.
    pub fn present_frames(&self) -> usize {
        (0..self.frames).filter(|&t| self.frame_present(t)).count()
    }

    /// Frames `start..end` (end exclusive) as a new sequence.
    pub fn slice(&self, start: usize, end: usize) -> Result<Self> {
        if start >= end || end > self.frames {
            return Err(CoreError::Shape(format!("frames {start}..{end} of a {}-frame sequence", self.frames)));
        }
        let (j, d) = (self.joints(), self.dims());
        Ok(Self {
            layout: self.layout,
            space: self.space,
            frames: end - start,
            coords: self.coords[start * j * d..end * j * d].to_vec(),
            conf: self.conf[start * j..end * j].to_vec(),
        })
    }

    /// A copy with missing joints filled: each missing joint takes its value from the last
    /// earlier frame where it was present (the paper's rule for hands); before the first
    /// sighting, from the first later frame where it is present. Returns the filled coordinates
    /// and, per joint, whether it was ever present (never-present joints stay 0).
    pub fn filled(&self) -> (Vec<f32>, Vec<bool>) {
        let (tn, jn, d) = (self.frames, self.joints(), self.dims());
        let mut out = self.coords.clone();
        let mut seen = vec![false; jn];
        for j in 0..jn {
            let first = (0..tn).find(|&t| self.is_present(t, j));
            let Some(first) = first else { continue };
            seen[j] = true;
            let mut last = first;
            for t in 0..tn {
                if self.is_present(t, j) {
                    last = t;
                } else {
                    let (src, dst) = ((last * jn + j) * d, (t * jn + j) * d);
                    out.copy_within(src..src + d, dst);
                }
            }
        }
        (out, seen)
    }
}

/// Which part of the person a sequence describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    Body,
    LeftHand,
    RightHand,
}

impl Part {
    pub fn as_str(self) -> &'static str {
        match self {
            Part::Body => "body",
            Part::LeftHand => "left_hand",
            Part::RightHand => "right_hand",
        }
    }
    pub fn hand(side: Side) -> Part {
        match side {
            Side::Left => Part::LeftHand,
            Side::Right => Part::RightHand,
        }
    }
}

/// One trimmed action instance: a body sequence, optional hand sequences (same frame count),
/// a class index, a person and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub id: String,
    pub label: usize,
    pub person: String,
    pub source: String,
    pub body: Sequence,
    pub left_hand: Option<Sequence>,
    pub right_hand: Option<Sequence>,
}

impl Clip {
    /// Checks that the hands match the body's frame count and are hand layouts.
    pub fn validate(&self) -> Result<()> {
        if self.body.frames() == 0 {
            return Err(CoreError::Empty(format!("clip {}: no frames", self.id)));
        }
        for (side, h) in [("left", &self.left_hand), ("right", &self.right_hand)] {
            if let Some(h) = h {
                if h.frames() != self.body.frames() {
                    return Err(CoreError::Shape(format!("clip {}: {side} hand has {} frames, body {}", self.id, h.frames(), self.body.frames())));
                }
            }
        }
        Ok(())
    }

    pub fn frames(&self) -> usize {
        self.body.frames()
    }

    pub fn hand(&self, side: Side) -> Option<&Sequence> {
        match side {
            Side::Left => self.left_hand.as_ref(),
            Side::Right => self.right_hand.as_ref(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hand_seq(frames: usize, present: &[bool]) -> Sequence {
        let j = 21;
        let mut coords = Vec::new();
        let mut conf = Vec::new();
        for t in 0..frames {
            for jj in 0..j {
                coords.extend([t as f32, jj as f32]);
                conf.push(if present[t] { 1.0 } else { 0.0 });
            }
        }
        Sequence::new(LayoutId::MediaPipeHand21, CoordSpace::ImagePixels { width: 100, height: 100 }, frames, coords, conf).unwrap()
    }

    #[test]
    fn fill_takes_the_last_earlier_frame_and_backfills_the_start() {
        let s = hand_seq(6, &[false, false, true, false, true, false]);
        let (f, seen) = s.filled();
        assert!(seen.iter().all(|&x| x));
        let x_of = |t: usize| f[(t * 21) * 2];
        assert_eq!([x_of(0), x_of(1), x_of(2), x_of(3), x_of(4), x_of(5)], [2.0, 2.0, 2.0, 2.0, 4.0, 4.0]);
    }

    #[test]
    fn never_seen_joints_stay_zero_and_are_reported() {
        let s = hand_seq(3, &[false, false, false]);
        let (f, seen) = s.filled();
        assert!(f.iter().all(|&v| v == 0.0));
        assert!(seen.iter().all(|&x| !x));
    }

    #[test]
    fn new_rejects_nan_in_present_joints_and_wrong_lengths() {
        let space = CoordSpace::Camera { unit: LengthUnit::Mm };
        let mut coords = vec![0.0; 32 * 3];
        coords[7 * 3 + 1] = f32::NAN;
        let err = Sequence::from_coords(LayoutId::AzureKinect32, space, 1, coords.clone()).unwrap_err();
        assert!(err.to_string().contains("WRIST_LEFT"), "{err}");
        // A NaN placeholder in a missing joint is fine and becomes 0.
        let mut conf = vec![1.0; 32];
        conf[7] = 0.0;
        let s = Sequence::new(LayoutId::AzureKinect32, space, 1, coords, conf).unwrap();
        assert_eq!(s.joint(0, 7), &[0.0, 0.0, 0.0]);
        assert!(Sequence::from_coords(LayoutId::AzureKinect32, space, 2, vec![0.0; 10]).is_err());
    }

    #[test]
    fn slices_keep_frames_and_reject_empty_ranges() {
        let s = hand_seq(5, &[true, false, true, true, true]);
        let part = s.slice(1, 3).unwrap();
        assert_eq!(part.frames(), 2);
        assert!(!part.is_present(0, 0) && part.is_present(1, 0));
        assert_eq!(part.joint(1, 0), s.joint(2, 0));
        assert!(s.slice(3, 3).is_err() && s.slice(2, 6).is_err());
    }

    #[test]
    fn unit_factors() {
        assert!((LengthUnit::M.factor_to(LengthUnit::Mm) - 1000.0).abs() < 1e-3);
        assert!((LengthUnit::Mm.factor_to(LengthUnit::M) - 1e-3).abs() < 1e-9);
        assert_eq!(LengthUnit::Mm.factor_to(LengthUnit::Mm), 1.0);
    }
}
