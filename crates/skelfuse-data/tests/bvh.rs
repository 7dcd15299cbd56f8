//! `import bvh`: forward kinematics on a hand-computed case and against an independent Python
//! reader (tests/fixtures/bvh_fk.py, run with SKELFUSE_PYTHON) on BVH files written here with
//! known poses; views by layouts; bad files; fuzzing.

use proptest::prelude::*;
use skelfuse_core::layout::{LayoutDef, LayoutId};
use skelfuse_core::{CoordSpace, LengthUnit, Part};
use skelfuse_data::dataset::ViewKey;
use skelfuse_data::import::bvh::{self, BvhOptions, BvhUnit};
use skelfuse_data::import::labelled::Labelling;
use skelfuse_data::import::{finish, ImportOptions};
use std::path::{Path, PathBuf};

fn temp(name: &str) -> PathBuf {
    skelfuse_core::testing::fresh_scratch(&format!("bvh-{name}"))
}

const SMALL: &str = "HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT leg
  {
    OFFSET 2 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -4 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 90 0 0 0 0
";

fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
}

#[test]
fn forward_kinematics_of_a_hand_computed_pose() {
    let b = bvh::parse_bvh(Path::new("small.bvh"), SMALL).unwrap();
    let names: Vec<&str> = b.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["hips", "spine", "spine_end", "leg", "leg_end"]);
    assert_eq!((b.frames, b.channels, b.frame_time), (2, 12, 0.04));
    let p = b.positions();
    let want0 = [[0.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 15.0, 0.0], [2.0, 0.0, 0.0], [2.0, -4.0, 0.0]];
    // Frame 1: root at (1, 2, 3) turned 90 degrees about z ((x, y, z) -> (-y, x, z)); the spine
    // turned 90 degrees about x, so its end site's (0, 5, 0) points along z.
    let want1 = [[1.0, 2.0, 3.0], [-9.0, 2.0, 3.0], [-9.0, 2.0, 8.0], [1.0, 4.0, 3.0], [5.0, 4.0, 3.0]];
    for j in 0..5 {
        assert!(close(p[j], want0[j], 1e-12), "frame 0 {}: {:?}", names[j], p[j]);
        assert!(close(p[5 + j], want1[j], 1e-12), "frame 1 {}: {:?}", names[j], p[5 + j]);
    }
}

/// A deterministic pseudo-random value in [-1, 1).
fn noise(k: u64) -> f64 {
    skelfuse_core::testing::noise(0x94D0_49BB_1331_11EB, k)
}

/// A BVH with every rotation order, position channels below the root, two end sites on one
/// joint and a fingered hand, `frames` frames of pseudo-random angles.
fn rich_bvh(seed: u64, frames: usize) -> (String, usize) {
    struct J(&'static str, usize, [f64; 3], &'static str, bool);
    let orders = [
        "Zrotation Xrotation Yrotation",
        "Xrotation Yrotation Zrotation",
        "Yrotation Zrotation Xrotation",
        "Zrotation Yrotation Xrotation",
        "Xrotation Zrotation Yrotation",
        "Yrotation Xrotation Zrotation",
    ];
    // (name, depth, offset, channel spec, end site)
    let spec: Vec<J> = vec![
        J("Hips", 0, [0.0, 90.0, 0.0], "6p", false),
        J("Spine", 1, [0.0, 12.0, 1.0], "3", false),
        J("Neck", 2, [0.0, 30.0, 0.0], "3", true),
        J("LeftArm", 2, [15.0, 25.0, 0.0], "6", false),
        J("LeftHand", 3, [28.0, 0.0, 0.0], "3", false),
        J("LeftIndex1", 4, [8.0, 0.5, 1.0], "3", false),
        J("LeftIndex2", 5, [3.0, 0.0, 0.0], "3", true),
        J("LeftThumb1", 4, [3.0, -1.0, 2.5], "3", true),
        J("RightArm", 2, [-15.0, 25.0, 0.0], "3", false),
        J("RightHand", 3, [-28.0, 0.0, 0.0], "3", true),
    ];
    let mut text = String::from("HIERARCHY\n");
    let mut depth_stack: Vec<usize> = Vec::new();
    let mut channels = Vec::new();
    for (i, j) in spec.iter().enumerate() {
        while depth_stack.last().is_some_and(|&d| d >= j.1) {
            let d = depth_stack.pop().unwrap();
            text += &format!("{}}}\n", "  ".repeat(d));
        }
        let pad = "  ".repeat(j.1);
        text += &format!("{pad}{} {}\n{pad}{{\n{pad}  OFFSET {} {} {}\n", if i == 0 { "ROOT" } else { "JOINT" }, j.0, j.2[0], j.2[1], j.2[2]);
        let order = orders[(i + seed as usize) % orders.len()];
        let chans = match j.3 {
            "6p" => format!("6 Xposition Yposition Zposition {order}"),
            "6" => format!("6 {order} Xposition Yposition Zposition"),
            _ => format!("3 {order}"),
        };
        text += &format!("{pad}  CHANNELS {chans}\n");
        channels.push(if j.3.starts_with('6') { 6 } else { 3 });
        if j.4 {
            text += &format!("{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 {} 1\n{pad}  }}\n", 2.0 + i as f64);
            if j.0 == "RightHand" {
                text += &format!("{pad}  End Site\n{pad}  {{\n{pad}    OFFSET -3 -1 0\n{pad}  }}\n");
            }
        }
        depth_stack.push(j.1);
    }
    while let Some(d) = depth_stack.pop() {
        text += &format!("{}}}\n", "  ".repeat(d));
    }
    let total: usize = channels.iter().sum();
    text += &format!("MOTION\nFrames: {frames}\nFrame Time: 0.0083333\n");
    for f in 0..frames {
        let row: Vec<String> = (0..total).map(|c| format!("{:.6}", 170.0 * noise(seed * 100_000 + (f * total + c) as u64))).collect();
        text += &row.join(" ");
        text.push('\n');
    }
    (text, total)
}

#[test]
fn forward_kinematics_equals_an_independent_python_reader() {
    let Some(py) = std::env::var_os("SKELFUSE_PYTHON") else {
        skelfuse_core::testing::skip("BVH against Python: SKELFUSE_PYTHON (a Python with numpy) is not set; scripts/dev sets it");
        return;
    };
    let dir = temp("python");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bvh_fk.py");
    for seed in 0..3 {
        let (text, _) = rich_bvh(seed, 7);
        let path = dir.join(format!("rich{seed}.bvh"));
        std::fs::write(&path, &text).unwrap();
        let b = bvh::parse_bvh(&path, &text).unwrap();
        let ours = b.positions();
        let out = std::process::Command::new(&py).arg(&script).arg(&path).output().unwrap();
        assert!(out.status.success(), "bvh_fk.py: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let names: Vec<&str> = v["names"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
        assert_eq!(names, b.joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>(), "seed {seed}");
        assert!(names.contains(&"RightHand_end2"));
        let jn = names.len();
        let mut worst = 0.0f64;
        for (f, frame) in v["positions"].as_array().unwrap().iter().enumerate() {
            for (j, p) in frame.as_array().unwrap().iter().enumerate() {
                for k in 0..3 {
                    worst = worst.max((p[k].as_f64().unwrap() - ours[f * jn + j][k]).abs());
                }
            }
        }
        assert!(worst < 1e-9, "seed {seed}: max abs difference {worst}");
    }
}

fn layout(text: &str) -> LayoutId {
    LayoutId::define(LayoutDef::from_toml(text).unwrap()).unwrap()
}

fn options() -> BvhOptions {
    let body = layout(
        "name = \"test_bvh_body\"\njoints = [\"Hips\", \"Spine\", \"Neck\", \"Neck_end\", \"LeftArm\", \"LeftHand\", \"RightArm\", \"RightHand\"]\n\
         parents = [\"\", \"Hips\", \"Spine\", \"Neck\", \"Spine\", \"LeftArm\", \"Spine\", \"RightArm\"]\nwrists = { left = \"LeftHand\", right = \"RightHand\" }\n",
    );
    let left = layout(
        "name = \"test_bvh_left_hand\"\nkind = \"hand\"\njoints = [\"LeftHand\", \"LeftIndex1\", \"LeftIndex2\", \"LeftIndex2_end\", \"LeftThumb1\", \"LeftThumb1_end\"]\n\
         parents = [\"\", \"LeftHand\", \"LeftIndex1\", \"LeftIndex2\", \"LeftHand\", \"LeftThumb1\"]\n",
    );
    BvhOptions { body, left_hand: Some(left), right_hand: None, unit: BvhUnit::Cm, labelling: Labelling { min_frames: 2, ..Labelling::default() } }
}

#[test]
fn bvh_recordings_import_with_body_and_finger_views_in_mm() {
    let dir = temp("import");
    for seed in 0..3 {
        let (text, _) = rich_bvh(seed, 12);
        std::fs::write(dir.join(format!("take{seed}.bvh")), text).unwrap();
        std::fs::write(dir.join(format!("take{seed}.txt")), "grab\n".repeat(6) + &"turn\n".repeat(6)).unwrap();
    }
    let opts = options();
    let parsed = bvh::import(&dir, &opts).unwrap();
    assert!(parsed.errors.is_empty(), "{:?}", parsed.errors);
    assert_eq!(parsed.clips.len(), 6);
    assert!((parsed.fps - 120.0).abs() < 0.01, "fps from Frame Time: {}", parsed.fps);
    let c = &parsed.clips[1];
    assert_eq!(c.id, "take0_6-11");
    let body = &c.views[&ViewKey::new(Part::Body, 3)];
    let left = &c.views[&ViewKey::new(Part::LeftHand, 3)];
    assert_eq!(body.space, CoordSpace::World { unit: LengthUnit::Mm });
    assert_eq!((body.joints(), left.joints()), (8, 6));
    // Positions are the FK positions in cm times 10.
    let (text, _) = rich_bvh(0, 12);
    let b = bvh::parse_bvh(Path::new("x"), &text).unwrap();
    let p = b.positions();
    let jn = b.joints.len();
    let idx = |n: &str| b.joints.iter().position(|j| j.name == n).unwrap();
    for (t, name, seq, j) in [(0, "Neck_end", body, 3), (5, "LeftHand", body, 5), (2, "LeftIndex2_end", left, 3), (4, "LeftThumb1", left, 4)] {
        let want = p[(6 + t) * jn + idx(name)];
        let got = seq.joint(t, j);
        for k in 0..3 {
            assert!((got[k] as f64 - want[k] * 10.0).abs() < 1e-2, "{name} frame {t}: {got:?} vs {want:?} cm");
        }
    }
    // The left hand shares the body's frame: its wrist is the body's left wrist.
    assert_eq!(left.joint(0, 0), body.joint(0, 5));
    let imported = finish(parsed, &ImportOptions::default()).unwrap();
    assert_eq!(imported.dataset.manifest.views.len(), 2);
}

#[test]
fn bad_bvh_files_are_refused_naming_the_file_and_place() {
    let p = Path::new("bad.bvh");
    let err = |text: &str| bvh::parse_bvh(p, text).unwrap_err().to_string();
    let truncated = &SMALL[..SMALL.len() - 20];
    let e = err(truncated);
    assert!(e.contains("bad.bvh") && e.contains("truncated"), "{e}");
    let e = err(&SMALL.replace("1 2 3 90", "1 2 nan 90"));
    assert!(e.contains("frame 1, channel 2 (joint hips)") && e.contains("line 29"), "{e}");
    let e = err(&SMALL.replace("0 90 0 0 0 0\n", "0 90 0 0 0 x\n"));
    assert!(e.contains("frame 1, channel 11 (joint leg)"), "{e}");
    let e = err(&SMALL.replace("Zrotation Xrotation Yrotation\n    End", "Zrotation Xrotation Wrotation\n    End"));
    assert!(e.contains("line 9") && e.contains("unknown channel \"Wrotation\""), "{e}");
    let e = err(&SMALL.replacen("  }\n  JOINT leg", "  JOINT leg", 1));
    assert!(e.contains("MOTION inside joint"), "{e}");
    let e = err(&SMALL.replace("JOINT leg", "JOINT spine"));
    assert!(e.contains("joint \"spine\" occurs twice"), "{e}");
    let e = err(&SMALL.replace("Frames: 2", "Frames: 3"));
    assert!(e.contains("needs 36 values, the file has 24"), "{e}");
    let e = err(&SMALL.replace("Frames: 2", "Frames: 1"));
    assert!(e.contains("more values than"), "{e}");
    let e = err(&SMALL.replace("0.04", "-1"));
    assert!(e.contains("not positive"), "{e}");
    let e = err("HIERARCHY\nROOT a\n{\n  OFFSET 0 0\n");
    assert!(e.contains("truncated"), "{e}");

    // A layout joint missing from the hierarchy, and a second frame rate, name the file.
    let dir = temp("bad");
    std::fs::write(dir.join("a.bvh"), SMALL).unwrap();
    std::fs::write(dir.join("a.txt"), "x\nx\n").unwrap();
    std::fs::write(dir.join("b.bvh"), SMALL.replace("0.04", "0.02")).unwrap();
    std::fs::write(dir.join("b.txt"), "x\nx\n").unwrap();
    let body = layout("name = \"test_bvh_small\"\njoints = [\"hips\", \"spine\", \"leg_end\"]\nparents = [\"\", \"hips\", \"hips\"]\n");
    let opts = BvhOptions { body, left_hand: None, right_hand: None, unit: BvhUnit::M, labelling: Labelling { min_frames: 1, ..Labelling::default() } };
    let parsed = bvh::import(&dir, &opts).unwrap();
    assert_eq!(parsed.clips.len(), 1);
    assert!(parsed.errors[0].reason.contains("b.bvh") && parsed.errors[0].reason.contains("one frame rate per dataset"), "{:?}", parsed.errors);
    let missing = layout("name = \"test_bvh_missing\"\njoints = [\"hips\", \"knee\"]\nparents = [\"\", \"hips\"]\n");
    let parsed = bvh::import(&dir, &BvhOptions { body: missing, ..opts }).unwrap();
    let r = &parsed.errors[0].reason;
    assert!(r.contains("a.bvh") && r.contains("joint \"knee\" is not a BVH joint") && r.contains("spine_end"), "{r}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    /// Fuzz: arbitrary text never panics the BVH reader.
    #[test]
    fn the_bvh_reader_never_panics_on_arbitrary_text(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = bvh::parse_bvh(Path::new("fuzz"), &text);
        let _ = bvh::parse_bvh(Path::new("fuzz"), &format!("HIERARCHY\nROOT a\n{{\n{text}"));
    }

    /// Fuzz near the format: a valid file with one token replaced or cut short.
    #[test]
    fn the_bvh_reader_never_panics_near_valid(pos in 0usize..200, cut in 0usize..600, tok in prop::sample::select(vec!["{", "}", "End", "Site", "JOINT", "ROOT", "CHANNELS", "OFFSET", "MOTION", "Frames:", "9999999999", "-1", "7", "nan", "Xrotation"])) {
        let mut toks: Vec<&str> = SMALL.split_whitespace().collect();
        let i = pos % toks.len();
        toks[i] = tok;
        let text = toks.join(" ");
        if let Ok(b) = bvh::parse_bvh(Path::new("fuzz"), &text) {
            prop_assert_eq!(b.positions().len(), b.frames * b.joints.len());
        }
        let _ = bvh::parse_bvh(Path::new("fuzz"), &SMALL[..cut.min(SMALL.len())]);
    }
}
