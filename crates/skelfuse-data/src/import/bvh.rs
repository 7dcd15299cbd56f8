//! BVH motion capture (`<recording>.bvh`): the skeleton hierarchy and motion channels, turned
//! into joint positions by forward kinematics, then mapped to views by layouts.
//!
//! - Hierarchy: one `ROOT`, `JOINT`s and `End Site`s with `OFFSET`s and `CHANNELS` (any of
//!   `Xposition Yposition Zposition Xrotation Yrotation Zrotation`, in any order, on any joint).
//!   An end site is named `<parent>_end` (`<parent>_end2`, ... where a joint has several).
//! - Forward kinematics: a joint's local transform is the translation `OFFSET + (its position
//!   channels)` followed by its rotation channels composed in the order they are listed
//!   (`CHANNELS 3 Zrotation Xrotation Yrotation` is `Rz * Rx * Ry` applied to column vectors),
//!   angles in degrees; its global transform is its parent's times its local one, and its
//!   position is the global translation.
//! - Views: the body layout (and optional left / right hand layouts) name their joints by the
//!   BVH joint names; every view is 3D in the file's world frame (`--unit` says what its lengths
//!   are), confidence 1. Hands of a motion-capture suit are therefore in the body's frame, not
//!   hand-centred.
//! - Frame rate: `1 / Frame Time` of the first recording; a recording with another frame time is
//!   refused. Labels: [`super::labelled`].

use super::labelled::{import_labelled, Labelling};
use super::{parse_error, ClipSink, Parsed, SplitRule};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use skelfuse_core::{CoordSpace, LayoutId, LayoutKind, LengthUnit, Part, Sequence};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Most channels a joint may have.
const MAX_CHANNELS: usize = 6;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Position(usize),
    Rotation(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    /// Index of the joint's first channel in a frame's values.
    pub first_channel: usize,
    pub end_site: bool,
}

/// A parsed BVH file.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// Joints and end sites in file order (a parent before its children).
    pub joints: Vec<BvhJoint>,
    pub channels: usize,
    pub frames: usize,
    pub frame_time: f64,
    /// `frames x channels` values.
    pub motion: Vec<f64>,
}

/// Lengths in a BVH file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BvhUnit {
    Cm,
    Mm,
    M,
    Inch,
}

impl BvhUnit {
    /// The stored unit and the factor into it.
    fn stored(self) -> (LengthUnit, f64) {
        match self {
            BvhUnit::Cm => (LengthUnit::Mm, 10.0),
            BvhUnit::Mm => (LengthUnit::Mm, 1.0),
            BvhUnit::M => (LengthUnit::M, 1.0),
            BvhUnit::Inch => (LengthUnit::Mm, 25.4),
        }
    }
}

#[derive(Debug, Clone)]
pub struct BvhOptions {
    pub body: LayoutId,
    pub left_hand: Option<LayoutId>,
    pub right_hand: Option<LayoutId>,
    pub unit: BvhUnit,
    pub labelling: Labelling,
}

fn number(path: &Path, line: usize, tok: &str, what: &str) -> Result<f64> {
    let v: f64 = tok.parse().map_err(|_| parse_error(path, format!("line {line}"), format!("{what}: {tok:?} is not a number")))?;
    if !v.is_finite() {
        return Err(parse_error(path, format!("line {line}"), format!("{what}: {tok} is not finite")));
    }
    Ok(v)
}

/// Parses a BVH file's text; errors name the line (hierarchy) or frame and channel (motion).
pub fn parse_bvh(path: &Path, text: &str) -> Result<Bvh> {
    let mut toks = text.lines().enumerate().flat_map(|(n, l)| l.split_whitespace().map(move |t| (n + 1, t))).peekable();
    let mut last_line = 1;
    let mut next = |what: &str| -> Result<(usize, &str)> {
        match toks.next() {
            Some((n, t)) => {
                last_line = n;
                Ok((n, t))
            }
            None => Err(parse_error(path, format!("line {last_line}"), format!("the file ends where {what} should come (truncated?)"))),
        }
    };
    let (n, t) = next("HIERARCHY")?;
    if t != "HIERARCHY" {
        return Err(parse_error(path, format!("line {n}"), format!("{t:?}; a BVH file starts with HIERARCHY")));
    }
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    let mut channels = 0usize;
    let mut end_sites: HashMap<usize, usize> = HashMap::new();
    loop {
        let (n, t) = next("a joint, OFFSET, CHANNELS, } or MOTION")?;
        let at = format!("line {n}");
        match t {
            "ROOT" | "JOINT" => {
                if t == "ROOT" && !stack.is_empty() {
                    return Err(parse_error(path, &at, "ROOT inside a joint"));
                }
                if t == "ROOT" && !joints.is_empty() {
                    return Err(parse_error(path, &at, "a second ROOT; one skeleton per file is supported"));
                }
                if t == "JOINT" && stack.is_empty() {
                    return Err(parse_error(path, &at, "JOINT outside the ROOT"));
                }
                let (_, name) = next("the joint's name")?;
                if joints.iter().any(|j| j.name == name) {
                    return Err(parse_error(path, &at, format!("joint {name:?} occurs twice")));
                }
                if joints.len() >= skelfuse_core::layout::MAX_JOINTS {
                    return Err(parse_error(path, &at, "too many joints"));
                }
                let (n2, b) = next("{")?;
                if b != "{" {
                    return Err(parse_error(path, format!("line {n2}"), format!("{b:?} after joint {name:?}; expected {{")));
                }
                joints.push(BvhJoint {
                    name: name.to_string(),
                    parent: stack.last().copied(),
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    first_channel: channels,
                    end_site: false,
                });
                stack.push(joints.len() - 1);
            }
            "End" => {
                let parent = *stack.last().ok_or_else(|| parse_error(path, &at, "End Site outside a joint"))?;
                let (_, s) = next("Site")?;
                let (n2, b) = next("{")?;
                if s != "Site" || b != "{" {
                    return Err(parse_error(path, format!("line {n2}"), "expected `End Site {`"));
                }
                let (n3, o) = next("OFFSET")?;
                if o != "OFFSET" {
                    return Err(parse_error(path, format!("line {n3}"), format!("{o:?} in an End Site; expected OFFSET")));
                }
                let mut offset = [0.0; 3];
                for v in &mut offset {
                    let (n, x) = next("an offset value")?;
                    *v = number(path, n, x, "OFFSET")?;
                }
                let (n4, c) = next("}")?;
                if c != "}" {
                    return Err(parse_error(path, format!("line {n4}"), format!("{c:?}; an End Site holds only its OFFSET")));
                }
                let k = end_sites.entry(parent).or_insert(0);
                *k += 1;
                let pname = &joints[parent].name;
                let name = if *k == 1 { format!("{pname}_end") } else { format!("{pname}_end{k}") };
                joints.push(BvhJoint { name, parent: Some(parent), offset, channels: Vec::new(), first_channel: channels, end_site: true });
            }
            "OFFSET" => {
                let j = *stack.last().ok_or_else(|| parse_error(path, &at, "OFFSET outside a joint"))?;
                for k in 0..3 {
                    let (n, x) = next("an offset value")?;
                    joints[j].offset[k] = number(path, n, x, "OFFSET")?;
                }
            }
            "CHANNELS" => {
                let j = *stack.last().ok_or_else(|| parse_error(path, &at, "CHANNELS outside a joint"))?;
                if !joints[j].channels.is_empty() {
                    return Err(parse_error(path, &at, format!("joint {:?} has a second CHANNELS", joints[j].name)));
                }
                let (_, c) = next("the channel count")?;
                let count: usize = c.parse().map_err(|_| parse_error(path, &at, format!("channel count {c:?} is not a number")))?;
                if count > MAX_CHANNELS {
                    return Err(parse_error(path, &at, format!("{count} channels; at most {MAX_CHANNELS}")));
                }
                joints[j].first_channel = channels;
                for _ in 0..count {
                    let (n, name) = next("a channel name")?;
                    let axis = match name.as_bytes().first().map(u8::to_ascii_lowercase) {
                        Some(b'x') => 0,
                        Some(b'y') => 1,
                        Some(b'z') => 2,
                        _ => usize::MAX,
                    };
                    let kind = name.get(1..).map(str::to_ascii_lowercase);
                    let ch = match (axis, kind.as_deref()) {
                        (a, Some("position")) if a < 3 => Channel::Position(a),
                        (a, Some("rotation")) if a < 3 => Channel::Rotation(a),
                        _ => return Err(parse_error(path, format!("line {n}"), format!("unknown channel {name:?}; expected [XYZ]position or [XYZ]rotation"))),
                    };
                    joints[j].channels.push(ch);
                }
                channels += count;
            }
            "}" => {
                if stack.pop().is_none() {
                    return Err(parse_error(path, &at, "} without a joint"));
                }
            }
            "MOTION" => {
                if !stack.is_empty() {
                    return Err(parse_error(path, &at, format!("MOTION inside joint {:?} (a missing }}?)", joints[*stack.last().expect("not empty")].name)));
                }
                if joints.is_empty() {
                    return Err(parse_error(path, &at, "no ROOT before MOTION"));
                }
                break;
            }
            other => return Err(parse_error(path, &at, format!("unexpected {other:?} in the hierarchy"))),
        }
    }
    let (n, f) = next("Frames:")?;
    let (n2, fv) = next("the frame count")?;
    if f != "Frames:" {
        return Err(parse_error(path, format!("line {n}"), format!("{f:?}; expected `Frames: N`")));
    }
    let frames: usize = fv.parse().map_err(|_| parse_error(path, format!("line {n2}"), format!("frame count {fv:?} is not a number")))?;
    let (n3, a) = next("Frame Time:")?;
    let (_, b) = next("Frame Time:")?;
    if a != "Frame" || b != "Time:" {
        return Err(parse_error(path, format!("line {n3}"), "expected `Frame Time: SECONDS`"));
    }
    let (n4, dt) = next("the frame time")?;
    let frame_time = number(path, n4, dt, "Frame Time")?;
    if frame_time <= 0.0 {
        return Err(parse_error(path, format!("line {n4}"), format!("frame time {frame_time} is not positive")));
    }
    let mut motion = Vec::new();
    for (n, t) in toks.by_ref() {
        let k = motion.len();
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() && k < frames * channels => motion.push(v),
            Ok(_) if k >= frames * channels => {
                return Err(parse_error(path, format!("line {n}"), format!("more values than `Frames: {frames}` x {channels} channels")));
            }
            _ => {
                let (frame, c) = (k / channels.max(1), k % channels.max(1));
                let owner = joints.iter().rev().find(|j| !j.channels.is_empty() && j.first_channel <= c).map(|j| j.name.as_str()).unwrap_or("?");
                return Err(parse_error(path, format!("line {n}"), format!("frame {frame}, channel {c} (joint {owner}): {t:?} is not a finite number")));
            }
        }
    }
    if motion.len() != frames * channels {
        let whole = motion.len() / channels.max(1);
        return Err(parse_error(
            path,
            "MOTION",
            format!(
                "`Frames: {frames}` x {channels} channels needs {} values, the file has {} ({whole} whole frames; truncated?)",
                frames * channels,
                motion.len()
            ),
        ));
    }
    if frames == 0 {
        return Err(parse_error(path, "MOTION", "no frames"));
    }
    Ok(Bvh { joints, channels, frames, frame_time, motion })
}

type Mat3 = [[f64; 3]; 3];

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut o = [[0.0; 3]; 3];
    for (i, row) in o.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    o
}

fn apply(a: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

/// The rotation by `deg` degrees about axis 0 (x), 1 (y) or 2 (z).
fn rotation(axis: usize, deg: f64) -> Mat3 {
    let (s, c) = deg.to_radians().sin_cos();
    match axis {
        0 => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        1 => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        _ => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

impl Bvh {
    /// Every joint's (and end site's) position in every frame: `frames x joints` points.
    pub fn positions(&self) -> Vec<[f64; 3]> {
        let jn = self.joints.len();
        let mut out = vec![[0.0; 3]; self.frames * jn];
        let mut rot: Vec<Mat3> = vec![[[0.0; 3]; 3]; jn];
        for f in 0..self.frames {
            let values = &self.motion[f * self.channels..(f + 1) * self.channels];
            for (j, joint) in self.joints.iter().enumerate() {
                let mut t = joint.offset;
                let mut r: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
                for (k, ch) in joint.channels.iter().enumerate() {
                    let v = values[joint.first_channel + k];
                    match *ch {
                        Channel::Position(a) => t[a] += v,
                        Channel::Rotation(a) => r = mul(&r, &rotation(a, v)),
                    }
                }
                let (gr, gt) = match joint.parent {
                    Some(p) => {
                        let pt = out[f * jn + p];
                        let d = apply(&rot[p], &t);
                        (mul(&rot[p], &r), [pt[0] + d[0], pt[1] + d[1], pt[2] + d[2]])
                    }
                    None => (r, t),
                };
                rot[j] = gr;
                out[f * jn + j] = gt;
            }
        }
        out
    }
}

/// The view of `layout` out of a BVH's positions; every layout joint must be a BVH joint.
fn view(path: &Path, bvh: &Bvh, pos: &[[f64; 3]], layout: LayoutId, unit: BvhUnit) -> Result<Sequence> {
    let index: HashMap<&str, usize> = bvh.joints.iter().enumerate().map(|(i, j)| (j.name.as_str(), i)).collect();
    let l = layout.layout();
    let mut cols = Vec::with_capacity(l.num_joints());
    for name in l.names() {
        let i = index.get(name).ok_or_else(|| {
            let some: Vec<&str> = bvh.joints.iter().take(12).map(|j| j.name.as_str()).collect();
            parse_error(
                path,
                "hierarchy",
                format!(
                    "layout {layout} joint {name:?} is not a BVH joint (the file has {}{})",
                    some.join(", "),
                    if bvh.joints.len() > 12 { ", ..." } else { "" }
                ),
            )
        })?;
        cols.push(*i);
    }
    let (stored, factor) = unit.stored();
    let jn = bvh.joints.len();
    let mut coords = Vec::with_capacity(bvh.frames * cols.len() * 3);
    for f in 0..bvh.frames {
        for &i in &cols {
            coords.extend(pos[f * jn + i].iter().map(|&v| (v * factor) as f32));
        }
    }
    Sequence::from_coords(layout, CoordSpace::World { unit: stored }, bvh.frames, coords).map_err(|e| parse_error(path, "data", e))
}

/// Reads one BVH file into its views.
pub fn read_recording(path: &Path, opts: &BvhOptions) -> Result<(BTreeMap<ViewKey, Sequence>, f64)> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let bvh = parse_bvh(path, &text)?;
    let pos = bvh.positions();
    let mut views = BTreeMap::from([(ViewKey::new(Part::Body, 3), view(path, &bvh, &pos, opts.body, opts.unit)?)]);
    for (part, l) in [(Part::LeftHand, opts.left_hand), (Part::RightHand, opts.right_hand)] {
        if let Some(l) = l {
            views.insert(ViewKey::new(part, 3), view(path, &bvh, &pos, l, opts.unit)?);
        }
    }
    Ok((views, bvh.frame_time))
}

/// Imports every `<recording>.bvh` under `input`, streaming each clip to `sink`.
pub fn import_into(input: &Path, opts: &BvhOptions, sink: &mut dyn ClipSink) -> Result<Parsed> {
    if opts.body.layout().kind != LayoutKind::Body {
        return Err(DataError::Import(format!("layout {} is a hand layout, but the body view needs a body layout", opts.body)));
    }
    for l in [opts.left_hand, opts.right_hand].into_iter().flatten() {
        if l.layout().kind != LayoutKind::Hand {
            return Err(DataError::Import(format!("layout {l} is a body layout; the hand layouts need kind = \"hand\"")));
        }
    }
    let mut frame_time: Option<f64> = None;
    let mut read = |path: &Path| -> Result<BTreeMap<ViewKey, Sequence>> {
        let (views, dt) = read_recording(path, opts)?;
        match frame_time {
            None => frame_time = Some(dt),
            Some(first) if ((dt - first) / first).abs() > 1e-3 => {
                return Err(parse_error(path, "Frame Time", format!("{dt} s, the first recording's is {first} s; one frame rate per dataset")));
            }
            Some(_) => {}
        }
        Ok(views)
    };
    let done = import_labelled(input, &opts.labelling, &["bvh"], &mut read, sink)?;
    let hands = [opts.left_hand, opts.right_hand].into_iter().flatten().map(|l| l.to_string()).collect::<Vec<_>>();
    Ok(Parsed {
        name: input.file_name().and_then(|n| n.to_str()).unwrap_or("bvh").to_string(),
        description: format!(
            "BVH motion capture (body {}{}), {}",
            opts.body,
            if hands.is_empty() { String::new() } else { format!(", hands {}", hands.join(" / ")) },
            done.note
        ),
        fps: frame_time.map(|dt| (1.0 / dt) as f32).unwrap_or(30.0),
        classes: done.classes,
        clips: Vec::new(),
        split: SplitRule::PersonRandom,
        errors: done.errors,
    })
}

/// [`import_into`], collecting the clips in memory.
pub fn import(input: &Path, opts: &BvhOptions) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, opts, s))
}
