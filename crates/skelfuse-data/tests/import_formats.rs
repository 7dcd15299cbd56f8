//! Import of the formats without real recordings here: fixtures written by the tests in each
//! format's documented layout, bad input, and parser fuzzing.

use proptest::prelude::*;
use serde_json::json;
use skelfuse_data::import::tracking::PersonRule;
use skelfuse_data::import::{azure, finish, hands, ikea, ntu, openpose, ImportOptions};
use skelfuse_data::summary::summarize;
use std::path::{Path, PathBuf};

fn temp(name: &str) -> PathBuf {
    skelfuse_core::testing::fresh_scratch(&format!("fmt-{name}"))
}

fn azure_recording(frames: usize, shift: f32) -> serde_json::Value {
    let frames: Vec<_> = (0..frames)
        .map(|t| {
            let joints: Vec<[f32; 3]> = (0..32).map(|j| [j as f32 * 10.0 + shift, -(j as f32) * 20.0 + t as f32, 2000.0]).collect();
            // A second, briefly seen body must not be chosen.
            let mut bodies = vec![json!({"body_id": 7, "joint_positions": joints, "joint_orientations": vec![[1.0, 0.0, 0.0, 0.0]; 32]})];
            if t == 1 {
                bodies.push(json!({"body_id": 9, "joint_positions": vec![[0.0, 0.0, 500.0]; 32]}));
            }
            json!({"frame_id": t, "timestamp_usec": t * 33333, "num_bodies": bodies.len(), "bodies": bodies})
        })
        .collect();
    json!({"frames": frames, "joint_names": [], "bone_list": []})
}

#[test]
fn azure_kinect_json_with_clip_list_and_projection() {
    let d = temp("azure");
    let rec = d.join("rec");
    std::fs::create_dir_all(&rec).unwrap();
    for (i, p) in ["p1", "p2", "p3", "p4"].iter().enumerate() {
        std::fs::write(rec.join(format!("{p}_cam1.json")), azure_recording(20, i as f32).to_string()).unwrap();
    }
    let mut list = String::from("recording,start_frame,end_frame,label,person,hand\n");
    for p in ["p1", "p2", "p3", "p4"] {
        list += &format!("{p}_cam1,0,9,screw,{p},right\n{p}_cam1,10,19,hold,{p},left\n");
    }
    std::fs::write(d.join("clips.csv"), &list).unwrap();
    std::fs::write(d.join("cam.json"), json!({"fx": 900.0, "fy": 900.0, "cx": 960.0, "cy": 540.0, "width": 1920, "height": 1080}).to_string()).unwrap();
    let opts = azure::AzureOptions { clip_list: d.join("clips.csv"), classes: None, camera: Some(d.join("cam.json")) };
    let imported = finish(azure::import(&rec, &opts).unwrap(), &ImportOptions::default()).unwrap();
    let s = summarize(&imported.dataset);
    assert_eq!((s.clips, s.classes.clone()), (8, vec!["hold".to_string(), "screw".to_string()]));
    assert_eq!(s.layouts["body"], "azure_kinect_32");
    assert_eq!(imported.dataset.selections().len(), 2, "3D and projected 2D body");
    let c = imported.dataset.clip(imported.dataset.find_clip("p1_cam1_10-19_left").unwrap(), "body3d".parse().unwrap()).unwrap();
    assert_eq!(c.frames(), 10);
    assert_eq!(c.body.joint(0, 1), &[10.0, -20.0 + 10.0, 2000.0], "body 7 at frame 10");
    let c2 = imported.dataset.clip(0, "body2d".parse().unwrap()).unwrap();
    assert!((c2.body.joint(0, 0)[0] - 960.0).abs() < 1.0, "pelvis at x=0 projects to cx");

    // A clip outside its recording, and a label outside the class list, are named by line.
    std::fs::write(d.join("bad.csv"), "p1_cam1,15,25,screw,p1\n").unwrap();
    let opts = azure::AzureOptions { clip_list: d.join("bad.csv"), classes: None, camera: None };
    let err = finish(azure::import(&rec, &opts).unwrap(), &ImportOptions::default()).unwrap_err().to_string();
    assert!(err.contains("bad.csv") && err.contains("line 1") && err.contains("outside"), "{err}");
    std::fs::write(d.join("classes.txt"), "screw\n").unwrap();
    let opts = azure::AzureOptions { clip_list: d.join("clips.csv"), classes: Some(d.join("classes.txt")), camera: None };
    let err = azure::import(&rec, &opts).unwrap_err().to_string();
    assert!(err.contains("line 3") && err.contains("hold"), "{err}");
    std::fs::write(d.join("neg.csv"), "p1_cam1,-1,5,screw,p1\n").unwrap();
    let opts = azure::AzureOptions { clip_list: d.join("neg.csv"), classes: None, camera: None };
    assert!(azure::import(&rec, &opts).unwrap_err().to_string().contains("start_frame"));
}

#[test]
fn azure_recordings_are_kept_whole_with_the_clip_lists_labels_and_the_rest_as_background() {
    use skelfuse_data::import::import_streaming;
    let d = temp("azure-whole");
    let rec = d.join("rec");
    std::fs::create_dir_all(&rec).unwrap();
    let mut list = String::new();
    for (i, p) in ["p1", "p2", "p3", "p4"].iter().enumerate() {
        std::fs::write(rec.join(format!("{p}.json")), azure_recording(30, i as f32).to_string()).unwrap();
        list += &format!("{p},2,9,screw,{p}\n{p},15,24,hold,{p}\n");
    }
    std::fs::write(d.join("clips.csv"), &list).unwrap();
    let opts = azure::AzureOptions { clip_list: d.join("clips.csv"), classes: None, camera: None };
    let out = d.join("ds");
    let imported = import_streaming(&out, false, &ImportOptions::default(), None, None, None, &mut |s| azure::import_into(&rec, &opts, s)).unwrap();
    let m = &imported.dataset.manifest;
    assert_eq!((m.clips.len(), m.recordings.len()), (8, 4));
    let (screw, hold) = (m.classes.iter().position(|c| c == "screw"), m.classes.iter().position(|c| c == "hold"));
    for (r, info) in m.recordings.iter().enumerate() {
        assert_eq!((info.frames, info.person.as_str()), (30, ["p1", "p2", "p3", "p4"][r]));
        let want: Vec<Option<usize>> = (0..30)
            .map(|t| {
                if (2..=9).contains(&t) {
                    screw
                } else if (15..=24).contains(&t) {
                    hold
                } else {
                    None
                }
            })
            .collect();
        assert_eq!(info.frame_labels(), want, "{}", info.id);
        // The recording holds the clips' frames where they were cut: frame 7 is the first clip's frame 5.
        let whole = imported.dataset.recording_raw(r, "body3d".parse().unwrap(), 0..30).unwrap();
        assert_eq!(
            whole.body.joint(7, 1),
            imported.dataset.clip(imported.dataset.find_clip(&format!("{}_2-9", info.id)).unwrap(), "body3d".parse().unwrap()).unwrap().body.joint(5, 1)
        );
    }
    // Per-hand labels give two labels to a frame: clips only, and the description says why.
    std::fs::write(d.join("hands.csv"), "p1,0,9,screw,p1,right\np1,0,9,hold,p1,left\np2,0,9,screw,p2,right\n").unwrap();
    let opts = azure::AzureOptions { clip_list: d.join("hands.csv"), classes: None, camera: None };
    let imported =
        import_streaming(&d.join("ds-hands"), false, &ImportOptions::default(), None, None, None, &mut |s| azure::import_into(&rec, &opts, s)).unwrap();
    assert!(imported.dataset.manifest.recordings.is_empty());
    assert!(
        imported.dataset.manifest.description.contains("2 recording(s) not kept whole") && imported.dataset.manifest.description.contains("labels one hand"),
        "{}",
        imported.dataset.manifest.description
    );
}

#[test]
fn separately_estimated_hands_attach_by_recording_and_frame() {
    let d = temp("hands");
    let rec = d.join("rec");
    std::fs::create_dir_all(&rec).unwrap();
    let mut list = String::new();
    let mut recordings = serde_json::Map::new();
    for p in ["p1", "p2", "p3"] {
        std::fs::write(rec.join(format!("{p}.json")), azure_recording(12, 0.0).to_string()).unwrap();
        list += &format!("{p},2,6,screw,{p}\n");
        // Hands in frames 0..12, the left one only in even frames, the right one without world
        // landmarks in frame 4.
        let frames: Vec<_> = (0..12)
            .map(|t| {
                let img: Vec<[f32; 2]> = (0..21).map(|j| [500.0 + j as f32, 300.0 + t as f32]).collect();
                let world: Vec<[f32; 3]> = (0..21).map(|j| [0.01 * j as f32, 0.0, 0.02]).collect();
                let left = (t % 2 == 0).then(|| json!({"image": img, "world": world, "score": 0.9}));
                let right = if t == 4 { json!({"image": img, "score": 0.8}) } else { json!({"image": img, "world": world, "score": 0.8}) };
                json!({"frame": t, "left": left, "right": right})
            })
            .collect();
        recordings.insert(p.to_string(), json!(frames));
    }
    std::fs::write(d.join("clips.csv"), list).unwrap();
    let hand_file = d.join("hands.json");
    let file =
        json!({"format": "skelfuse-hands", "version": 1, "layout": "mediapipe_hand_21", "image": {"width": 1920, "height": 1080}, "recordings": recordings});
    std::fs::write(&hand_file, file.to_string()).unwrap();
    let opts = azure::AzureOptions { clip_list: d.join("clips.csv"), classes: None, camera: None };
    let mut parsed = azure::import(&rec, &opts).unwrap();
    hands::attach(&mut parsed, &hand_file).unwrap();
    let ds = finish(parsed, &ImportOptions::default()).unwrap().dataset;
    assert_eq!(ds.manifest.clips[0].recording.as_deref(), Some("p1"));
    assert_eq!(ds.manifest.clips[0].start_frame, Some(2));
    let sels: Vec<String> = ds.selections().iter().map(|s| s.to_string()).collect();
    assert!(sels.contains(&"body3d+hands3d".to_string()) && sels.contains(&"body3d+hands2d".to_string()), "{sels:?}");
    let c2 = ds.clip(0, "body3d+hands2d".parse().unwrap()).unwrap();
    let left = c2.left_hand.as_ref().unwrap();
    assert_eq!((left.frames(), left.present_frames()), (5, 3), "recording frames 2, 4, 6 have the left hand");
    assert_eq!(left.joint(0, 0), &[500.0, 302.0], "clip frame 0 is recording frame 2");
    let c3 = ds.clip(0, "body3d+hands3d".parse().unwrap()).unwrap();
    let right = c3.right_hand.as_ref().unwrap();
    assert!(!right.is_present(2, 0), "no world landmarks in recording frame 4");
    assert_eq!(right.joint(0, 0), c3.body.joint(0, 14), "3D hands sit on the body's wrist");

    // A bad landmark count is named by recording, frame and side.
    let mut broken = file.clone();
    broken["recordings"]["p2"][3]["right"]["image"] = json!([[1.0, 2.0]]);
    std::fs::write(&hand_file, broken.to_string()).unwrap();
    let mut parsed = azure::import(&rec, &opts).unwrap();
    let err = hands::attach(&mut parsed, &hand_file).unwrap_err().to_string();
    assert!(err.contains("hands.json") && err.contains("recordings.p2[3].right"), "{err}");
}

#[test]
fn hands_written_by_skelfuse_hands_attach_from_a_folder_of_recordings() {
    let d = temp("hands-lines");
    let rec = d.join("rec");
    let lines = d.join("hands");
    std::fs::create_dir_all(&rec).unwrap();
    std::fs::create_dir_all(&lines).unwrap();
    let mut list = String::new();
    for p in ["p1", "p2", "p3"] {
        std::fs::write(rec.join(format!("{p}.json")), azure_recording(12, 0.0).to_string()).unwrap();
        list += &format!("{p},2,6,screw,{p}\n");
        // `skelfuse hands` output: one line per frame; the right hand only from frame 3 on
        // (frames 5.. filled), world landmarks in the body's frame.
        let mut text = String::new();
        for t in 0..12 {
            let lm: Vec<[f32; 3]> = (0..21).map(|j| [500.0 + j as f32, 300.0 + t as f32, -1.0]).collect();
            let world: Vec<[f32; 3]> = (0..21).map(|j| [0.1 + 0.01 * j as f32, 0.2, 1.5]).collect();
            let mut hands = vec![json!({"side": "left", "score": 0.9, "landmarks": lm, "world": world, "filled": false})];
            if t >= 3 {
                hands.push(json!({"side": "right", "score": 0.8, "landmarks": lm, "world": world, "filled": t >= 5}));
            }
            text += &json!({"frame": format!("f{t:03}.png"), "width": 1920, "height": 1080, "world_frame": "body", "hands": hands}).to_string();
            text.push('\n');
        }
        std::fs::write(lines.join(format!("{p}.jsonl")), text).unwrap();
    }
    std::fs::write(d.join("clips.csv"), list).unwrap();
    let opts = azure::AzureOptions { clip_list: d.join("clips.csv"), classes: None, camera: None };
    let mut parsed = azure::import(&rec, &opts).unwrap();
    hands::attach(&mut parsed, &lines).unwrap();
    let ds = finish(parsed, &ImportOptions::default()).unwrap().dataset;
    let c2 = ds.clip(0, "body3d+hands2d".parse().unwrap()).unwrap();
    let right = c2.right_hand.as_ref().unwrap();
    assert_eq!((right.frames(), right.present_frames()), (5, 4), "recording frames 3..6 have the right hand");
    assert_eq!(right.joint(1, 0), &[500.0, 303.0], "clip frame 1 is recording frame 3, line 4");
    let v = &ds.manifest.views[&"right_hand_3d".parse().unwrap()];
    assert_eq!(v.space, skelfuse_core::CoordSpace::Camera { unit: skelfuse_core::LengthUnit::M }, "world landmarks in the body's frame");
    // One file alone attaches to its recording; the others are reported.
    let mut parsed = azure::import(&rec, &opts).unwrap();
    hands::attach(&mut parsed, &lines.join("p1.jsonl")).unwrap();
    assert_eq!(parsed.clips.len(), 1);
    // A broken line is named.
    std::fs::write(
        lines.join("p2.jsonl"),
        "{\"frame\": \"a.png\", \"width\": 1920, \"height\": 1080, \"hands\": [{\"side\": \"middle\", \"score\": 0.5, \"landmarks\": []}]}\n",
    )
    .unwrap();
    let mut parsed = azure::import(&rec, &opts).unwrap();
    let err = hands::attach(&mut parsed, &lines).unwrap_err().to_string();
    assert!(err.contains("p2.jsonl") && err.contains("line 1") && err.contains("middle"), "{err}");
}

#[test]
fn azure_recordings_with_wrong_joint_counts_are_named() {
    let p = Path::new("rec.json");
    let bad = json!({"frames": [{"bodies": [{"body_id": 1, "joint_positions": vec![[0.0, 0.0, 1.0]; 31]}]}]});
    let err = azure::parse_recording(p, bad.to_string().as_bytes()).unwrap_err().to_string();
    assert!(err.contains("rec.json") && err.contains("frames[0]") && err.contains("31 joints"), "{err}");
    let trunc = azure_recording(3, 0.0).to_string();
    let err = azure::parse_recording(p, &trunc.as_bytes()[..trunc.len() / 2]).unwrap_err().to_string();
    assert!(err.contains("rec.json") && err.contains("line"), "{err}");
}

fn openpose_frame(t: usize, body25: bool) -> serde_json::Value {
    let n = if body25 { 25 } else { 18 };
    let pose: Vec<f32> = (0..n).flat_map(|j| [100.0 + j as f32, 200.0 + t as f32, 0.8]).collect();
    let weak: Vec<f32> = (0..n).flat_map(|_| [5.0, 5.0, 0.1]).collect();
    let hand: Vec<f32> = (0..21).flat_map(|j| [300.0 + j as f32, 400.0, if t.is_multiple_of(3) { 0.0 } else { 0.9 }]).collect();
    json!({"version": 1.3, "people": [
        {"pose_keypoints_2d": weak, "hand_left_keypoints_2d": [], "hand_right_keypoints_2d": []},
        {"pose_keypoints_2d": pose, "hand_left_keypoints_2d": hand, "hand_right_keypoints_2d": hand},
    ]})
}

/// Recordings r1, r2, r3 of OpenPose frames `frames` under `d/in`, and the clip list
/// `d/clips.csv` made of `clips` for each (`{r}` replaced by the recording's name); the
/// options that import them.
fn openpose_recordings(d: &Path, frames: std::ops::Range<usize>, body25: bool, clips: &str) -> openpose::OpenPoseOptions {
    let mut list = String::new();
    for r in ["r1", "r2", "r3"] {
        for t in frames.clone() {
            let f = d.join("in").join(r).join(format!("{r}_{t:012}_keypoints.json"));
            std::fs::create_dir_all(f.parent().unwrap()).unwrap();
            std::fs::write(f, openpose_frame(t, body25).to_string()).unwrap();
        }
        list += &clips.replace("{r}", r);
    }
    std::fs::write(d.join("clips.csv"), list).unwrap();
    openpose::OpenPoseOptions { clip_list: d.join("clips.csv"), classes: None, image_size: (1280, 720), image_sizes: None, person_rule: PersonRule::Confident }
}

#[test]
fn openpose_body25_and_coco18_with_hands() {
    for body25 in [true, false] {
        let d = temp(&format!("op{body25}"));
        let opts = openpose_recordings(&d, 0..12, body25, "{r},0,5,wave,person_{r}\n{r},6,11,point,person_{r}\n");
        let imported = finish(openpose::import(&d.join("in"), &opts).unwrap(), &ImportOptions::default()).unwrap();
        let s = summarize(&imported.dataset);
        assert_eq!(s.clips, 6);
        assert_eq!(s.layouts["body"], if body25 { "openpose_body_25" } else { "openpose_coco_18" });
        assert_eq!(s.layouts["left_hand"], "mediapipe_hand_21");
        let c = imported.dataset.clip(0, "body2d+hands2d".parse().unwrap()).unwrap();
        assert_eq!(c.body.joint(2, 3), &[103.0, 202.0], "the stronger person, frame 2");
        assert_eq!(c.left_hand.as_ref().unwrap().present_frames(), 4, "score-0 hands are missing");
        let splits = &s.splits;
        assert_eq!(splits.values().map(|v| v.len()).sum::<usize>(), 3, "person-disjoint");
    }
}

fn ntu_text(frames: usize, two_bodies: bool) -> String {
    let mut s = format!("{frames}\n");
    for t in 0..frames {
        let bodies: Vec<u64> = if two_bodies && t % 2 == 0 { vec![72057594037931101, 72057594037931999] } else { vec![72057594037931101] };
        s += &format!("{}\n", bodies.len());
        for (b, id) in bodies.iter().enumerate() {
            s += &format!("{id} 0 1 1 1 1 0 0.1 0.2 2\n25\n");
            for j in 0..25 {
                let state = if j == 3 {
                    1
                } else if j == 21 && t == 0 {
                    0
                } else {
                    2
                };
                s += &format!("{} {} {} 250.1 200.2 {} {} 0.5 0.1 0.2 0.3 {state}\n", j as f32 * 0.01 + b as f32, 0.1 * t as f32, 3.0, 900 + j, 500 + t);
            }
        }
    }
    s
}

#[test]
fn ntu_skeleton_main_actor_and_splits() {
    let d = temp("ntu");
    for (p, cam) in [(1, 1), (1, 2), (3, 1), (3, 3), (2, 2), (6, 3)] {
        std::fs::write(d.join(format!("S001C{cam:03}P{p:03}R001A{:03}.skeleton", 1 + p % 2)), ntu_text(8, true)).unwrap();
    }
    std::fs::write(d.join("notes.txt"), "not a skeleton").unwrap();
    let imported = finish(ntu::import(&d, ntu::Protocol::CrossSubject).unwrap(), &ImportOptions::default()).unwrap();
    let s = summarize(&imported.dataset);
    assert_eq!((s.clips, s.classes.len()), (6, 2));
    assert_eq!(s.layouts["body"], "ntu_25");
    assert_eq!(s.splits["test"], ["P003", "P006"], "P001, P002 are training subjects");
    let c = imported.dataset.clip(0, "body3d".parse().unwrap()).unwrap();
    assert!((c.body.joint(1, 5)[0] - 0.05).abs() < 1e-6, "main actor (seen in every frame)");
    assert_eq!(c.body.conf()[3], 0.5, "inferred joints have confidence 0.5");
    assert!(!c.body.is_present(0, 21), "untracked joints are missing");
    let xview = finish(ntu::import(&d, ntu::Protocol::CrossView).unwrap(), &ImportOptions::default()).unwrap();
    let test: Vec<_> = xview.dataset.manifest.clips.iter().filter(|c| c.split == "test").map(|c| c.id.clone()).collect();
    assert!(test.iter().all(|id| id.contains("C001")) && test.len() == 2, "{test:?}");

    let text = ntu_text(4, false);
    let err = ntu::parse_text(Path::new("x.skeleton"), &text[..text.len() * 2 / 3]).unwrap_err().to_string();
    assert!(err.contains("x.skeleton") && err.contains("line"), "{err}");
}

#[test]
fn ikea_asm_keypoint_rcnn_with_segments() {
    let d = temp("ikea");
    let scans = [("Lack_Table/0001_env1", "training"), ("Lack_Table/0002_env4", "testing"), ("Kallax/0003_env2", "training")];
    for (scan, _) in scans {
        let dir = d.join(scan).join("dev3/predictions/pose2d/keypoint_rcnn");
        std::fs::create_dir_all(&dir).unwrap();
        for t in 0..30 {
            let kp = |x: f32| -> Vec<f32> { (0..17).flat_map(|j| [x + j as f32, 500.0 + t as f32, 0.9]).collect() };
            let people = if t == 7 {
                json!([])
            } else {
                json!([
                    {"person_id": 0, "pose_keypoints_2d": kp(100.0), "boxes": [50.0, 50.0, 400.0, 800.0], "score": 0.99},
                    {"person_id": 1, "pose_keypoints_2d": kp(900.0), "boxes": [800.0, 200.0, 1100.0, 900.0], "score": 0.9},
                    {"person_id": 2, "pose_keypoints_2d": kp(950.0), "boxes": [940.0, 530.0, 980.0, 550.0], "score": 0.9},
                ])
            };
            std::fs::write(dir.join(format!("scan_video_{t:012}_keypoints.json")), json!({"format": "ikea", "people": people}).to_string()).unwrap();
        }
    }
    let db: serde_json::Map<String, serde_json::Value> = scans
        .iter()
        .map(|(scan, subset)| {
            ((*scan).to_string(), json!({"subset": subset, "annotation": [{"label": "pick up leg", "segment": [0, 9]}, {"label": "NA", "segment": [10, 29]}]}))
        })
        .collect();
    std::fs::write(d.join("gt_segments.json"), json!({"version": "1.0", "database": db}).to_string()).unwrap();
    let imported = finish(ikea::import(&d, &ikea::IkeaOptions::default()).unwrap(), &ImportOptions::default()).unwrap();
    let s = summarize(&imported.dataset);
    assert_eq!((s.clips, s.classes.len()), (6, 2));
    assert_eq!(s.layouts["body"], "coco_17");
    assert_eq!(s.split_clips["test"], 2);
    let c = imported.dataset.clip(imported.dataset.find_clip("Lack_Table/0001_env1_0-9").unwrap(), "body2d".parse().unwrap()).unwrap();
    assert_eq!(c.body.joint(0, 0), &[900.0, 500.0], "the big box nearest the centre");
    assert!(!c.body.frame_present(7), "a frame without people is missing");

    std::fs::write(d.join("classes.txt"), "NA\n").unwrap();
    let opts = ikea::IkeaOptions { classes: Some(d.join("classes.txt")), ..ikea::IkeaOptions::default() };
    let err = finish(ikea::import(&d, &opts).unwrap(), &ImportOptions::default()).unwrap_err().to_string();
    assert!(err.contains("gt_segments.json") && err.contains("annotation[0]") && err.contains("pick up leg"), "{err}");
}

/// Cases per fuzz property: `SKELFUSE_FUZZ_CASES` where set (long fuzzing runs), else `default`.
fn fuzz_cases(default: u32) -> u32 {
    std::env::var("SKELFUSE_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(fuzz_cases(1500)))]

    /// Fuzz: no parser panics on arbitrary bytes or on near-valid text.
    #[test]
    fn parsers_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400), near in "([0-9 .\n-]{0,20}){0,40}") {
        let p = Path::new("fuzz");
        let _ = azure::parse_recording(p, &bytes);
        let _ = openpose::parse_people(p, &bytes);
        let _ = ikea::parse_people(p, &bytes, true);
        let _ = ikea::parse_people(p, &bytes, false);
        let _ = ntu::parse_text(p, &String::from_utf8_lossy(&bytes));
        let _ = ntu::parse_text(p, &near);
        let _ = skelfuse_data::import::clip_list::parse_clip_list(p, &bytes);
        let _ = skelfuse_data::import::clip_list::parse_clip_list(p, near.replace(' ', ",").as_bytes());
        let mut parsed = skelfuse_data::import::Parsed {
            name: String::new(), description: String::new(), fps: 30.0, classes: vec![], clips: vec![],
            split: skelfuse_data::import::SplitRule::PersonRandom, errors: vec![],
        };
        let _ = hands::attach_bytes(&mut parsed, p, &bytes);
    }
}

/// Hands present in some recordings only: the hand views stay; a hand encoding is refused
/// where the training split has none, naming the views and the split.
#[test]
fn hands_missing_from_the_training_split_refuse_a_hand_encoding_only() {
    let d = temp("op-partial-hands");
    let mut list = String::new();
    for (r, hands) in [("r1", true), ("r2", false), ("r3", false), ("r4", false)] {
        for t in 0..12 {
            let mut frame = openpose_frame(t, true);
            if !hands {
                frame["people"][1]["hand_left_keypoints_2d"] = json!([]);
                frame["people"][1]["hand_right_keypoints_2d"] = json!([]);
            }
            let f = d.join("in").join(r).join(format!("{r}_{t:012}_keypoints.json"));
            std::fs::create_dir_all(f.parent().unwrap()).unwrap();
            std::fs::write(f, frame.to_string()).unwrap();
        }
        list += &format!("{r},0,5,wave,person_{r}\n{r},6,11,point,person_{r}\n");
    }
    std::fs::write(d.join("clips.csv"), list).unwrap();
    std::fs::write(d.join("split.csv"), "person_r1,test\nperson_r2,train\nperson_r3,train\nperson_r4,val\n").unwrap();
    let opts = openpose::OpenPoseOptions {
        clip_list: d.join("clips.csv"),
        classes: None,
        image_size: (1280, 720),
        image_sizes: None,
        person_rule: PersonRule::Confident,
    };
    let imported =
        finish(openpose::import(&d.join("in"), &opts).unwrap(), &ImportOptions { split_file: Some(d.join("split.csv")), ..ImportOptions::default() }).unwrap();
    assert!(imported.absent_views.is_empty());
    let ds = &imported.dataset;
    assert_eq!(ds.manifest.views.len(), 3, "hands in some recordings keep their views");
    assert!(ds.stats("body2d".parse().unwrap()).is_ok());
    let err = ds.stats("body2d+hands2d".parse().unwrap()).unwrap_err().to_string();
    assert!(err.contains("body2d+hands2d") && err.contains("split \"train\"") && err.contains("left_hand_2d"), "{err}");
}

/// IKEA ASM's published OpenPose poses have 19 joints (BODY_25 without the feet); their scores
/// are confidences, kept as they are.
#[test]
fn ikea_asm_openpose_19_joint_poses_import_as_openpose_body_19() {
    let d = temp("ikea-op19");
    let scans = [("Lack_Table/0001_env1", "training"), ("Lack_Table/0002_env4", "testing"), ("Kallax/0003_env2", "training")];
    for (scan, _) in scans {
        let dir = d.join(scan).join("dev3/predictions/pose2d/openpose");
        std::fs::create_dir_all(&dir).unwrap();
        for t in 0..20 {
            let kp: Vec<f32> = (0..19).flat_map(|j| [800.0 + 10.0 * j as f32, 300.0 + 20.0 * j as f32 + t as f32, if j == 3 { 0.0 } else { 0.6 }]).collect();
            let people = json!([{"person_id": 0, "pose_keypoints_2d": kp}]);
            std::fs::write(dir.join(format!("scan_video_{t:012}_keypoints.json")), json!({"format": "ikea", "people": people}).to_string()).unwrap();
        }
    }
    let db: serde_json::Map<String, serde_json::Value> = scans
        .iter()
        .map(|(scan, subset)| {
            ((*scan).to_string(), json!({"subset": subset, "annotation": [{"label": "pick up leg", "segment": [0, 9]}, {"label": "NA", "segment": [10, 19]}]}))
        })
        .collect();
    std::fs::write(d.join("gt_segments.json"), json!({"version": "1.0", "database": db}).to_string()).unwrap();
    let opts = ikea::IkeaOptions { method: "openpose".into(), ..ikea::IkeaOptions::default() };
    let imported = finish(ikea::import(&d, &opts).unwrap(), &ImportOptions::default()).unwrap();
    let s = summarize(&imported.dataset);
    assert_eq!(s.layouts["body"], "openpose_body_19");
    let c = imported.dataset.clip(0, "body2d".parse().unwrap()).unwrap();
    assert_eq!(c.body.joint(2, 18), &[980.0, 662.0]);
    assert_eq!(&c.body.conf()[..5], &[0.6, 0.6, 0.6, 0.0, 0.6], "OpenPose scores stay confidences; 0 is missing");
}

/// Recordings of different image sizes: each its own size, all views normalized.
#[test]
fn openpose_recordings_of_different_sizes_are_normalized_by_their_own() {
    let d = temp("op-sizes");
    let mut list = String::new();
    for r in ["r1", "r2", "r3"] {
        for t in 0..12 {
            let f = d.join("in").join(r).join(format!("{r}_{t:012}_keypoints.json"));
            std::fs::create_dir_all(f.parent().unwrap()).unwrap();
            std::fs::write(f, openpose_frame(t, true).to_string()).unwrap();
        }
        list += &format!("{r},0,5,wave,person_{r}\n{r},6,11,point,person_{r}\n");
    }
    std::fs::write(d.join("clips.csv"), list).unwrap();
    std::fs::write(d.join("sizes.csv"), "recording,size\nr2,640x480\n").unwrap();
    let opts = openpose::OpenPoseOptions {
        clip_list: d.join("clips.csv"),
        classes: None,
        image_size: (1280, 720),
        image_sizes: Some(d.join("sizes.csv")),
        person_rule: PersonRule::Confident,
    };
    let parsed = openpose::import(&d.join("in"), &opts).unwrap();
    let body = |i: usize| &parsed.clips[i].views[&skelfuse_data::ViewKey::new(skelfuse_core::Part::Body, 2)];
    assert_eq!(body(0).space, skelfuse_core::CoordSpace::ImageNormalized);
    assert_eq!(body(0).joint(2, 3), &[103.0 / 1280.0, 202.0 / 720.0], "r1: --image-size");
    assert_eq!(body(2).joint(2, 3), &[103.0 / 640.0, 202.0 / 480.0], "r2: its own size");
    finish(parsed, &ImportOptions::default()).unwrap();
    std::fs::write(d.join("sizes.csv"), "r2,640by480\n").unwrap();
    let err = openpose::import(&d.join("in"), &opts).unwrap_err().to_string();
    assert!(err.contains("sizes.csv") && err.contains("line 1") && err.contains("640by480"), "{err}");
}

/// OpenPose recordings are kept whole from their first to their last numbered file (here
/// frames 300-311, the clip list in those numbers), labelled by the clip list, the rest
/// background, one person followed through all of them; the whole recording holds the clips'
/// frames where they were cut.
#[test]
fn openpose_recordings_are_kept_whole_from_their_first_numbered_file() {
    use skelfuse_data::import::import_streaming;
    let d = temp("op-whole");
    let opts = openpose_recordings(&d, 300..312, true, "{r},302,305,wave,person_{r}\n{r},308,311,point,person_{r}\n");
    let imported =
        import_streaming(&d.join("ds"), false, &ImportOptions::default(), None, None, None, &mut |s| openpose::import_into(&d.join("in"), &opts, s)).unwrap();
    let ds = &imported.dataset;
    let m = &ds.manifest;
    assert_eq!((m.clips.len(), m.recordings.len()), (6, 3));
    assert!(m.description.contains("kept whole"), "{}", m.description);
    let (wave, point) = (m.classes.iter().position(|c| c == "wave"), m.classes.iter().position(|c| c == "point"));
    let want: Vec<Option<usize>> = (300..312)
        .map(|t| match t {
            302..=305 => wave,
            308..=311 => point,
            _ => None,
        })
        .collect();
    let select = "body2d+hands2d".parse().unwrap();
    for (r, info) in m.recordings.iter().enumerate() {
        assert_eq!(info.frames, 12, "{}", info.id);
        assert_eq!(info.frame_labels(), want, "{}", info.id);
        assert!(info.source.contains("from its frame 300"), "{}", info.source);
        let whole = ds.recording_raw(r, select, 0..12).unwrap();
        assert_eq!(whole.body.joint(2, 3), &[103.0, 502.0], "the stronger person, file 302");
        let clip = ds.clip(ds.find_clip(&format!("{}_308-311", info.id)).unwrap(), select).unwrap();
        for t in 0..4 {
            assert_eq!(whole.body.joint(8 + t, 5), clip.body.joint(t, 5));
            assert_eq!(whole.left_hand.as_ref().unwrap().joint(8 + t, 2), clip.left_hand.as_ref().unwrap().joint(t, 2));
        }
    }
    // Overlapping clips give a frame two labels: clips only, and the description says why.
    std::fs::write(d.join("overlap.csv"), "r1,302,306,wave,p1\nr1,305,309,point,p1\n").unwrap();
    let opts = openpose::OpenPoseOptions { clip_list: d.join("overlap.csv"), ..opts };
    let imported =
        import_streaming(&d.join("ds-overlap"), false, &ImportOptions::default(), None, None, None, &mut |s| openpose::import_into(&d.join("in"), &opts, s))
            .unwrap();
    let m = &imported.dataset.manifest;
    assert_eq!((m.clips.len(), m.recordings.len()), (2, 0));
    assert!(m.description.contains("1 recording(s) not kept whole") && m.description.contains("line 2 overlaps"), "{}", m.description);
}

/// IKEA ASM scans are kept whole: every frame, labelled by their segments (the frames none
/// covers as the background), in their scan's split, the central person followed through all
/// of them; a scan whose segments overlap is not, and the description says so.
#[test]
fn ikea_asm_scans_are_kept_whole_labelled_by_their_segments() {
    use skelfuse_data::import::import_streaming;
    let d = temp("ikea-whole");
    let scans = [("Lack_Table/0001_env1", "training"), ("Lack_Table/0002_env4", "testing"), ("Kallax/0003_env2", "training")];
    for (scan, _) in scans {
        let dir = d.join(scan).join("dev3/predictions/pose2d/keypoint_rcnn");
        std::fs::create_dir_all(&dir).unwrap();
        for t in 0..30 {
            let kp = |x: f32| -> Vec<f32> { (0..17).flat_map(|j| [x + j as f32, 500.0 + t as f32, 9.0]).collect() };
            let people = json!([
                {"person_id": 0, "pose_keypoints_2d": kp(100.0), "boxes": [50.0, 50.0, 400.0, 800.0], "score": 0.99},
                {"person_id": 1, "pose_keypoints_2d": kp(900.0), "boxes": [800.0, 200.0, 1100.0, 900.0], "score": 0.9},
            ]);
            std::fs::write(dir.join(format!("scan_video_{t:012}_keypoints.json")), json!({"format": "ikea", "people": people}).to_string()).unwrap();
        }
    }
    let write_segments = |second: [u32; 2]| {
        let db: serde_json::Map<String, serde_json::Value> = scans
            .iter()
            .map(|(scan, subset)| {
                (
                    (*scan).to_string(),
                    json!({"subset": subset, "annotation": [{"label": "pick up leg", "segment": [2, 9]}, {"label": "spin leg", "segment": second}]}),
                )
            })
            .collect();
        std::fs::write(d.join("gt_segments.json"), json!({"version": "1.0", "database": db}).to_string()).unwrap();
    };
    write_segments([15, 24]);
    let imported =
        import_streaming(&d.join("ds"), false, &ImportOptions::default(), None, None, None, &mut |s| ikea::import_into(&d, &ikea::IkeaOptions::default(), s))
            .unwrap();
    let ds = &imported.dataset;
    let m = &ds.manifest;
    assert_eq!((m.clips.len(), m.recordings.len()), (6, 3));
    let (pick, spin) = (m.classes.iter().position(|c| c == "pick up leg"), m.classes.iter().position(|c| c == "spin leg"));
    let want: Vec<Option<usize>> = (0..30)
        .map(|t| match t {
            2..=9 => pick,
            15..=24 => spin,
            _ => None,
        })
        .collect();
    for (r, info) in m.recordings.iter().enumerate() {
        assert_eq!(info.frames, 30, "{}", info.id);
        assert_eq!(info.frame_labels(), want, "{}", info.id);
        assert_eq!(info.split, if info.id.contains("env4") { "test" } else { "train" }, "{}", info.id);
        let whole = ds.recording_raw(r, "body2d".parse().unwrap(), 0..30).unwrap();
        assert_eq!(whole.body.joint(20, 0), &[900.0, 520.0], "the big box nearest the centre");
        let clip = ds.clip(ds.find_clip(&format!("{}_15-24", info.id)).unwrap(), "body2d".parse().unwrap()).unwrap();
        assert_eq!(whole.body.joint(15 + 3, 4), clip.body.joint(3, 4));
    }
    write_segments([8, 24]);
    let imported = import_streaming(&d.join("ds-overlap"), false, &ImportOptions::default(), None, None, None, &mut |s| {
        ikea::import_into(&d, &ikea::IkeaOptions::default(), s)
    })
    .unwrap();
    let m = &imported.dataset.manifest;
    assert_eq!((m.clips.len(), m.recordings.len()), (6, 0));
    assert!(m.description.contains("3 scan(s) not kept whole") && m.description.contains("annotation[1] overlaps"), "{}", m.description);
}
