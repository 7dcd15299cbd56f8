//! Importers on real output of the field's tools (`../shared/data/real_formats/`; skipped with
//! a message where absent, failing under CI).

use skelfuse_core::Part;
use skelfuse_data::dataset::ViewKey;
use skelfuse_data::import::{finish, openpose, ImportOptions};
use std::path::{Path, PathBuf};

fn real() -> Option<PathBuf> {
    skelfuse_core::testing::shared_data("real_formats")
}

fn temp(name: &str) -> PathBuf {
    skelfuse_core::testing::fresh_scratch(&format!("real-{name}"))
}

/// Six 50-frame clips of the badminton recording, two labels, one person each.
fn badminton_clip_list(dir: &Path) -> PathBuf {
    let list = dir.join("clips.csv");
    let rows: String = (0..6).map(|k| format!("badminton,{},{},{},p{k}\n", k * 50, k * 50 + 49, if k % 2 == 0 { "serve" } else { "rally" })).collect();
    std::fs::write(&list, rows).unwrap();
    list
}

#[test]
fn openpose_body25_without_hands_imports_body_only() {
    let Some(real) = real() else { return };
    let dir = temp("op-nohands");
    let opts = openpose::OpenPoseOptions {
        clip_list: badminton_clip_list(&dir),
        classes: None,
        image_size: (1280, 720),
        image_sizes: None,
        person_rule: skelfuse_data::import::tracking::PersonRule::Confident,
    };
    let parsed = openpose::import(&real.join("openpose_body25_nohands"), &opts).unwrap();
    assert!(parsed.errors.is_empty(), "{:?}", parsed.errors);
    let imported = finish(parsed, &ImportOptions::default()).unwrap();
    let views: Vec<ViewKey> = imported.dataset.manifest.views.keys().copied().collect();
    assert_eq!(views, vec![ViewKey::new(Part::Body, 2)], "no all-missing hand views");
    assert_eq!(imported.absent_views, vec![ViewKey::new(Part::LeftHand, 2), ViewKey::new(Part::RightHand, 2)]);
    assert_eq!(imported.dataset.len(), 6);
    let norm = imported.dataset.manifest.normalization.as_ref().unwrap();
    assert_eq!(norm.stats.keys().map(|s| s.to_string()).collect::<Vec<_>>(), vec!["body2d"]);
    // Streamed to shards, the same.
    let out = dir.join("ds");
    let streamed = skelfuse_data::import::import_streaming(&out, false, &ImportOptions::default(), None, None, None, &mut |sink| {
        openpose::import_into(&real.join("openpose_body25_nohands"), &opts, sink)
    })
    .unwrap();
    assert_eq!(streamed.dataset.manifest.views.keys().copied().collect::<Vec<_>>(), vec![ViewKey::new(Part::Body, 2)]);
    let reopened = skelfuse_data::Dataset::open(&out).unwrap();
    let sel = reopened.default_selection(false).unwrap();
    let clip = reopened.clip(3, sel).unwrap();
    assert_eq!(clip.body.frames(), 50);
    assert!(clip.left_hand.is_none() && clip.right_hand.is_none());
}

#[test]
fn ikea_asm_keypoint_rcnn_scores_become_logistic_confidences() {
    use skelfuse_data::import::ikea;
    let Some(real) = real() else { return };
    let root = real.join("ikea_asm");
    let parsed = ikea::import(&root, &ikea::IkeaOptions::default()).unwrap();
    // Only one scan's frames 0-60 are here: its first segment (NA, 0..=60) imports; the other
    // scans are missing and reported, as are the segments past frame 60.
    let scan = "Kallax_Shelf_Drawer/0001_black_table_02_01_2019_08_16_14_00";
    assert_eq!(parsed.clips.len(), 1, "{:?}", parsed.clips.iter().map(|c| &c.id).collect::<Vec<_>>());
    assert_eq!(parsed.clips[0].id, format!("{scan}_0-60"));
    assert!(parsed.errors.iter().any(|e| e.reason.contains("outside the scan's 61 frames")));
    let body = &parsed.clips[0].views[&ViewKey::new(Part::Body, 2)];
    assert_eq!(body.layout.as_str(), "coco_17");
    let frame0: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join(scan).join("dev3/predictions/pose2d/keypoint_rcnn/scan_video_000000000000_keypoints.json")).unwrap(),
    )
    .unwrap();
    let kp = frame0["people"][0]["pose_keypoints_2d"].as_array().unwrap();
    for j in 0..17 {
        let logit = kp[j * 3 + 2].as_f64().unwrap();
        let want = 1.0 / (1.0 + (-logit).exp());
        let got = body.conf()[j] as f64;
        assert!((got - want).abs() < 1e-6, "joint {j}: logit {logit} -> {got}, expected {want}");
        assert_eq!(body.joint(0, j), &[kp[j * 3].as_f64().unwrap() as f32, kp[j * 3 + 1].as_f64().unwrap() as f32][..]);
    }
    assert!(body.conf().iter().any(|&c| c < 0.999), "confidences are not all clamped to 1");
}

/// The largest frame-to-frame move of joint `j` over consecutive frames where it is present.
fn largest_step(seq: &skelfuse_core::Sequence, j: usize) -> (f32, usize) {
    let (mut worst, mut gaps) = (0.0f32, 0);
    for t in 1..seq.frames() {
        if seq.is_present(t - 1, j) && seq.is_present(t, j) {
            let (a, b) = (seq.joint(t - 1, j), seq.joint(t, j));
            worst = worst.max(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt());
        } else {
            gaps += 1;
        }
    }
    (worst, gaps)
}

#[test]
fn openpose_follows_one_person_through_a_crowded_recording() {
    use skelfuse_data::import::tracking::PersonRule;
    let Some(real) = real() else { return };
    let dir = temp("op-track");
    let list = dir.join("clips.csv");
    std::fs::write(&list, "badminton,0,149,rally,p0\nbadminton,150,299,rally,p1\n").unwrap();
    for rule in [PersonRule::Confident, PersonRule::Central] {
        let opts = openpose::OpenPoseOptions { clip_list: list.clone(), classes: None, image_size: (1280, 720), image_sizes: None, person_rule: rule };
        let parsed = openpose::import(&real.join("openpose_body25_nohands"), &opts).unwrap();
        for c in &parsed.clips {
            let body = &c.views[&ViewKey::new(Part::Body, 2)];
            let (step, gaps) = largest_step(body, 1);
            eprintln!("{rule} {}: neck's largest step {step:.1} px, {gaps} frames without it", c.id);
            assert!(step < 40.0, "{rule} {}: the followed neck jumps {step:.1} px between frames", c.id);
            assert!(body.present_frames() > 100, "{rule} {}: followed in {} of 150 frames", c.id, body.present_frames());
        }
    }
}

#[test]
fn ntu_samples_import_with_their_frame_counts_and_the_first_seen_of_tied_actors() {
    use skelfuse_data::import::ntu;
    let Some(real) = real() else { return };
    let parsed = ntu::import(&real.join("ntu"), ntu::Protocol::CrossSubject).unwrap();
    assert!(parsed.errors.is_empty(), "{:?}", parsed.errors);
    let frames: Vec<(&str, usize)> = parsed.clips.iter().map(|c| (c.id.as_str(), c.views[&ViewKey::new(Part::Body, 3)].frames())).collect();
    assert_eq!(frames, vec![("S001C001P001R001A011", 82), ("S001C003P008R002A058", 70)]);
    // Both bodies of the two-person sample are seen in all 70 frames: the tie goes to the body
    // listed first (bodyID 72057594037944738), whose first joint in frame 0 is this.
    let two = &parsed.clips[1].views[&ViewKey::new(Part::Body, 3)];
    assert_eq!(two.joint(0, 0), &[0.7201789f32, 0.1647426, 3.561895][..]);
    assert_eq!(two.present_frames(), 70);
}

/// The real BODY_25 recording cut to frames 100-299 (OpenPose run on part of a video) takes a
/// clip list in the video's own frame numbers and gives exactly the clips that the whole folder
/// gives for those numbers; a frame file missing inside a clip is a frame with nobody in it;
/// clips outside the files' frames, or with no file at all, are refused naming the line.
#[test]
fn openpose_clip_lists_use_the_frame_numbers_in_the_file_names() {
    let Some(real) = real() else { return };
    let dir = temp("op-numbers");
    let whole = real.join("openpose_body25_nohands");
    let cut = dir.join("cut");
    std::fs::create_dir_all(cut.join("badminton")).unwrap();
    for f in std::fs::read_dir(whole.join("badminton")).unwrap().flatten() {
        let n = openpose::frame_number(&f.path()).unwrap();
        // Frames 100-299, frame 180 left out.
        if (100..300).contains(&n) && n != 180 {
            std::fs::copy(f.path(), cut.join("badminton").join(f.file_name())).unwrap();
        }
    }
    let list = dir.join("clips.csv");
    std::fs::write(&list, "badminton,100,149,serve,p0\nbadminton,150,199,rally,p0\nbadminton,250,299,serve,p1\n").unwrap();
    let opts = |list: &Path| openpose::OpenPoseOptions {
        clip_list: list.to_path_buf(),
        classes: None,
        image_size: (1280, 720),
        image_sizes: None,
        person_rule: skelfuse_data::import::tracking::PersonRule::Confident,
    };
    let from_whole = openpose::import(&whole, &opts(&list)).unwrap();
    let from_cut = openpose::import(&cut, &opts(&list)).unwrap();
    assert!(from_whole.errors.is_empty() && from_cut.errors.is_empty(), "{:?} {:?}", from_whole.errors, from_cut.errors);
    assert_eq!(from_cut.clips.len(), 3);
    let key = ViewKey::new(Part::Body, 2);
    for (a, b) in from_whole.clips.iter().zip(&from_cut.clips) {
        assert_eq!((&a.id, &a.source), (&b.id, &b.source));
        let (sa, sb) = (&a.views[&key], &b.views[&key]);
        assert_eq!(sa.frames(), 50);
        if a.id == "badminton_150-199" {
            // Frame 180 (position 30) has no file in the cut folder: every joint missing there;
            // the other frames equal the whole folder's.
            let j = sa.joints();
            assert!(sb.conf()[30 * j..31 * j].iter().all(|&c| c == 0.0));
            assert!(sa.conf()[30 * j..31 * j].iter().any(|&c| c > 0.0));
            for t in (0..50).filter(|&t| t != 30) {
                assert_eq!(sa.conf()[t * j..(t + 1) * j], sb.conf()[t * j..(t + 1) * j], "frame {t}");
                for q in 0..j {
                    assert_eq!(sa.joint(t, q), sb.joint(t, q), "frame {t}, joint {q}");
                }
            }
        } else {
            assert_eq!(sa, sb, "{}", a.id);
        }
    }
    // The first frame of clip 250-299 is file 250 of the whole folder, not its 250th file of the
    // cut one.
    let f250: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(whole.join("badminton/video_000000000250_keypoints.json")).unwrap()).unwrap();
    let people = f250["people"].as_array().unwrap();
    let first = from_cut.clips[2].views[&key].joint(0, 1).to_vec();
    assert!(people
        .iter()
        .any(|p| p["pose_keypoints_2d"][3].as_f64().unwrap() as f32 == first[0] && p["pose_keypoints_2d"][4].as_f64().unwrap() as f32 == first[1]));
    // Outside the files' frames 100-299, and with no file at all.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "badminton,50,120,serve,p0\nbadminton,280,320,rally,p0\nbadminton,100,149,serve,p0\n").unwrap();
    let parsed = openpose::import(&cut, &opts(&bad)).unwrap();
    assert_eq!(parsed.clips.len(), 1);
    let reasons: Vec<&str> = parsed.errors.iter().map(|e| e.reason.as_str()).collect();
    assert!(
        reasons.iter().any(|r| r.contains("line 1") && r.contains("frames 50..=120 lie outside recording badminton (its files hold frames 100..=299)")),
        "{reasons:?}"
    );
    assert!(reasons.iter().any(|r| r.contains("line 2") && r.contains("280..=320")), "{reasons:?}");
    let gap = dir.join("gap");
    std::fs::create_dir_all(gap.join("badminton")).unwrap();
    for n in [100u64, 200] {
        let name = format!("video_{n:012}_keypoints.json");
        std::fs::copy(whole.join("badminton").join(&name), gap.join("badminton").join(&name)).unwrap();
    }
    std::fs::write(&bad, "badminton,120,150,serve,p0\n").unwrap();
    let parsed = openpose::import(&gap, &opts(&bad)).unwrap();
    assert!(parsed.clips.is_empty() && parsed.errors[0].reason.contains("no frame file of recording badminton in frames 120..=150"), "{:?}", parsed.errors);
}
