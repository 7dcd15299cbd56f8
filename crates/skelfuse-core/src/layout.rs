//! Joint layouts as data: joint names, the parent of each joint (bones), left/right mirror pairs
//! and wrist joints.
//!
//! Every layout's bone list is a tree rooted at one joint (parent `None`). Where the source
//! format draws a graph with cycles (COCO-17's face and torso), the tree is a documented spanning
//! tree of that graph. Mirror pairs are derived from the joint names (`left` <-> `right`, any
//! case), so they cannot drift from the names.
//!
//! Besides the built-in layouts, a layout can be defined at run time from a TOML file or a
//! dataset's manifest ([`LayoutDef`], [`LayoutId::define`]). A custom layout serializes as its
//! whole definition (a built-in one as its name), so whatever stores a [`LayoutId`] (a manifest,
//! a run's normalization.json) opens on another machine without the file.

mod custom;

pub use custom::{registered, LayoutDef, Wrists, MAX_JOINTS};

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which side of the body a hand or joint belongs to, from the person's point of view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Left,
    Right,
}

/// Whether a layout describes a whole body or one hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LayoutKind {
    Body,
    Hand,
}

/// A joint layout: one of the built-in ones, or one defined at run time. The name (`as_str`) is
/// what the CLI uses; serialized, a built-in layout is its name and a custom one its definition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LayoutId {
    /// Azure Kinect Body Tracking SDK, 32 joints, millimetres.
    AzureKinect32,
    /// COCO-17 keypoints (Keypoint R-CNN, IKEA ASM).
    Coco17,
    /// OpenPose BODY_25.
    OpenPoseBody25,
    /// OpenPose BODY_25 without the six foot joints (IKEA ASM's published OpenPose poses).
    OpenPoseBody19,
    /// OpenPose COCO-18.
    OpenPoseCoco18,
    /// MediaPipe Hand, 21 landmarks.
    MediaPipeHand21,
    /// MediaPipe Pose (BlazePose), 33 landmarks.
    MediaPipePose33,
    /// NTU RGB+D / Kinect v2, 25 joints.
    Ntu25,
    /// Kinect v1, 20 joints, in MSR Action3D's file order (not the Kinect SDK's enum order).
    KinectV1_20,
    /// Leap Motion hand, 20 joints, in SFINGE3D's file order.
    LeapMotion20,
    /// A layout defined at run time ([`LayoutId::define`]): an index into this process's
    /// registry, not stable across processes (serialize the id, not the index).
    Custom(u16),
}

/// A layout's static description.
#[derive(Debug)]
pub struct Layout {
    pub id: LayoutId,
    /// The layout's name ([`LayoutId::as_str`]).
    pub name: &'static str,
    pub kind: LayoutKind,
    /// `(name, parent)` per joint, in the source format's order. The parent of the root is `None`.
    joints: &'static [(&'static str, Option<usize>)],
    /// Body layouts: the left and right wrist joints. Hand layouts: `None`.
    pub wrists: Option<(usize, usize)>,
    /// Hand layouts: the joint that is the wrist (or the palm where the sensor has no wrist).
    pub hand_wrist: Option<usize>,
}

impl LayoutId {
    /// The built-in layouts.
    pub const ALL: [LayoutId; 10] = [
        LayoutId::AzureKinect32,
        LayoutId::Coco17,
        LayoutId::OpenPoseBody25,
        LayoutId::OpenPoseBody19,
        LayoutId::OpenPoseCoco18,
        LayoutId::MediaPipeHand21,
        LayoutId::MediaPipePose33,
        LayoutId::Ntu25,
        LayoutId::KinectV1_20,
        LayoutId::LeapMotion20,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            LayoutId::Custom(i) => custom::get(i).name,
            b => b.builtin_name(),
        }
    }

    /// A built-in layout's name (`""` for a custom one).
    const fn builtin_name(self) -> &'static str {
        match self {
            LayoutId::AzureKinect32 => "azure_kinect_32",
            LayoutId::Coco17 => "coco_17",
            LayoutId::OpenPoseBody25 => "openpose_body_25",
            LayoutId::OpenPoseBody19 => "openpose_body_19",
            LayoutId::OpenPoseCoco18 => "openpose_coco_18",
            LayoutId::MediaPipeHand21 => "mediapipe_hand_21",
            LayoutId::MediaPipePose33 => "mediapipe_pose_33",
            LayoutId::Ntu25 => "ntu_25",
            LayoutId::KinectV1_20 => "kinect_v1_20",
            LayoutId::LeapMotion20 => "leap_motion_20",
            LayoutId::Custom(_) => "",
        }
    }

    pub fn layout(self) -> &'static Layout {
        match self {
            LayoutId::AzureKinect32 => &AZURE_KINECT_32,
            LayoutId::Coco17 => &COCO_17,
            LayoutId::OpenPoseBody25 => &OPENPOSE_BODY_25,
            LayoutId::OpenPoseBody19 => &OPENPOSE_BODY_19,
            LayoutId::OpenPoseCoco18 => &OPENPOSE_COCO_18,
            LayoutId::MediaPipeHand21 => &MEDIAPIPE_HAND_21,
            LayoutId::MediaPipePose33 => &MEDIAPIPE_POSE_33,
            LayoutId::Ntu25 => &NTU_25,
            LayoutId::KinectV1_20 => &KINECT_V1_20,
            LayoutId::LeapMotion20 => &LEAP_MOTION_20,
            LayoutId::Custom(i) => custom::get(i),
        }
    }

    pub fn num_joints(self) -> usize {
        self.layout().num_joints()
    }

    pub fn is_builtin(self) -> bool {
        !matches!(self, LayoutId::Custom(_))
    }

    /// Checks `def` and registers it; the same definition again gives the same id. Refused: a
    /// built-in layout's name, or a name already used by a different definition.
    pub fn define(def: LayoutDef) -> Result<LayoutId, String> {
        custom::define(def)
    }

    /// Reads, checks and registers a layout TOML file; errors name the file and the key.
    pub fn from_file(path: &std::path::Path) -> Result<LayoutId, String> {
        let def = LayoutDef::from_toml_file(path)?;
        Self::define(def).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// What a `--layout` argument names: a layout TOML file (a path ending in `.toml`, or any
    /// existing file) or a layout's name.
    pub fn resolve(arg: &str) -> Result<LayoutId, String> {
        let path = std::path::Path::new(arg);
        if arg.ends_with(".toml") || path.is_file() {
            Self::from_file(path)
        } else {
            arg.parse()
        }
    }

    /// The layout as data (the form of a layout file), built-in or custom.
    pub fn def(self) -> LayoutDef {
        if let LayoutId::Custom(i) = self {
            return custom::def_of(i);
        }
        let l = self.layout();
        let names: Vec<String> = l.names().map(str::to_string).collect();
        let parents = (0..l.num_joints()).map(|j| l.parent(j).map(|p| names[p].clone()).unwrap_or_default()).collect();
        LayoutDef {
            name: l.name.to_string(),
            kind: l.kind,
            wrists: l.wrists.map(|(a, b)| Wrists { left: names[a].clone(), right: names[b].clone() }),
            wrist: l.hand_wrist.map(|w| names[w].clone()),
            joints: names,
            parents,
        }
    }
}

impl Serialize for LayoutId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            LayoutId::Custom(_) => self.def().serialize(s),
            _ => s.serialize_str(self.as_str()),
        }
    }
}

impl<'de> Deserialize<'de> for LayoutId {
    /// A built-in or registered layout's name, or a layout definition (registered on reading).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = LayoutId;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a layout name or a layout definition")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<LayoutId, E> {
                v.parse().map_err(E::custom)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<LayoutId, A::Error> {
                let def = LayoutDef::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                let name = def.name.clone();
                LayoutId::define(def).map_err(|e| serde::de::Error::custom(format!("layout {name:?}: {e}")))
            }
        }
        d.deserialize_any(V)
    }
}

impl fmt::Display for LayoutId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for LayoutId {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LayoutId::ALL.iter().copied().find(|l| l.as_str() == s).or_else(|| custom::find(s)).ok_or_else(|| {
            let mut names: Vec<String> = LayoutId::ALL.iter().map(|l| l.as_str().to_string()).collect();
            names.extend(custom::registered());
            format!("unknown layout {s:?}; known: {} (or a layout file NAME.toml)", names.join(", "))
        })
    }
}

impl Layout {
    pub fn num_joints(&self) -> usize {
        self.joints.len()
    }

    pub fn name(&self, joint: usize) -> &'static str {
        self.joints[joint].0
    }

    pub fn names(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.joints.iter().map(|j| j.0)
    }

    pub fn parent(&self, joint: usize) -> Option<usize> {
        self.joints[joint].1
    }

    /// Index of the joint with this name, if any.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.0 == name)
    }

    /// The root joint (the one without a parent).
    pub fn root(&self) -> usize {
        self.joints.iter().position(|j| j.1.is_none()).expect("every layout has a root")
    }

    /// Bones as `(parent, child)` pairs, in child order.
    pub fn bones(&self) -> Vec<(usize, usize)> {
        self.joints.iter().enumerate().filter_map(|(i, j)| j.1.map(|p| (p, i))).collect()
    }

    /// Left/right mirror pairs `(left, right)`, derived from the joint names.
    pub fn mirror_pairs(&self) -> Vec<(usize, usize)> {
        let mut pairs = Vec::new();
        for (i, (name, _)) in self.joints.iter().enumerate() {
            if let Some(other) = swap_side(name, Side::Left) {
                if let Some(j) = self.index_of(&other) {
                    pairs.push((i, j));
                }
            }
        }
        pairs
    }

    /// The joint index of each joint's mirror image (itself for joints on the midline).
    pub fn mirror_map(&self) -> Vec<usize> {
        let mut map: Vec<usize> = (0..self.num_joints()).collect();
        for (l, r) in self.mirror_pairs() {
            map[l] = r;
            map[r] = l;
        }
        map
    }

    /// The wrist joint of one side (body layouts only).
    pub fn wrist(&self, side: Side) -> Option<usize> {
        self.wrists.map(|(l, r)| match side {
            Side::Left => l,
            Side::Right => r,
        })
    }
}

/// If `name` names a joint of side `from` (contains "left"/"right" in any case), the name of its
/// mirror joint.
fn swap_side(name: &str, from: Side) -> Option<String> {
    let (a, b) = match from {
        Side::Left => ("left", "right"),
        Side::Right => ("right", "left"),
    };
    let lower = name.to_ascii_lowercase();
    let pos = lower.find(a)?;
    let original = &name[pos..pos + a.len()];
    let replacement: String = if original.chars().all(|c| c.is_ascii_uppercase()) {
        b.to_ascii_uppercase()
    } else if original.starts_with(|c: char| c.is_ascii_uppercase()) {
        let mut s = b.to_string();
        s[..1].make_ascii_uppercase();
        s
    } else {
        b.to_string()
    };
    Some(format!("{}{}{}", &name[..pos], replacement, &name[pos + a.len()..]))
}

const fn p(i: usize) -> Option<usize> {
    Some(i)
}

/// Azure Kinect Body Tracking, 32 joints (learn.microsoft.com, body-joints).
static AZURE_KINECT_32: Layout = Layout {
    id: LayoutId::AzureKinect32,
    name: LayoutId::AzureKinect32.builtin_name(),
    kind: LayoutKind::Body,
    joints: &[
        ("PELVIS", None),
        ("SPINE_NAVEL", p(0)),
        ("SPINE_CHEST", p(1)),
        ("NECK", p(2)),
        ("CLAVICLE_LEFT", p(2)),
        ("SHOULDER_LEFT", p(4)),
        ("ELBOW_LEFT", p(5)),
        ("WRIST_LEFT", p(6)),
        ("HAND_LEFT", p(7)),
        ("HANDTIP_LEFT", p(8)),
        ("THUMB_LEFT", p(7)),
        ("CLAVICLE_RIGHT", p(2)),
        ("SHOULDER_RIGHT", p(11)),
        ("ELBOW_RIGHT", p(12)),
        ("WRIST_RIGHT", p(13)),
        ("HAND_RIGHT", p(14)),
        ("HANDTIP_RIGHT", p(15)),
        ("THUMB_RIGHT", p(14)),
        ("HIP_LEFT", p(0)),
        ("KNEE_LEFT", p(18)),
        ("ANKLE_LEFT", p(19)),
        ("FOOT_LEFT", p(20)),
        ("HIP_RIGHT", p(0)),
        ("KNEE_RIGHT", p(22)),
        ("ANKLE_RIGHT", p(23)),
        ("FOOT_RIGHT", p(24)),
        ("HEAD", p(3)),
        ("NOSE", p(26)),
        ("EYE_LEFT", p(26)),
        ("EAR_LEFT", p(26)),
        ("EYE_RIGHT", p(26)),
        ("EAR_RIGHT", p(26)),
    ],
    wrists: Some((7, 14)),
    hand_wrist: None,
};

/// COCO-17. Spanning tree rooted at the nose: eyes from the nose, ears from the eyes, shoulders
/// from the nose, hips from the shoulders of the same side.
static COCO_17: Layout = Layout {
    id: LayoutId::Coco17,
    name: LayoutId::Coco17.builtin_name(),
    kind: LayoutKind::Body,
    joints: &[
        ("nose", None),
        ("left_eye", p(0)),
        ("right_eye", p(0)),
        ("left_ear", p(1)),
        ("right_ear", p(2)),
        ("left_shoulder", p(0)),
        ("right_shoulder", p(0)),
        ("left_elbow", p(5)),
        ("right_elbow", p(6)),
        ("left_wrist", p(7)),
        ("right_wrist", p(8)),
        ("left_hip", p(5)),
        ("right_hip", p(6)),
        ("left_knee", p(11)),
        ("right_knee", p(12)),
        ("left_ankle", p(13)),
        ("right_ankle", p(14)),
    ],
    wrists: Some((9, 10)),
    hand_wrist: None,
};

/// OpenPose BODY_25, tree of OpenPose's own pose pairs, rooted at the neck.
const BODY_25_JOINTS: &[(&str, Option<usize>)] = &[
    ("nose", p(1)),
    ("neck", None),
    ("right_shoulder", p(1)),
    ("right_elbow", p(2)),
    ("right_wrist", p(3)),
    ("left_shoulder", p(1)),
    ("left_elbow", p(5)),
    ("left_wrist", p(6)),
    ("mid_hip", p(1)),
    ("right_hip", p(8)),
    ("right_knee", p(9)),
    ("right_ankle", p(10)),
    ("left_hip", p(8)),
    ("left_knee", p(12)),
    ("left_ankle", p(13)),
    ("right_eye", p(0)),
    ("left_eye", p(0)),
    ("right_ear", p(15)),
    ("left_ear", p(16)),
    ("left_big_toe", p(14)),
    ("left_small_toe", p(19)),
    ("left_heel", p(14)),
    ("right_big_toe", p(11)),
    ("right_small_toe", p(22)),
    ("right_heel", p(11)),
];

static OPENPOSE_BODY_25: Layout = Layout {
    id: LayoutId::OpenPoseBody25,
    name: LayoutId::OpenPoseBody25.builtin_name(),
    kind: LayoutKind::Body,
    joints: BODY_25_JOINTS,
    wrists: Some((7, 4)),
    hand_wrist: None,
};

/// BODY_25's first 19 joints (nose .. left_ear): IKEA ASM's OpenPose predictions, which leave
/// out the six foot joints. Same tree as BODY_25.
static OPENPOSE_BODY_19: Layout = Layout {
    id: LayoutId::OpenPoseBody19,
    name: LayoutId::OpenPoseBody19.builtin_name(),
    kind: LayoutKind::Body,
    joints: BODY_25_JOINTS.split_at(19).0,
    wrists: Some((7, 4)),
    hand_wrist: None,
};

/// OpenPose COCO-18, tree of OpenPose's own pose pairs, rooted at the neck.
static OPENPOSE_COCO_18: Layout = Layout {
    id: LayoutId::OpenPoseCoco18,
    name: LayoutId::OpenPoseCoco18.builtin_name(),
    kind: LayoutKind::Body,
    joints: &[
        ("nose", p(1)),
        ("neck", None),
        ("right_shoulder", p(1)),
        ("right_elbow", p(2)),
        ("right_wrist", p(3)),
        ("left_shoulder", p(1)),
        ("left_elbow", p(5)),
        ("left_wrist", p(6)),
        ("right_hip", p(1)),
        ("right_knee", p(8)),
        ("right_ankle", p(9)),
        ("left_hip", p(1)),
        ("left_knee", p(11)),
        ("left_ankle", p(12)),
        ("right_eye", p(0)),
        ("left_eye", p(0)),
        ("right_ear", p(14)),
        ("left_ear", p(15)),
    ],
    wrists: Some((7, 4)),
    hand_wrist: None,
};

/// MediaPipe Hand, 21 landmarks; every finger chain starts at the wrist.
static MEDIAPIPE_HAND_21: Layout = Layout {
    id: LayoutId::MediaPipeHand21,
    name: LayoutId::MediaPipeHand21.builtin_name(),
    kind: LayoutKind::Hand,
    joints: &[
        ("WRIST", None),
        ("THUMB_CMC", p(0)),
        ("THUMB_MCP", p(1)),
        ("THUMB_IP", p(2)),
        ("THUMB_TIP", p(3)),
        ("INDEX_FINGER_MCP", p(0)),
        ("INDEX_FINGER_PIP", p(5)),
        ("INDEX_FINGER_DIP", p(6)),
        ("INDEX_FINGER_TIP", p(7)),
        ("MIDDLE_FINGER_MCP", p(0)),
        ("MIDDLE_FINGER_PIP", p(9)),
        ("MIDDLE_FINGER_DIP", p(10)),
        ("MIDDLE_FINGER_TIP", p(11)),
        ("RING_FINGER_MCP", p(0)),
        ("RING_FINGER_PIP", p(13)),
        ("RING_FINGER_DIP", p(14)),
        ("RING_FINGER_TIP", p(15)),
        ("PINKY_MCP", p(0)),
        ("PINKY_PIP", p(17)),
        ("PINKY_DIP", p(18)),
        ("PINKY_TIP", p(19)),
    ],
    wrists: None,
    hand_wrist: Some(0),
};

/// MediaPipe Pose (BlazePose topology), 33 landmarks; tree rooted at the nose, shoulders from the
/// nose, hips from the shoulders of the same side, hand and foot points from wrist and ankle.
static MEDIAPIPE_POSE_33: Layout = Layout {
    id: LayoutId::MediaPipePose33,
    name: LayoutId::MediaPipePose33.builtin_name(),
    kind: LayoutKind::Body,
    joints: &[
        ("nose", None),
        ("left_eye_inner", p(0)),
        ("left_eye", p(1)),
        ("left_eye_outer", p(2)),
        ("right_eye_inner", p(0)),
        ("right_eye", p(4)),
        ("right_eye_outer", p(5)),
        ("left_ear", p(3)),
        ("right_ear", p(6)),
        ("mouth_left", p(0)),
        ("mouth_right", p(0)),
        ("left_shoulder", p(0)),
        ("right_shoulder", p(0)),
        ("left_elbow", p(11)),
        ("right_elbow", p(12)),
        ("left_wrist", p(13)),
        ("right_wrist", p(14)),
        ("left_pinky", p(15)),
        ("right_pinky", p(16)),
        ("left_index", p(15)),
        ("right_index", p(16)),
        ("left_thumb", p(15)),
        ("right_thumb", p(16)),
        ("left_hip", p(11)),
        ("right_hip", p(12)),
        ("left_knee", p(23)),
        ("right_knee", p(24)),
        ("left_ankle", p(25)),
        ("right_ankle", p(26)),
        ("left_heel", p(27)),
        ("right_heel", p(28)),
        ("left_foot_index", p(27)),
        ("right_foot_index", p(28)),
    ],
    wrists: Some((15, 16)),
    hand_wrist: None,
};

/// NTU RGB+D / Kinect v2, 25 joints, Kinect v2 SDK hierarchy (hand tip from the hand, thumb from
/// the wrist), rooted at SpineBase.
static NTU_25: Layout = Layout {
    id: LayoutId::Ntu25,
    name: LayoutId::Ntu25.builtin_name(),
    kind: LayoutKind::Body,
    joints: &[
        ("SpineBase", None),
        ("SpineMid", p(0)),
        ("Neck", p(20)),
        ("Head", p(2)),
        ("ShoulderLeft", p(20)),
        ("ElbowLeft", p(4)),
        ("WristLeft", p(5)),
        ("HandLeft", p(6)),
        ("ShoulderRight", p(20)),
        ("ElbowRight", p(8)),
        ("WristRight", p(9)),
        ("HandRight", p(10)),
        ("HipLeft", p(0)),
        ("KneeLeft", p(12)),
        ("AnkleLeft", p(13)),
        ("FootLeft", p(14)),
        ("HipRight", p(0)),
        ("KneeRight", p(16)),
        ("AnkleRight", p(17)),
        ("FootRight", p(18)),
        ("SpineShoulder", p(1)),
        ("HandTipLeft", p(7)),
        ("ThumbLeft", p(6)),
        ("HandTipRight", p(11)),
        ("ThumbRight", p(10)),
    ],
    wrists: Some((6, 10)),
    hand_wrist: None,
};

/// Kinect v1, 20 joints in MSR Action3D's file order (checked on the recordings: joint 20 is the
/// highest, 16-19 the lowest), rooted at the hip centre.
static KINECT_V1_20: Layout = Layout {
    id: LayoutId::KinectV1_20,
    name: LayoutId::KinectV1_20.builtin_name(),
    kind: LayoutKind::Body,
    joints: &[
        ("left_shoulder", p(2)),
        ("right_shoulder", p(2)),
        ("neck", p(3)),
        ("spine", p(6)),
        ("left_hip", p(6)),
        ("right_hip", p(6)),
        ("hip_center", None),
        ("left_elbow", p(0)),
        ("right_elbow", p(1)),
        ("left_wrist", p(7)),
        ("right_wrist", p(8)),
        ("left_hand", p(9)),
        ("right_hand", p(10)),
        ("left_knee", p(4)),
        ("right_knee", p(5)),
        ("left_ankle", p(13)),
        ("right_ankle", p(14)),
        ("left_foot", p(15)),
        ("right_foot", p(16)),
        ("head", p(2)),
    ],
    wrists: Some((9, 10)),
    hand_wrist: None,
};

/// Leap Motion hand, 20 joints in SFINGE3D's order: palm, thumb (3 joints, ending at the tip),
/// then index, middle, ring, pinky (4 joints each, ending at the tip). The palm stands in for
/// the wrist.
static LEAP_MOTION_20: Layout = Layout {
    id: LayoutId::LeapMotion20,
    name: LayoutId::LeapMotion20.builtin_name(),
    kind: LayoutKind::Hand,
    joints: &[
        ("palm", None),
        ("thumb_a", p(0)),
        ("thumb_b", p(1)),
        ("thumb_end", p(2)),
        ("index_a", p(0)),
        ("index_b", p(4)),
        ("index_c", p(5)),
        ("index_end", p(6)),
        ("middle_a", p(0)),
        ("middle_b", p(8)),
        ("middle_c", p(9)),
        ("middle_end", p(10)),
        ("ring_a", p(0)),
        ("ring_b", p(12)),
        ("ring_c", p(13)),
        ("ring_end", p(14)),
        ("pinky_a", p(0)),
        ("pinky_b", p(16)),
        ("pinky_c", p(17)),
        ("pinky_end", p(18)),
    ],
    wrists: None,
    hand_wrist: Some(0),
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_counts_match_the_formats() {
        let expected = [32, 17, 25, 19, 18, 21, 33, 25, 20, 20];
        for (id, n) in LayoutId::ALL.iter().zip(expected) {
            assert_eq!(id.num_joints(), n, "{id}");
        }
    }

    #[test]
    fn every_bone_tree_is_a_tree() {
        for id in LayoutId::ALL {
            let l = id.layout();
            let roots = (0..l.num_joints()).filter(|&j| l.parent(j).is_none()).count();
            assert_eq!(roots, 1, "{id}: exactly one root");
            assert_eq!(l.bones().len(), l.num_joints() - 1, "{id}: J-1 bones");
            // Every joint reaches the root by following parents, in at most J steps.
            for j in 0..l.num_joints() {
                let mut cur = j;
                let mut steps = 0;
                while let Some(p) = l.parent(cur) {
                    assert!(p < l.num_joints(), "{id}: parent index in range");
                    assert_ne!(p, cur, "{id}: no self loop");
                    cur = p;
                    steps += 1;
                    assert!(steps <= l.num_joints(), "{id}: cycle through joint {j}");
                }
                assert_eq!(cur, l.root(), "{id}: joint {j} reaches the root");
            }
        }
    }

    #[test]
    fn joint_names_are_unique() {
        for id in LayoutId::ALL {
            let l = id.layout();
            let mut names: Vec<_> = l.names().collect();
            names.sort();
            names.dedup();
            assert_eq!(names.len(), l.num_joints(), "{id}");
        }
    }

    #[test]
    fn mirror_pairs_are_consistent() {
        for id in LayoutId::ALL {
            let l = id.layout();
            let map = l.mirror_map();
            for j in 0..l.num_joints() {
                assert_eq!(map[map[j]], j, "{id}: mirroring twice is the identity");
                // The mirror of a joint's parent is the parent of its mirror.
                assert_eq!(l.parent(j).map(|p| map[p]), l.parent(map[j]), "{id}: bones mirror onto bones at joint {}", l.name(j));
                // A joint without a side in its name lies on the midline.
                let lower = l.name(j).to_ascii_lowercase();
                if !lower.contains("left") && !lower.contains("right") {
                    assert_eq!(map[j], j, "{id}");
                }
            }
            for (a, b) in l.mirror_pairs() {
                assert!(l.name(a).to_ascii_lowercase().contains("left"));
                assert!(l.name(b).to_ascii_lowercase().contains("right"));
            }
        }
    }

    #[test]
    fn body_layouts_have_mirrored_wrists_and_hands_have_none() {
        for id in LayoutId::ALL {
            let l = id.layout();
            match l.kind {
                LayoutKind::Body => {
                    let (lw, rw) = l.wrists.expect("body layout names its wrists");
                    assert!(l.name(lw).to_ascii_lowercase().contains("wrist"), "{id}");
                    assert!(l.name(lw).to_ascii_lowercase().contains("left"), "{id}");
                    assert_eq!(l.mirror_map()[lw], rw, "{id}");
                    assert!(l.hand_wrist.is_none());
                }
                LayoutKind::Hand => {
                    assert!(l.wrists.is_none());
                    assert_eq!(l.hand_wrist, Some(l.root()), "{id}: the wrist is the root");
                    assert!(l.mirror_pairs().is_empty(), "{id}: one hand has no sides");
                }
            }
        }
    }

    #[test]
    fn names_round_trip_through_from_str_and_serde() {
        for id in LayoutId::ALL {
            assert_eq!(id.as_str().parse::<LayoutId>().unwrap(), id);
            let json = serde_json::to_string(&id).unwrap();
            assert_eq!(json, format!("\"{}\"", id.as_str()));
        }
        assert!("kinect".parse::<LayoutId>().is_err());
    }

    #[test]
    fn spot_checks_against_the_reference_orders() {
        let ak = LayoutId::AzureKinect32.layout();
        assert_eq!(ak.name(14), "WRIST_RIGHT");
        assert_eq!(ak.parent(14), Some(13));
        assert_eq!(ak.name(26), "HEAD");
        let b25 = LayoutId::OpenPoseBody25.layout();
        assert_eq!(b25.name(8), "mid_hip");
        assert_eq!(b25.name(24), "right_heel");
        let ntu = LayoutId::Ntu25.layout();
        assert_eq!(ntu.name(20), "SpineShoulder");
        let mp = LayoutId::MediaPipePose33.layout();
        assert_eq!(mp.wrist(Side::Left), Some(15));
        assert_eq!(mp.wrist(Side::Right), Some(16));
    }
}
