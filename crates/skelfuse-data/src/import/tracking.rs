//! Following one person through a clip of a multi-person 2D format (OpenPose, IKEA ASM).
//!
//! The clip's person is chosen in the first frame that has a candidate by a [`PersonRule`],
//! then followed frame to frame: in each next frame, the candidate nearest the last matched
//! skeleton (mean distance over the keypoints present in both) is the person, if that distance
//! is at most half the last skeleton's bounding-box diagonal (at least 20 px), widened by a
//! tenth for every frame since the last match; otherwise nobody matches and the frame is
//! missing for the clip.

use std::fmt;
use std::str::FromStr;

/// How a clip's person is chosen in its first frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PersonRule {
    /// The most complete and confident skeleton: the largest sum of keypoint scores.
    Confident,
    /// As IKEA ASM's authors do: of the people whose box is larger than 20000 px², the one whose
    /// box centre is nearest the image centre.
    Central,
}

impl PersonRule {
    pub const NAMES: [&'static str; 2] = ["confident", "central"];
}

impl FromStr for PersonRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "confident" => Ok(PersonRule::Confident),
            "central" => Ok(PersonRule::Central),
            _ => Err(format!("unknown person rule {s:?}; use {}", PersonRule::NAMES.join(" or "))),
        }
    }
}

impl fmt::Display for PersonRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            PersonRule::Confident => "confident",
            PersonRule::Central => "central",
        })
    }
}

/// A detected person: flat `x, y, score` keypoint triples (score > 0: present) and, where the
/// format gives one, its box `x1, y1, x2, y2`.
#[derive(Debug, Clone, Copy)]
pub struct Candidate<'a> {
    pub triples: &'a [f32],
    pub bbox: Option<[f32; 4]>,
}

/// Smallest box an IKEA-style central person needs, px².
pub const MIN_CENTRAL_AREA: f32 = 20000.0;

fn present(triples: &[f32]) -> impl Iterator<Item = (usize, f32, f32)> + '_ {
    triples.chunks_exact(3).enumerate().filter(|(_, t)| t[2] > 0.0 && t[0].is_finite() && t[1].is_finite()).map(|(j, t)| (j, t[0], t[1]))
}

/// The box of the present keypoints.
fn keypoint_box(triples: &[f32]) -> Option<[f32; 4]> {
    let mut b: Option<[f32; 4]> = None;
    for (_, x, y) in present(triples) {
        let v = b.get_or_insert([x, y, x, y]);
        *v = [v[0].min(x), v[1].min(y), v[2].max(x), v[3].max(y)];
    }
    b
}

fn choose(cands: &[Candidate], rule: PersonRule, image: (u32, u32)) -> Option<usize> {
    match rule {
        PersonRule::Confident => {
            let score = |c: &Candidate| present(c.triples).map(|(j, _, _)| c.triples[j * 3 + 2]).sum::<f32>();
            (0..cands.len()).filter(|&i| score(&cands[i]) > 0.0).max_by(|&a, &b| score(&cands[a]).total_cmp(&score(&cands[b])))
        }
        PersonRule::Central => {
            let (cx, cy) = (image.0 as f32 / 2.0, image.1 as f32 / 2.0);
            let mut best: Option<(f32, usize)> = None;
            for (i, c) in cands.iter().enumerate() {
                let Some([x1, y1, x2, y2]) = c.bbox.or_else(|| keypoint_box(c.triples)) else { continue };
                if (x2 - x1) * (y2 - y1) <= MIN_CENTRAL_AREA || present(c.triples).next().is_none() {
                    continue;
                }
                let d = ((x1 + x2) / 2.0 - cx).powi(2) + ((y1 + y2) / 2.0 - cy).powi(2);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, i));
                }
            }
            best.map(|(_, i)| i)
        }
    }
}

/// Mean distance over the keypoints present in both (infinite where none is).
fn distance(a: &[f32], b: &[f32]) -> f32 {
    let (mut sum, mut n) = (0.0f32, 0usize);
    for (j, x, y) in present(a) {
        if let Some(t) = b.get(j * 3..j * 3 + 3) {
            if t[2] > 0.0 && t[0].is_finite() && t[1].is_finite() {
                sum += ((t[0] - x).powi(2) + (t[1] - y).powi(2)).sqrt();
                n += 1;
            }
        }
    }
    if n == 0 {
        f32::INFINITY
    } else {
        sum / n as f32
    }
}

/// The followed person's candidate index in each frame (None: nobody matches there).
pub fn follow(frames: &[Vec<Candidate>], rule: PersonRule, image: (u32, u32)) -> Vec<Option<usize>> {
    let mut out = vec![None; frames.len()];
    let mut reference: Option<(&[f32], usize)> = None;
    for (t, cands) in frames.iter().enumerate() {
        match reference {
            None => {
                if let Some(i) = choose(cands, rule, image) {
                    out[t] = Some(i);
                    reference = Some((cands[i].triples, t));
                }
            }
            Some((r, seen)) => {
                let diag = keypoint_box(r).map(|[x1, y1, x2, y2]| ((x2 - x1).powi(2) + (y2 - y1).powi(2)).sqrt()).unwrap_or(0.0).max(20.0);
                let limit = 0.5 * diag * (1.0 + 0.1 * (t - seen - 1) as f32);
                let best = (0..cands.len()).map(|i| (distance(r, cands[i].triples), i)).min_by(|a, b| a.0.total_cmp(&b.0));
                if let Some((d, i)) = best.filter(|(d, _)| *d <= limit) {
                    let _ = d;
                    out[t] = Some(i);
                    reference = Some((cands[i].triples, t));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(x: f32, y: f32, score: f32) -> Vec<f32> {
        (0..5).flat_map(|j| [x + 10.0 * j as f32, y + 30.0 * j as f32, score]).collect()
    }

    #[test]
    fn follows_the_first_frames_person_past_a_more_confident_one() {
        let a = person(100.0, 100.0, 0.9);
        let b = person(500.0, 100.0, 0.5);
        let strong = person(900.0, 400.0, 1.0);
        let a2 = person(104.0, 101.0, 0.9);
        let frames = vec![
            vec![Candidate { triples: &b, bbox: None }, Candidate { triples: &a, bbox: None }],
            vec![Candidate { triples: &strong, bbox: None }, Candidate { triples: &a2, bbox: None }],
            vec![Candidate { triples: &strong, bbox: None }],
            vec![Candidate { triples: &b, bbox: None }, Candidate { triples: &a2, bbox: None }],
        ];
        assert_eq!(follow(&frames, PersonRule::Confident, (1280, 720)), vec![Some(1), Some(1), None, Some(1)]);
    }

    #[test]
    fn the_central_rule_picks_the_big_box_nearest_the_centre() {
        let far = person(100.0, 100.0, 1.0);
        let near = person(600.0, 300.0, 0.3);
        let tiny = person(640.0, 360.0, 0.8);
        let frames = vec![vec![
            Candidate { triples: &far, bbox: Some([50.0, 50.0, 400.0, 800.0]) },
            Candidate { triples: &near, bbox: Some([500.0, 200.0, 800.0, 700.0]) },
            Candidate { triples: &tiny, bbox: Some([630.0, 350.0, 650.0, 370.0]) },
        ]];
        assert_eq!(follow(&frames, PersonRule::Central, (1280, 720)), vec![Some(1)]);
        assert_eq!(follow(&frames, PersonRule::Confident, (1280, 720)), vec![Some(0)]);
    }
}
