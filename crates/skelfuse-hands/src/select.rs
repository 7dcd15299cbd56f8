//! The paper's rules for hands found around a body skeleton: crops around the body's wrists,
//! a distance threshold between a hand's wrist and the body's, at most one hand per body wrist
//! (so at most two), filling missing frames from the most recent earlier frame, and moving 3D
//! world landmarks into the body's metric frame.

pub use skelfuse_core::hands_file::{FrameHands, Hand, HandSide, WorldFrame};

/// Body joints a frame's hands are matched to, in pixels of the frame; and, for 3D bodies, the
/// wrists in metres of the body's frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyWrists {
    pub left: Option<[f32; 2]>,
    pub right: Option<[f32; 2]>,
    pub left_3d: Option<[f32; 3]>,
    pub right_3d: Option<[f32; 3]>,
}

/// Distance in pixels between a hand's wrist landmark and a body wrist.
fn dist(h: &Hand, w: [f32; 2]) -> f32 {
    let p = h.landmarks[0];
    ((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2)).sqrt()
}

/// Assigns candidate hands to the body's wrists: every (hand, wrist) pair within `max_dist`
/// pixels, taken nearest first, each hand and each wrist used once. Each kept hand gets the side
/// of the wrist it was assigned to. Without body wrists, the two best-scoring hands are kept
/// with the side the landmark model gave them (one per side).
pub fn assign(candidates: Vec<Hand>, body: Option<&BodyWrists>, max_dist: f32) -> Vec<Hand> {
    let Some(body) = body else {
        let mut c = candidates;
        c.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut out: Vec<Hand> = Vec::new();
        for h in c {
            if !out.iter().any(|o| o.side == h.side) {
                out.push(h);
            }
        }
        out.sort_by_key(|h| h.side);
        return out;
    };
    let wrists: Vec<(HandSide, [f32; 2])> =
        [(HandSide::Left, body.left), (HandSide::Right, body.right)].into_iter().filter_map(|(s, w)| w.map(|w| (s, w))).collect();
    let mut pairs: Vec<(f32, usize, usize)> = Vec::new();
    for (i, h) in candidates.iter().enumerate() {
        for (k, (_, w)) in wrists.iter().enumerate() {
            let d = dist(h, *w);
            if d <= max_dist {
                pairs.push((d, i, k));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut used_hand, mut used_wrist) = (vec![false; candidates.len()], vec![false; wrists.len()]);
    let mut out = Vec::new();
    for (_, i, k) in pairs {
        if used_hand[i] || used_wrist[k] {
            continue;
        }
        used_hand[i] = true;
        used_wrist[k] = true;
        let mut h = candidates[i].clone();
        h.side = wrists[k].0;
        out.push(h);
    }
    out.sort_by_key(|h| h.side);
    out
}

/// Fills each side missing in a frame with that side's hand from the most recent earlier frame
/// that had one (marked `filled`); before a side's first sighting nothing is filled.
pub fn fill_missing(frames: &mut [FrameHands]) {
    let mut last: [Option<Hand>; 2] = [None, None];
    for f in frames.iter_mut() {
        for (k, side) in [HandSide::Left, HandSide::Right].into_iter().enumerate() {
            match f.hands.iter().find(|h| h.side == side) {
                Some(h) => last[k] = Some(Hand { filled: false, ..h.clone() }),
                None => {
                    if let Some(h) = &last[k] {
                        f.hands.push(Hand { filled: true, ..h.clone() });
                    }
                }
            }
        }
        f.hands.sort_by_key(|h| h.side);
    }
}

/// Moves world landmarks (metres, hand-centred) into a 3D body's frame: translated so that the
/// hand's wrist landmark lands on the body's wrist joint. The body's coordinates are given in
/// metres here (convert millimetres with [`mm_to_m`] first); the hand keeps MediaPipe's axes,
/// which for a camera-frame body (x right, y down, z away from the camera) agree with the body's
/// up to the hand model's own depth estimate.
pub fn into_body_frame(world: &[[f32; 3]], body_wrist_m: [f32; 3]) -> Vec<[f32; 3]> {
    let w = world[0];
    world.iter().map(|p| [p[0] - w[0] + body_wrist_m[0], p[1] - w[1] + body_wrist_m[1], p[2] - w[2] + body_wrist_m[2]]).collect()
}

pub fn mm_to_m(p: [f32; 3]) -> [f32; 3] {
    [p[0] / 1000.0, p[1] / 1000.0, p[2] / 1000.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hand(side: HandSide, wrist: [f32; 2], score: f32) -> Hand {
        let mut landmarks = vec![[0.0; 3]; 21];
        landmarks[0] = [wrist[0], wrist[1], 0.0];
        Hand { side, score, landmarks, world: vec![[0.01, 0.02, 0.03]; 21], filled: false }
    }

    #[test]
    fn hands_go_to_the_nearest_free_wrist_within_the_threshold() {
        let body = BodyWrists { left: Some([100.0, 100.0]), right: Some([300.0, 100.0]), ..Default::default() };
        // The model's sides are ignored where a body is given: position decides.
        let c = vec![
            hand(HandSide::Left, [295.0, 100.0], 0.9),
            hand(HandSide::Left, [110.0, 100.0], 0.8),
            hand(HandSide::Right, [305.0, 100.0], 0.99),
            hand(HandSide::Right, [500.0, 500.0], 1.0),
        ];
        let out = assign(c, Some(&body), 50.0);
        assert_eq!(out.len(), 2);
        assert_eq!((out[0].side, out[0].landmarks[0][0]), (HandSide::Left, 110.0));
        // Two hands near the right wrist: the nearer one (305 is 5 px away as is 295; ties keep
        // the first candidate) wins, the other is dropped.
        assert_eq!(out[1].side, HandSide::Right);
        assert_eq!(out[1].landmarks[0][0], 295.0);
        // Beyond the threshold nothing is kept.
        assert!(assign(vec![hand(HandSide::Left, [200.0, 100.0], 0.9)], Some(&body), 50.0).is_empty());
        // A missing body wrist takes no hand.
        let one = BodyWrists { left: Some([100.0, 100.0]), ..Default::default() };
        assert_eq!(assign(vec![hand(HandSide::Right, [300.0, 100.0], 0.9)], Some(&one), 50.0).len(), 0);
    }

    #[test]
    fn without_a_body_the_best_hand_of_each_side_is_kept() {
        let c = vec![hand(HandSide::Right, [0.0, 0.0], 0.6), hand(HandSide::Right, [9.0, 0.0], 0.9), hand(HandSide::Left, [5.0, 0.0], 0.7)];
        let out = assign(c, None, 0.0);
        assert_eq!(out.iter().map(|h| (h.side, h.score)).collect::<Vec<_>>(), vec![(HandSide::Left, 0.7), (HandSide::Right, 0.9)]);
    }

    #[test]
    fn missing_frames_take_the_most_recent_earlier_hand() {
        let f = |name: &str, hands: Vec<Hand>| FrameHands { frame: name.into(), number: None, width: 0, height: 0, world_frame: WorldFrame::Hand, hands };
        let mut frames = vec![
            f("0", vec![]),
            f("1", vec![hand(HandSide::Left, [1.0, 0.0], 0.9)]),
            f("2", vec![hand(HandSide::Right, [2.0, 0.0], 0.8)]),
            f("3", vec![hand(HandSide::Left, [3.0, 0.0], 0.7)]),
            f("4", vec![]),
        ];
        fill_missing(&mut frames);
        assert!(frames[0].hands.is_empty(), "nothing before the first sighting");
        let sig = |f: &FrameHands| f.hands.iter().map(|h| (h.side, h.landmarks[0][0], h.filled)).collect::<Vec<_>>();
        assert_eq!(sig(&frames[1]), vec![(HandSide::Left, 1.0, false)]);
        assert_eq!(sig(&frames[2]), vec![(HandSide::Left, 1.0, true), (HandSide::Right, 2.0, false)]);
        assert_eq!(sig(&frames[3]), vec![(HandSide::Left, 3.0, false), (HandSide::Right, 2.0, true)]);
        assert_eq!(sig(&frames[4]), vec![(HandSide::Left, 3.0, true), (HandSide::Right, 2.0, true)]);
    }

    #[test]
    fn world_landmarks_land_on_the_body_wrist() {
        let world = vec![[0.01, 0.02, 0.03], [0.05, 0.02, 0.03]];
        let out = into_body_frame(&world, mm_to_m([100.0, -200.0, 1500.0]));
        assert_eq!(out[0], [0.1, -0.2, 1.5]);
        assert!((out[1][0] - 0.14).abs() < 1e-6);
    }
}
