//! The synthetic assembly dataset, skelfuse's built-in default.
//!
//! A worker stands behind a workbench facing an Azure Kinect. Each clip gives:
//! - the body as Azure Kinect Body Tracking 32 joints, 3D in millimetres with camera origin
//!   (x right, y down, z forward), plus its 2D projection through colour-camera intrinsics;
//! - both hands as MediaPipe Hand 21 joints, 3D in metres centred on the hand (camera-aligned
//!   axes, as MediaPipe's world landmarks) and 2D in image pixels.
//!
//! Classes are designed so that some are separable only by finger motion (`screw`,
//! `hold_part`, `attach_small_part` share one arm and trunk motion) and some only by arm or
//! trunk motion (`reach_shelf`, `pick_from_bin`, `hand_over` share one finger motion).
//! Persons differ in bone lengths, hand size, speed and handedness; clips get sensor noise and
//! runs of frames in which a hand is occluded (missing). Everything is deterministic from the
//! seed: each clip draws from its own generator seeded by (seed, person, class, index).

use crate::error::{CoreError, Result};
use crate::geometry::{project, project_point, Intrinsics};
use crate::layout::{LayoutId, Side};
use crate::sequence::{CoordSpace, LengthUnit, Sequence};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f32::consts::PI;

/// Class names of the synthetic dataset, in label order.
/// The classes that share one arm and trunk motion and differ only in the fingers.
pub const FINGER_ONLY_CLASSES: [&str; 3] = ["screw", "hold_part", "attach_small_part"];

pub const CLASSES: [&str; 8] = ["screw", "hold_part", "attach_small_part", "reach_shelf", "pick_from_bin", "hand_over", "push_part", "idle"];

/// Settings of the synthetic dataset.
#[derive(Debug, Clone)]
pub struct SynthConfig {
    pub seed: u64,
    /// Number of persons (at least 3, so that train, val and test each get one).
    pub persons: usize,
    pub clips_per_class: usize,
    /// Continuous recordings per person: every class once in a shuffled order, with short
    /// transitions (the background) between them.
    pub recordings_per_person: usize,
    pub fps: f32,
    pub intrinsics: Intrinsics,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self { seed: 0, persons: 8, clips_per_class: 6, recordings_per_person: 2, fps: 30.0, intrinsics: Intrinsics::azure_kinect_color_1080p() }
    }
}

/// A person's fixed traits.
#[derive(Debug, Clone)]
pub struct Person {
    pub id: String,
    pub body_scale: f32,
    pub hand_scale: f32,
    pub speed: f32,
    pub dominant: Side,
}

/// One synthetic clip with every view the dataset stores.
#[derive(Debug, Clone)]
pub struct SynthClip {
    pub id: String,
    pub label: usize,
    pub person: String,
    /// Azure Kinect 32, camera frame, mm.
    pub body_3d: Sequence,
    /// Azure Kinect 32, colour image pixels.
    pub body_2d: Sequence,
    /// MediaPipe Hand 21, hand-centred, m.
    pub left_3d: Sequence,
    pub right_3d: Sequence,
    /// MediaPipe Hand 21, colour image pixels.
    pub left_2d: Sequence,
    pub right_2d: Sequence,
}

/// One synthetic continuous recording: the views as a clip's (its `label` 0) and a label per
/// frame (`None`: a transition between actions, the background).
#[derive(Debug, Clone)]
pub struct SynthRecording {
    pub seq: SynthClip,
    pub labels: Vec<Option<usize>>,
}

#[derive(Debug, Clone)]
pub struct SynthOutput {
    pub persons: Vec<Person>,
    pub clips: Vec<SynthClip>,
    pub recordings: Vec<SynthRecording>,
}

/// Generates the dataset.
pub fn generate(cfg: &SynthConfig) -> Result<SynthOutput> {
    if cfg.persons < 3 {
        return Err(CoreError::Config(format!("{} persons are below 3 (train, val and test need one each)", cfg.persons)));
    }
    if cfg.clips_per_class == 0 {
        return Err(CoreError::Config("clips per class must be at least 1".into()));
    }
    let persons: Vec<Person> = (0..cfg.persons)
        .map(|p| {
            let mut rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed, 0x5045_5253, p as u64, 0));
            Person {
                id: format!("P{:02}", p + 1),
                body_scale: rng.random_range(0.88..1.12),
                hand_scale: rng.random_range(0.88..1.12),
                speed: rng.random_range(0.75..1.35),
                // Alternate habits so that every split tends to see both.
                dominant: if rng.random_bool(0.3) { Side::Left } else { Side::Right },
            }
        })
        .collect();
    let mut clips = Vec::with_capacity(cfg.persons * CLASSES.len() * cfg.clips_per_class);
    for (pi, person) in persons.iter().enumerate() {
        for label in 0..CLASSES.len() {
            for k in 0..cfg.clips_per_class {
                let mut rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed, pi as u64, label as u64, k as u64));
                let id = format!("{}_{}_{:02}", person.id, CLASSES[label], k + 1);
                clips.push(make_clip(id, label, person, cfg, &mut rng)?);
            }
        }
    }
    let mut recordings = Vec::with_capacity(cfg.persons * cfg.recordings_per_person);
    for (pi, person) in persons.iter().enumerate() {
        for k in 0..cfg.recordings_per_person {
            let mut rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed, 0x5245_434f_5244, pi as u64, k as u64));
            recordings.push(make_recording(format!("{}_rec{:02}", person.id, k + 1), person, cfg, &mut rng)?);
        }
    }
    Ok(SynthOutput { persons, clips, recordings })
}

/// SplitMix64-style mixing of the seed with clip coordinates.
fn mix(seed: u64, a: u64, b: u64, c: u64) -> u64 {
    let mut z = seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ c.wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

type V3 = [f32; 3];
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn mul(a: V3, s: f32) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: V3) -> V3 {
    let n = dot(a, a).sqrt().max(1e-9);
    mul(a, 1.0 / n)
}
/// `a*x + b*y + c*z` of three basis vectors.
fn comb(x: V3, a: f32, y: V3, b: f32, z: V3, c: f32) -> V3 {
    add(add(mul(x, a), mul(y, b)), mul(z, c))
}

/// A smooth single bump over clip progress `tau` in [0, 1], 0 outside `[start, end]`.
fn bump(tau: f32, start: f32, end: f32) -> f32 {
    if tau <= start || tau >= end {
        0.0
    } else {
        (PI * (tau - start) / (end - start)).sin().powi(2)
    }
}

/// Per-frame pose of the synthetic worker, in the person's frame.
#[derive(Debug, Clone, Copy, Default)]
struct Pose {
    pitch: f32,
    yaw: f32,
    sway: V3,
    /// Wrist targets relative to the chest: (forward, up, outward) in mm, per side.
    wrist: [V3; 2],
    /// Finger curls per side: thumb, index, middle, ring, pinky in [0, 1].
    curl: [[f32; 5]; 2],
}

const BENCH: V3 = [330.0, -260.0, 140.0];
const REST: V3 = [330.0, -280.0, 200.0];

fn side_index(s: Side) -> usize {
    match s {
        Side::Left => 0,
        Side::Right => 1,
    }
}

/// Clip-level random parameters of a class's motion.
struct Motion {
    label: usize,
    freq: f32,
    phase: f32,
    amp: f32,
    start: f32,
    end: f32,
    reach: V3,
    dominant: usize,
}

fn pose_at(m: &Motion, t: f32, tau: f32) -> Pose {
    let (d, o) = (m.dominant, 1 - m.dominant);
    let w = 2.0 * PI * m.freq * t + m.phase;
    let slow = 2.0 * PI * 0.3 * t + m.phase;
    let mut p = Pose { sway: [8.0 * slow.sin(), 0.0, 5.0 * (0.7 * slow).cos()], ..Pose::default() };
    let hold = [0.55, 0.7, 0.75, 0.75, 0.75];
    p.wrist = [BENCH, BENCH];
    p.curl = [hold, hold];
    let b = bump(tau, m.start, m.end);
    // One grasp at the motion's peak, shared by the arm-only classes.
    let grasp = {
        let c = 0.15 + 0.6 * b;
        [c * 0.8, c, c, c, c]
    };
    match CLASSES[m.label] {
        "screw" => {
            // Thumb and index twist a small screw in antiphase; the arm stays put.
            let s = w.sin() * 0.22 * m.amp;
            p.curl[d] = [0.55 + s, 0.55 - s, 0.85, 0.85, 0.85];
        }
        "hold_part" => {}
        "attach_small_part" => {
            // Pinch, place, release: thumb and index open and close together, widely.
            let s = 0.5 - 0.5 * w.cos();
            p.curl[d] = [0.1 + 0.6 * s * m.amp, 0.1 + 0.7 * s * m.amp, 0.3, 0.3, 0.3];
        }
        "reach_shelf" => {
            p.wrist[d] = lerp(BENCH, m.reach, b);
            p.curl[d] = grasp;
        }
        "pick_from_bin" => {
            p.pitch = 0.55 * m.amp * b;
            p.wrist[d] = lerp(BENCH, m.reach, b);
            p.curl[d] = grasp;
        }
        "hand_over" => {
            p.yaw = 0.55 * m.amp * b * if d == 1 { -1.0 } else { 1.0 };
            p.wrist[d] = lerp(BENCH, m.reach, b);
            p.curl[d] = grasp;
        }
        "push_part" => {
            let s = (0.5 - 0.5 * w.cos()) * m.amp;
            p.wrist = [add(BENCH, [230.0 * s, 40.0 * s, -40.0 * s]); 2];
            p.curl = [[0.1, 0.1, 0.1, 0.1, 0.1]; 2];
            p.pitch = 0.12 * s;
        }
        "idle" => {
            p.wrist = [add(REST, [-220.0, -330.0, 30.0]); 2];
            p.wrist[d][1] += 15.0 * w.sin();
            p.curl = [[0.3, 0.3, 0.35, 0.35, 0.4]; 2];
        }
        other => unreachable!("class {other} has no motion"),
    }
    if CLASSES[m.label] != "push_part" && CLASSES[m.label] != "idle" {
        p.wrist[o] = REST;
        p.curl[o] = hold;
    }
    p
}

fn lerp(a: V3, b: V3, s: f32) -> V3 {
    add(mul(a, 1.0 - s), mul(b, s))
}

/// Shoulder-elbow-wrist two-bone IK: the elbow for a wrist target, bending toward `pole`.
fn two_bone(shoulder: V3, target: V3, upper: f32, fore: f32, pole: V3) -> (V3, V3) {
    let to = sub(target, shoulder);
    let dist = dot(to, to).sqrt().clamp((upper - fore).abs() + 1.0, upper + fore - 1.0);
    let dir = norm(to);
    let wrist = add(shoulder, mul(dir, dist));
    let cos_a = ((upper * upper + dist * dist - fore * fore) / (2.0 * upper * dist)).clamp(-1.0, 1.0);
    let sin_a = (1.0 - cos_a * cos_a).sqrt();
    let pole = norm(sub(pole, mul(dir, dot(pole, dir))));
    let elbow = add(shoulder, mul(add(mul(dir, cos_a), mul(pole, sin_a)), upper));
    (elbow, wrist)
}

/// The 21 MediaPipe hand joints in metres around the wrist at the origin, in camera axes:
/// `a` points from the wrist to the fingers, `n` out of the back of the hand, `s` toward the thumb.
fn hand_joints(a: V3, n: V3, s: V3, curl: &[f32; 5], scale: f32) -> [V3; 21] {
    let mut out = [[0.0; 3]; 21];
    let finger = |base: V3, lens: [f32; 3], c: f32, out: &mut [V3]| {
        let flex = [1.5 * c, 1.7 * c, 1.2 * c];
        let mut pos = base;
        out[0] = pos;
        let mut angle = 0.0;
        for k in 0..3 {
            angle += flex[k];
            let dir = add(mul(a, angle.cos()), mul(n, -angle.sin()));
            pos = add(pos, mul(dir, lens[k] * scale));
            out[k + 1] = pos;
        }
    };
    // MCP positions, then phalanx lengths, for index, middle, ring, pinky.
    let mcp = [(0.092, 0.026), (0.096, 0.004), (0.090, -0.016), (0.081, -0.034)];
    let lens = [[0.040, 0.025, 0.022], [0.045, 0.028, 0.024], [0.042, 0.026, 0.023], [0.033, 0.020, 0.020]];
    for f in 0..4 {
        let base = mul(add(mul(a, mcp[f].0), mul(s, mcp[f].1)), scale);
        finger(base, lens[f], curl[f + 1], &mut out[5 + 4 * f..9 + 4 * f]);
    }
    // Thumb: CMC near the wrist, pointing outward toward the thumb side, curling across the palm.
    let cmc = mul(add(mul(a, 0.028), mul(s, 0.022)), scale);
    out[1] = cmc;
    let open = norm(comb(a, 0.55, s, 0.8, n, -0.25));
    let closed = norm(comb(a, 0.75, s, -0.25, n, -0.6));
    let mut pos = cmc;
    for (k, len) in [0.040, 0.032, 0.028].into_iter().enumerate() {
        let c = (curl[0] * (0.6 + 0.25 * k as f32)).clamp(0.0, 1.0);
        let dir = norm(lerp(open, closed, c));
        pos = add(pos, mul(dir, len * scale));
        out[2 + k] = pos;
    }
    out
}

fn gauss(rng: &mut ChaCha8Rng, sd: f32) -> f32 {
    Normal::new(0.0f32, sd).expect("finite sd").sample(rng)
}

/// One action instance's length in frames and its motion.
fn draw_motion(label: usize, person: &Person, rng: &mut ChaCha8Rng) -> (usize, Motion) {
    let frames = ((rng.random_range(55.0..85.0) / person.speed) as usize).max(24);
    let dominant = side_index(person.dominant);
    let outward_reach: V3 = match CLASSES[label] {
        "reach_shelf" => [rng.random_range(380.0..480.0), rng.random_range(330.0..460.0), rng.random_range(150.0..280.0)],
        "pick_from_bin" => [rng.random_range(250.0..380.0), rng.random_range(-620.0..-520.0), rng.random_range(220.0..330.0)],
        "hand_over" => [rng.random_range(150.0..260.0), rng.random_range(-150.0..-60.0), rng.random_range(480.0..580.0)],
        _ => BENCH,
    };
    let start = rng.random_range(0.05..0.2);
    let motion = Motion {
        label,
        freq: person.speed * rng.random_range(0.8..1.3) * if CLASSES[label] == "screw" { 2.0 } else { 0.8 },
        phase: rng.random_range(0.0..2.0 * PI),
        amp: rng.random_range(0.8..1.15),
        start,
        end: (start + rng.random_range(0.6..0.75)).min(0.98),
        reach: outward_reach,
        dominant,
    };
    (frames, motion)
}

/// The poses of one action instance, frame by frame.
fn action_poses(motion: &Motion, frames: usize, fps: f32) -> Vec<Pose> {
    (0..frames).map(|t| pose_at(motion, t as f32 / fps, t as f32 / (frames - 1) as f32)).collect()
}

/// Where the worker stands: pelvis position (mm) and yaw.
fn draw_stance(rng: &mut ChaCha8Rng) -> (V3, f32) {
    let pelvis0: V3 = [rng.random_range(-200.0..200.0), rng.random_range(250.0..380.0), rng.random_range(1800.0..2400.0)];
    let yaw0 = rng.random_range(-0.15..0.15f32);
    (pelvis0, yaw0)
}

/// Occluded runs of frames per hand, [left, right]: up to `max_runs - 1` runs each.
fn draw_occlusion(frames: usize, max_runs: usize, rng: &mut ChaCha8Rng) -> [Vec<bool>; 2] {
    let mut hand_present = [vec![true; frames], vec![true; frames]];
    for present in hand_present.iter_mut() {
        for _ in 0..rng.random_range(0..max_runs) {
            let len = rng.random_range(3..20).min(frames);
            let at = rng.random_range(0..=frames - len);
            present[at..at + len].iter_mut().for_each(|p| *p = false);
        }
    }
    hand_present
}

fn make_clip(id: String, label: usize, person: &Person, cfg: &SynthConfig, rng: &mut ChaCha8Rng) -> Result<SynthClip> {
    let (frames, motion) = draw_motion(label, person, rng);
    let (pelvis0, yaw0) = draw_stance(rng);
    let hand_present = draw_occlusion(frames, 4, rng);
    let poses = action_poses(&motion, frames, cfg.fps);
    render(id, label, person, cfg, &poses, pelvis0, yaw0, &hand_present, rng)
}

/// A recording: every class once in a shuffled order, each an action instance as a clip's,
/// joined by transitions of 8 to 24 frames (scaled by the person's speed) in which the pose
/// blends from one action's last pose to the next one's first, held for a few frames at the
/// start and end; the transitions and the lead-in and lead-out are the background.
fn make_recording(id: String, person: &Person, cfg: &SynthConfig, rng: &mut ChaCha8Rng) -> Result<SynthRecording> {
    let mut order: Vec<usize> = (0..CLASSES.len()).collect();
    rand::seq::SliceRandom::shuffle(order.as_mut_slice(), rng);
    let (pelvis0, yaw0) = draw_stance(rng);
    let mut poses: Vec<Pose> = Vec::new();
    let mut labels: Vec<Option<usize>> = Vec::new();
    let gap = |rng: &mut ChaCha8Rng| ((rng.random_range(8.0..24.0) / person.speed) as usize).max(4);
    for (n, &label) in order.iter().enumerate() {
        let (frames, motion) = draw_motion(label, person, rng);
        let action = action_poses(&motion, frames, cfg.fps);
        let len = gap(rng);
        match poses.last().copied() {
            None => (0..len).for_each(|_| poses.push(action[0])),
            Some(from) => (0..len).for_each(|t| {
                let x = (t + 1) as f32 / (len + 1) as f32;
                poses.push(blend(&from, &action[0], x * x * (3.0 - 2.0 * x)));
            }),
        }
        labels.extend(std::iter::repeat_n(None, len));
        poses.extend_from_slice(&action);
        labels.extend(std::iter::repeat_n(Some(label), frames));
        if n + 1 == order.len() {
            let last = action[frames - 1];
            let len = gap(rng);
            (0..len).for_each(|_| poses.push(last));
            labels.extend(std::iter::repeat_n(None, len));
        }
    }
    let frames = poses.len();
    let hand_present = draw_occlusion(frames, 2 + frames / 150, rng);
    let seq = render(id, 0, person, cfg, &poses, pelvis0, yaw0, &hand_present, rng)?;
    Ok(SynthRecording { seq, labels })
}

/// `a` and `b` mixed: `(1 - x) a + x b`, field by field.
fn blend(a: &Pose, b: &Pose, x: f32) -> Pose {
    let f = |p: f32, q: f32| p + (q - p) * x;
    let mut out = *a;
    out.pitch = f(a.pitch, b.pitch);
    out.yaw = f(a.yaw, b.yaw);
    out.sway = lerp(a.sway, b.sway, x);
    for s in 0..2 {
        out.wrist[s] = lerp(a.wrist[s], b.wrist[s], x);
        for k in 0..5 {
            out.curl[s][k] = f(a.curl[s][k], b.curl[s][k]);
        }
    }
    out
}

/// Every view of the worker in the poses `poses`, standing at `pelvis0` turned by `yaw0`, with
/// sensor noise and the hands missing where `hand_present` says.
#[allow(clippy::too_many_arguments)]
fn render(
    id: String,
    label: usize,
    person: &Person,
    cfg: &SynthConfig,
    poses: &[Pose],
    pelvis0: V3,
    yaw0: f32,
    hand_present: &[Vec<bool>; 2],
    rng: &mut ChaCha8Rng,
) -> Result<SynthClip> {
    let frames = poses.len();
    let s = person.body_scale;
    let body_sd = 9.0;
    let hand_sd = 0.002;
    let pix_sd = 1.5;

    let mut body = Vec::with_capacity(frames * 32 * 3);
    let mut hands3 = [Vec::new(), Vec::new()];
    let mut hands2 = [Vec::new(), Vec::new()];
    let mut hconf = [Vec::new(), Vec::new()];
    let k = &cfg.intrinsics;
    for (t, pose) in poses.iter().enumerate() {
        // Person frame in camera axes: forward toward the camera, up, and the person's left.
        let yaw = yaw0 + pose.yaw;
        let up0: V3 = [0.0, -1.0, 0.0];
        let fwd: V3 = [yaw.sin(), 0.0, -yaw.cos()];
        let left = cross(fwd, up0); // facing the camera, the person's left is +x
        let trunk_up = norm(add(mul(up0, pose.pitch.cos()), mul(fwd, pose.pitch.sin())));
        let pelvis = add(pelvis0, pose.sway);
        let mut j = [[0.0f32; 3]; 32];
        j[0] = pelvis;
        j[1] = add(j[0], mul(trunk_up, 200.0 * s));
        j[2] = add(j[1], mul(trunk_up, 180.0 * s));
        j[3] = add(j[2], mul(trunk_up, 200.0 * s));
        j[26] = add(j[3], mul(trunk_up, 110.0 * s));
        j[27] = add(j[26], comb(fwd, 90.0 * s, trunk_up, -20.0 * s, left, 0.0));
        for (side, sign) in [(Side::Left, 1.0f32), (Side::Right, -1.0)] {
            let (clav, sho, elb, wri, hand, tip, thumb, hip, knee, ankle, foot, eye, ear) = match side {
                Side::Left => (4, 5, 6, 7, 8, 9, 10, 18, 19, 20, 21, 28, 29),
                Side::Right => (11, 12, 13, 14, 15, 16, 17, 22, 23, 24, 25, 30, 31),
            };
            let out = mul(left, sign);
            j[eye] = add(j[26], comb(fwd, 75.0 * s, trunk_up, 30.0 * s, out, 32.0 * s));
            j[ear] = add(j[26], comb(fwd, 10.0 * s, trunk_up, 20.0 * s, out, 75.0 * s));
            j[clav] = add(j[2], comb(trunk_up, 150.0 * s, out, 40.0 * s, fwd, 0.0));
            j[sho] = add(j[clav], mul(out, 150.0 * s));
            let target = pose.wrist[side_index(side)];
            let chest = j[2];
            let target = add(chest, comb(fwd, target[0] * s, up0, target[1] * s, out, target[2] * s));
            let pole = add(mul(up0, -1.0), mul(out, 0.6));
            let (e, w) = two_bone(j[sho], target, 290.0 * s, 260.0 * s, pole);
            j[elb] = e;
            j[wri] = w;
            let a = norm(sub(w, e));
            let palm_down = norm(sub(mul(up0, 1.0), mul(a, dot(up0, a)))); // back of the hand, upward
            let medial = norm(cross(palm_down, a));
            let medial = if dot(medial, out) > 0.0 { mul(medial, -1.0) } else { medial };
            j[hand] = add(w, mul(a, 80.0 * s));
            j[tip] = add(w, mul(a, 170.0 * s));
            j[thumb] = add(w, add(mul(a, 40.0 * s), mul(medial, 50.0 * s)));
            j[hip] = add(j[0], mul(out, 95.0 * s));
            j[knee] = add(j[hip], mul(up0, -430.0 * s));
            j[ankle] = add(j[knee], mul(up0, -410.0 * s));
            j[foot] = add(j[ankle], comb(fwd, 130.0 * s, up0, -40.0 * s, out, 10.0 * s));

            // The hand: MediaPipe joints around the wrist, with its own sensor noise.
            let si = side_index(side);
            let hj = hand_joints(a, palm_down, medial, &pose.curl[si], person.hand_scale);
            let present = hand_present[si][t];
            let centre = mul(hj.iter().fold([0.0; 3], |acc, p| add(acc, *p)), 1.0 / 21.0);
            for p in hj.iter() {
                let local = sub(*p, centre);
                let noisy = [local[0] + gauss(rng, hand_sd), local[1] + gauss(rng, hand_sd), local[2] + gauss(rng, hand_sd)];
                // Image position of the joint: body wrist plus the hand offset, in mm.
                let cam = add(w, mul(*p, 1000.0));
                let uv = project_point(cam, k).unwrap_or([0.0, 0.0]);
                let uv = [uv[0] + gauss(rng, pix_sd), uv[1] + gauss(rng, pix_sd)];
                if present {
                    hands3[si].extend(noisy);
                    hands2[si].extend(uv);
                } else {
                    hands3[si].extend([0.0; 3]);
                    hands2[si].extend([0.0; 2]);
                }
                hconf[si].push(if present { 1.0 } else { 0.0 });
            }
        }
        for p in j.iter() {
            body.extend([p[0] + gauss(rng, body_sd), p[1] + gauss(rng, body_sd), p[2] + gauss(rng, body_sd)]);
        }
    }
    let mm = CoordSpace::Camera { unit: LengthUnit::Mm };
    let body_3d = Sequence::from_coords(LayoutId::AzureKinect32, mm, frames, body)?;
    let body_2d = project(&body_3d, k, None)?;
    let hand_space = CoordSpace::HandCentred { unit: LengthUnit::M };
    let pix = CoordSpace::ImagePixels { width: k.width, height: k.height };
    let [h3l, h3r] = hands3;
    let [h2l, h2r] = hands2;
    let [cl, cr] = hconf;
    let mp = LayoutId::MediaPipeHand21;
    Ok(SynthClip {
        id,
        label,
        person: person.id.clone(),
        body_3d,
        body_2d,
        left_3d: Sequence::new(mp, hand_space, frames, h3l, cl.clone())?,
        right_3d: Sequence::new(mp, hand_space, frames, h3r, cr.clone())?,
        left_2d: Sequence::new(mp, pix, frames, h2l, cl)?,
        right_2d: Sequence::new(mp, pix, frames, h2r, cr)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> SynthConfig {
        SynthConfig { seed: 7, persons: 3, clips_per_class: 1, ..SynthConfig::default() }
    }

    #[test]
    fn deterministic_from_the_seed() {
        let a = generate(&small()).unwrap();
        let b = generate(&small()).unwrap();
        assert_eq!(a.clips.len(), 3 * CLASSES.len());
        for (x, y) in a.clips.iter().zip(&b.clips) {
            assert_eq!(x.body_3d, y.body_3d);
            assert_eq!(x.right_2d, y.right_2d);
        }
        let c = generate(&SynthConfig { seed: 8, ..small() }).unwrap();
        assert_ne!(a.clips[0].body_3d, c.clips[0].body_3d);
    }

    #[test]
    fn bodies_are_plausible_and_hands_sit_on_the_wrists() {
        let out = generate(&small()).unwrap();
        for clip in &out.clips {
            let b = &clip.body_3d;
            for t in 0..b.frames() {
                // Head above pelvis (y down), everything in front of the camera.
                assert!(b.joint(t, 26)[1] < b.joint(t, 0)[1] - 400.0, "{}", clip.id);
                assert!((0..32).all(|j| b.joint(t, j)[2] > 1000.0));
                // Forearm length is kept by the IK (up to sensor noise).
                let d = sub([b.joint(t, 14)[0], b.joint(t, 14)[1], b.joint(t, 14)[2]], [b.joint(t, 13)[0], b.joint(t, 13)[1], b.joint(t, 13)[2]]);
                let len = dot(d, d).sqrt();
                assert!((180.0..340.0).contains(&len), "{} forearm {len}", clip.id);
                // 2D hand wrist near the projected body wrist.
                if clip.right_2d.is_present(t, 0) {
                    let hw = clip.right_2d.joint(t, 0);
                    let bw = clip.body_2d.joint(t, 14);
                    let dist = ((hw[0] - bw[0]).powi(2) + (hw[1] - bw[1]).powi(2)).sqrt();
                    assert!(dist < 40.0, "{} hand wrist {dist}px from body wrist", clip.id);
                }
            }
        }
    }

    #[test]
    fn recordings_hold_every_class_once_between_background_transitions() {
        let cfg = small();
        let out = generate(&cfg).unwrap();
        assert_eq!(out.recordings.len(), cfg.persons * cfg.recordings_per_person);
        for r in &out.recordings {
            assert_eq!(r.labels.len(), r.seq.body_3d.frames());
            assert_eq!(r.seq.right_2d.frames(), r.labels.len());
            // Runs: background, action, background, ..., action, background.
            let mut runs: Vec<Option<usize>> = Vec::new();
            for &l in &r.labels {
                if runs.last() != Some(&l) {
                    runs.push(l);
                }
            }
            assert_eq!(runs.len(), 2 * CLASSES.len() + 1, "{}", r.seq.id);
            let mut actions: Vec<usize> = runs.iter().filter_map(|l| *l).collect();
            assert!(runs.iter().step_by(2).all(|l| l.is_none()));
            actions.sort();
            assert_eq!(actions, (0..CLASSES.len()).collect::<Vec<_>>());
        }
        // Deterministic from the seed, and the two recordings of a person differ.
        let again = generate(&cfg).unwrap();
        assert_eq!(out.recordings[0].seq.body_3d, again.recordings[0].seq.body_3d);
        assert_eq!(out.recordings[0].labels, again.recordings[0].labels);
        assert_ne!(out.recordings[0].labels, out.recordings[1].labels);
    }

    #[test]
    fn hands_go_missing_in_runs() {
        let out = generate(&SynthConfig { persons: 3, clips_per_class: 3, ..small() }).unwrap();
        let missing: usize = out.clips.iter().map(|c| c.left_2d.frames() - c.left_2d.present_frames()).sum();
        assert!(missing > 0, "some hand frames are occluded");
        for c in &out.clips {
            assert_eq!(c.left_2d.conf(), c.left_3d.conf(), "2D and 3D hands are lost together");
        }
    }

    #[test]
    fn finger_only_classes_differ_in_the_fingers() {
        // Mean spread of the dominant hand's index-tip height over a clip: screw and attach move
        // the fingers, hold does not.
        let out = generate(&SynthConfig { persons: 3, clips_per_class: 2, ..small() }).unwrap();
        let spread = |label: usize| -> f32 {
            let mut total = 0.0;
            let mut n = 0;
            for c in out.clips.iter().filter(|c| c.label == label) {
                let h = if out.persons.iter().find(|p| p.id == c.person).unwrap().dominant == Side::Left { &c.left_3d } else { &c.right_3d };
                let ys: Vec<f32> = (0..h.frames()).filter(|&t| h.is_present(t, 8)).map(|t| h.joint(t, 8)[1] - h.joint(t, 0)[1]).collect();
                let lo = ys.iter().copied().fold(f32::INFINITY, f32::min);
                let hi = ys.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                total += hi - lo;
                n += 1;
            }
            total / n as f32
        };
        assert!(spread(2) > 2.0 * spread(1), "attach {} vs hold {}", spread(2), spread(1));
    }
}
