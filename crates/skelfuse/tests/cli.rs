//! End-to-end tests of the skelfuse binary, as a new user runs it.

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::{fails, ok, shared_data};

fn scratch() -> PathBuf {
    common::scratch("cli-test")
}

/// One synthetic dataset (seed 1, the defaults otherwise) shared by the tests.
fn dataset() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch().join("synth-seed1");
        let _ = std::fs::remove_dir_all(&dir);
        ok(&["synth", "--out", dir.to_str().unwrap(), "--seed", "1"]);
        dir
    })
}

fn d() -> &'static str {
    dataset().to_str().unwrap()
}

#[test]
fn inspect_json_has_classes_persons_and_disjoint_splits() {
    let v: Value = serde_json::from_str(&ok(&["inspect", d(), "--json"])).unwrap();
    assert!(v["clips"].as_u64().unwrap() >= 8 * 6);
    assert!(v["classes"].as_array().unwrap().len() >= 8);
    assert!(v["persons"].as_array().unwrap().len() >= 6);
    let splits = v["splits"].as_object().unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for (name, persons) in splits {
        for p in persons.as_array().unwrap() {
            assert!(seen.insert(p.as_str().unwrap().to_string()), "{p} is in {name} and another split");
        }
    }
    assert_eq!(seen.len(), v["persons"].as_array().unwrap().len());
    assert_eq!(v["layouts"]["body"], "azure_kinect_32");
    assert_eq!(v["layouts"]["left_hand"], "mediapipe_hand_21");
    assert_eq!(v["layouts"]["right_hand"], "mediapipe_hand_21");
    // The text form names the same things.
    let text = ok(&["inspect", d()]);
    assert!(text.contains("screw") && text.contains("azure_kinect_32") && text.contains("train"));
}

fn shapes(args: &[&str]) -> Vec<(u64, u64, u64)> {
    let mut full = vec!["encode", "--data", d(), "--clip", "#0", "--json"];
    full.extend_from_slice(args);
    let v: Value = serde_json::from_str(&ok(&full)).unwrap();
    v["images"].as_array().unwrap().iter().map(|i| (i["channels"].as_u64().unwrap(), i["height"].as_u64().unwrap(), i["width"].as_u64().unwrap())).collect()
}

#[test]
fn encode_reports_the_shape_of_every_variant() {
    assert_eq!(shapes(&["--fusion", "stacked", "--scale", "4", "--size", "256"]), [(3, 424, 256)]);
    assert_eq!(shapes(&["--fusion", "naive", "--size", "256"]), [(3, 256, 256)]);
    assert_eq!(shapes(&["--fusion", "multi3", "--size", "256"]), [(3, 256, 256); 3]);
    assert_eq!(shapes(&["--fusion", "multi2", "--size", "256"]), [(3, 256, 256); 2]);
    assert_eq!(shapes(&["--fusion", "body", "--size", "256"]), [(3, 256, 256)]);
    assert_eq!(shapes(&["--fusion", "body", "--size", "224", "--select", "body2d"]), [(2, 224, 224)]);
    assert_eq!(shapes(&["--fusion", "stacked", "--scale", "1", "--select", "body2d+hands2d"]), [(2, 224 + 42, 224)]);
    assert_eq!(shapes(&["--fusion", "naive", "--select", "body3d+hands2d"]), [(3, 224, 224)]);
}

#[test]
fn encode_writes_one_png_per_image() {
    let out = scratch().join("png");
    let _ = std::fs::remove_dir_all(&out);
    let base = out.join("clip.png");
    ok(&["encode", "--data", d(), "--clip", "#3", "--fusion", "multi3", "--size", "64", "--png", base.to_str().unwrap()]);
    for s in ["body", "left", "right"] {
        let p = out.join(format!("clip-{s}.png"));
        let img = image::open(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!((img.width(), img.height()), (64, 64));
    }
    let single = out.join("stacked.png");
    ok(&[
        "encode",
        "--data",
        d(),
        "--clip",
        "#3",
        "--fusion",
        "stacked",
        "--scale",
        "2",
        "--size",
        "32",
        "--select",
        "body2d+hands2d",
        "--png",
        single.to_str().unwrap(),
    ]);
    let img = image::open(&single).unwrap().to_rgb8();
    assert_eq!((img.width(), img.height()), (32, 32 + 84));
    assert!(img.pixels().all(|p| p[2] == 0), "a 2-channel image has a zero blue channel");
    assert!(img.pixels().any(|p| p[0] > 0));
}

#[test]
fn encode_saves_the_float_tensors_the_pngs_round() {
    let out = scratch().join("save");
    let _ = std::fs::remove_dir_all(&out);
    let saved = out.join("clip.safetensors");
    let v: Value = serde_json::from_str(&ok(&[
        "encode",
        "--data",
        d(),
        "--clip",
        "#5",
        "--fusion",
        "multi3",
        "--size",
        "48",
        "--json",
        "--png",
        out.join("clip.png").to_str().unwrap(),
        "--save",
        saved.to_str().unwrap(),
    ]))
    .unwrap();
    assert_eq!(v["saved"], saved.to_str().unwrap());
    let bytes = std::fs::read(&saved).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut names = st.names();
    names.sort();
    assert_eq!(names, ["body", "left", "right"]);
    for name in ["body", "left", "right"] {
        let t = st.tensor(name).unwrap();
        assert_eq!(t.dtype(), safetensors::Dtype::F32);
        assert_eq!(t.shape(), [3, 48, 48]);
        let vals: Vec<f32> = t.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
        assert!(vals.iter().all(|x| (0.0..=255.0).contains(x)), "{name}: byte range");
        assert!(vals.iter().any(|x| x.fract() != 0.0), "{name}: unrounded floats, not PNG levels");
        // The PNG is the same tensor rounded to 8 bits.
        let png = image::open(out.join(format!("clip-{name}.png"))).unwrap().to_rgb8();
        for (i, px) in png.pixels().enumerate() {
            for c in 0..3 {
                assert_eq!(px[c], vals[c * 48 * 48 + i].round() as u8, "{name} channel {c} pixel {i}");
            }
        }
    }
    // A second save replaces the file whole; an unwritable place fails naming it.
    ok(&["encode", "--data", d(), "--clip", "#5", "--fusion", "body", "--size", "32", "--save", saved.to_str().unwrap()]);
    let st2 = std::fs::read(&saved).unwrap();
    assert_eq!(safetensors::SafeTensors::deserialize(&st2).unwrap().names(), ["image"]);
    let bad = out.join("clip-body.png").join("x.safetensors");
    assert!(fails(&["encode", "--data", d(), "--clip", "#5", "--fusion", "body", "--save", bad.to_str().unwrap()]).contains("x.safetensors"));
}

#[test]
fn bad_requests_fail_with_a_clear_message() {
    assert!(fails(&["encode", "--data", d(), "--clip", "#99999", "--fusion", "body"]).contains("#99999"));
    assert!(fails(&["encode", "--data", d(), "--clip", "no_such_clip", "--fusion", "body"]).contains("no_such_clip"));
    assert!(fails(&["encode", "--data", d(), "--clip", "#0", "--fusion", "late"]).contains("late"));
    assert!(fails(&["encode", "--data", d(), "--clip", "#0", "--fusion", "stacked", "--scale", "9"]).contains("9"));
    assert!(fails(&["encode", "--data", d(), "--clip", "#0", "--fusion", "naive", "--scale", "2"]).contains("stacked"));
    assert!(fails(&["encode", "--data", d(), "--clip", "#0", "--fusion", "naive", "--select", "body3d"]).contains("hands"));
    assert!(fails(&["inspect", "/nonexistent/skelfuse-dataset"]).contains("/nonexistent/skelfuse-dataset"));
    // synth refuses to replace a dataset without --force.
    assert!(fails(&["synth", "--out", d()]).contains("--force"));
}

#[test]
fn synth_is_deterministic_from_the_seed() {
    let a = scratch().join("det-a");
    let b = scratch().join("det-b");
    for dir in [&a, &b] {
        let _ = std::fs::remove_dir_all(dir);
        ok(&["synth", "--out", dir.to_str().unwrap(), "--seed", "5", "--persons", "6", "--clips-per-class", "1"]);
    }
    let load = |dir: &Path| skelfuse_data::Dataset::open(dir).unwrap();
    let (x, y) = (load(&a), load(&b));
    assert_eq!(x.load_all().unwrap(), y.load_all().unwrap());
    assert_eq!(x.manifest.clips, y.manifest.clips);
    assert_eq!(x.manifest.normalization, y.manifest.normalization);
}

#[test]
fn demo_runs_the_whole_default_job() {
    let out = scratch().join("demo");
    let stdout = ok(&["demo", "--out", out.to_str().unwrap(), "--persons", "6", "--clips-per-class", "1", "--size", "64", "--no-train"]);
    for f in ["body", "naive", "stacked-s1", "stacked-s8", "multi2", "multi3"] {
        assert!(stdout.contains(f), "summary lists {f}:\n{stdout}");
    }
    for f in ["body.png", "naive.png", "stacked-s4.png", "multi2-hands.png", "multi3-right.png"] {
        assert!(out.join("previews").join(f).exists(), "{f}");
    }
    assert!(skelfuse_data::Dataset::open(&out.join("dataset")).is_ok());
}

#[test]
fn import_msr_action3d_then_inspect_and_encode() {
    let Some(data) = shared_data() else { return };
    let out = scratch().join("msr");
    let _ = std::fs::remove_dir_all(&out);
    let input = data.join("msr_action3d");
    // Strict import stops on the all-zero file and leaves nothing behind.
    let err = fails(&["import", "--format", "msr-action3d", "--input", input.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(err.contains("a13_s09_e02") && err.contains("--skip-bad"), "{err}");
    assert!(!out.exists());
    let report = ok(&["import", "--format", "msr-action3d", "--input", input.to_str().unwrap(), "--out", out.to_str().unwrap(), "--skip-bad"]);
    assert!(report.contains("skipped 1"), "{report}");
    let v: Value = serde_json::from_str(&ok(&["inspect", out.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!((v["clips"].as_u64(), v["classes"].as_array().unwrap().len(), v["persons"].as_array().unwrap().len()), (Some(566), 20, 10));
    let v: Value = serde_json::from_str(&ok(&["encode", "--data", out.to_str().unwrap(), "--clip", "a01_s01_e01", "--fusion", "body", "--json"])).unwrap();
    assert_eq!(v["images"][0]["channels"], 3);
    assert!(
        fails(&["import", "--format", "msr-action3d", "--input", input.to_str().unwrap(), "--out", out.to_str().unwrap(), "--skip-bad"]).contains("--force")
    );
}

#[test]
fn import_needs_its_format_options() {
    let out = scratch().join("never");
    let err = fails(&["import", "--format", "openpose", "--input", "/tmp", "--out", out.to_str().unwrap()]);
    assert!(err.contains("--clip-list"), "{err}");
    assert!(!out.exists());
}

/// The converted hand models and the decoded test photos (scripts/hand-models.sh), or `None`
/// with a message (a failure under CI).
fn hand_models() -> Option<PathBuf> {
    skelfuse_core::testing::files_in(skelfuse_hands::runtime::default_dir(), &["hand_landmark_full.onnx", "photos/zidane.png"], "run scripts/hand-models.sh")
}

#[test]
fn hands_follow_the_frame_numbers_in_file_names_from_a_dataset_body_to_the_import() {
    let Some(models) = hand_models() else { return };
    let d = common::scratch("hands-numbers");
    // Frames 300-307 of a recording, named with their numbers as the tool that wrote them
    // numbers them; the photo's hand in each.
    let frames = d.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let photo = image::open(models.join("photos/zidane.png")).unwrap().to_rgb8();
    let hand = image::imageops::crop_imm(&photo, 900, 300, 300, 300).to_image();
    let frame = |k: i64| {
        let mut f = image::RgbImage::from_pixel(640, 480, image::Rgb([90, 90, 90]));
        image::imageops::replace(&mut f, &hand, 200 + k, 100);
        f
    };
    for n in 300..308 {
        frame(n - 300).save(frames.join(format!("rec_{n:06}.png"))).unwrap();
    }
    let lines = |p: &Path| -> Vec<Value> { std::fs::read_to_string(p).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect() };
    let probe = d.join("probe.jsonl");
    ok(&["hands", "--frames", frames.to_str().unwrap(), "--out", probe.to_str().unwrap(), "--quiet"]);
    let probed = lines(&probe);
    let numbers: Vec<u64> = probed.iter().map(|l| l["number"].as_u64().unwrap()).collect();
    assert_eq!(numbers, (300..308).collect::<Vec<u64>>());
    let wrist = &probed[0]["hands"][0]["landmarks"][0];
    let (wx, wy) = (wrist[0].as_f64().unwrap(), wrist[1].as_f64().unwrap());
    // OpenPose BODY_25 files in the same numbers: the left wrist (joint 7) 20 px from the hand's
    // wrist, the right one (4) far from it; clips in those numbers.
    let op = d.join("op/rec");
    std::fs::create_dir_all(&op).unwrap();
    for n in 300..308 {
        let k = (n - 300) as f64;
        let mut joints = [320.0, 240.0, 0.9].repeat(25);
        joints[7 * 3..7 * 3 + 2].copy_from_slice(&[wx + k, wy + 20.0]);
        joints[4 * 3..4 * 3 + 2].copy_from_slice(&[600.0, 50.0]);
        let file = json!({"version": 1.3, "people": [{"pose_keypoints_2d": joints}]});
        std::fs::write(op.join(format!("rec_{n:012}_keypoints.json")), file.to_string()).unwrap();
    }
    std::fs::write(d.join("clips.csv"), "rec,300,301,rest,p0\nrec,302,305,reach,p1\n").unwrap();
    let import = |out: &Path, hands: Option<&Path>| {
        let mut args = vec!["import", "--format", "openpose", "--input", op.parent().unwrap().to_str().unwrap(), "--image-size", "640x480"];
        let list = d.join("clips.csv");
        args.extend(["--clip-list", list.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        if let Some(h) = hands {
            args.extend(["--hands", h.to_str().unwrap()]);
        }
        let _ = std::fs::remove_dir_all(out);
        ok(&args);
    };
    let body = d.join("body");
    import(&body, None);
    // The clip's wrists reach the files numbered 302-305, wherever they sit in the folder; the
    // other frames are not searched.
    let hands_dir = d.join("hands");
    std::fs::create_dir_all(&hands_dir).unwrap();
    let out = hands_dir.join("rec.jsonl");
    let spec = format!("{}#rec_302-305", body.display());
    ok(&[
        "hands",
        "--frames",
        frames.to_str().unwrap(),
        "--body",
        &spec,
        "--out",
        out.to_str().unwrap(),
        "--max-dist",
        "60",
        "--crop",
        "400",
        "--no-fill",
        "--quiet",
    ]);
    let got = lines(&out);
    assert_eq!(got.len(), 8);
    for l in &got {
        let n = l["number"].as_u64().unwrap();
        let hands = l["hands"].as_array().unwrap();
        if (302..=305).contains(&n) {
            assert!(hands.len() == 1 && hands[0]["side"] == "left", "frame {n}: {l}");
        } else {
            assert!(hands.is_empty(), "frame {n} is outside the clip: {l}");
        }
    }
    // import --hands attaches line `number` 302 to the clip's first frame (line 302 of a
    // position-numbered reading does not exist).
    let data = d.join("data");
    import(&data, Some(&hands_dir));
    let ds = skelfuse_data::Dataset::open(&data).unwrap();
    let clip = ds.clip_data(ds.find_clip("rec_302-305").unwrap()).unwrap();
    let left = &clip.views[&skelfuse_data::dataset::ViewKey::new(skelfuse_core::Part::LeftHand, 2)];
    for t in 0..4 {
        let want = &got[2 + t]["hands"][0]["landmarks"][5];
        assert_eq!(left.joint(t, 5), &[want[0].as_f64().unwrap() as f32, want[1].as_f64().unwrap() as f32], "clip frame {t}");
    }
    // A folder none of whose numbers is in the clip: refused, naming the numbers.
    let early = d.join("early");
    std::fs::create_dir_all(&early).unwrap();
    for n in 0..3 {
        frame(n).save(early.join(format!("rec_{n:06}.png"))).unwrap();
    }
    let err = fails(&["hands", "--frames", early.to_str().unwrap(), "--body", &spec, "--out", d.join("never.jsonl").to_str().unwrap(), "--quiet"]);
    assert!(err.contains("0-2") && err.contains("302-305") && !d.join("never.jsonl").exists(), "{err}");
}

#[test]
fn hands_around_body_wrists_are_kept_filled_and_attach_to_clips() {
    let Some(models) = hand_models() else { return };
    let d = common::scratch("hands");
    let frames = d.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    // A 12-frame "recording": a real hand (the photo's, which MediaPipe finds) in frames 0-3
    // and 6-11 of a 640 x 480 frame, nothing in frames 4-5.
    let photo = image::open(models.join("photos/zidane.png")).unwrap().to_rgb8();
    let hand = image::imageops::crop_imm(&photo, 900, 300, 300, 300).to_image();
    for t in 0..12 {
        let mut f = image::RgbImage::from_pixel(640, 480, image::Rgb([90, 90, 90]));
        if !(4..6).contains(&t) {
            image::imageops::replace(&mut f, &hand, 200 + t as i64, 100);
        }
        f.save(frames.join(format!("frame_{t:03}.png"))).unwrap();
    }
    // Body wrists: the left one 20 px from where the whole-frame search puts the hand's wrist,
    // the right one far from any hand. The 400 px patch holds the whole hand (about 200 px long
    // here, pointing away from the wrist).
    let probe = d.join("probe.jsonl");
    ok(&["hands", "--frames", frames.to_str().unwrap(), "--out", probe.to_str().unwrap(), "--quiet"]);
    let first: Value = serde_json::from_str(std::fs::read_to_string(&probe).unwrap().lines().next().unwrap()).unwrap();
    let wrist = first["hands"][0]["landmarks"][0].clone();
    let (wx, wy) = (wrist[0].as_f64().unwrap(), wrist[1].as_f64().unwrap());
    let mut body = String::new();
    for t in 0..12 {
        body += &json!({"left": [wx + t as f64, wy + 20.0], "right": [600.0, 50.0], "left_3d": [100.0, -50.0, 1500.0], "right_3d": [400.0, -50.0, 1500.0], "unit": "mm"}).to_string();
        body.push('\n');
    }
    let body_file = d.join("body.jsonl");
    std::fs::write(&body_file, body).unwrap();
    let rec = d.join("hands");
    std::fs::create_dir_all(&rec).unwrap();
    let out = rec.join("p1.jsonl");
    let msg = ok(&[
        "hands",
        "--frames",
        frames.to_str().unwrap(),
        "--body",
        body_file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--max-dist",
        "60",
        "--crop",
        "400",
        "--quiet",
    ]);
    assert!(msg.contains("12 frames, 10 hands found, 2 filled"), "{msg}");
    let lines: Vec<Value> = std::fs::read_to_string(&out).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    for (t, l) in lines.iter().enumerate() {
        let hands = l["hands"].as_array().unwrap();
        assert_eq!(hands.len(), 1, "frame {t}: one hand, at the left wrist");
        assert_eq!(hands[0]["side"], "left");
        assert_eq!(hands[0]["filled"], (4..6).contains(&t), "frame {t}");
        assert_eq!(l["world_frame"], "body");
        // World landmarks sit on the body's wrist, in metres.
        let w = &hands[0]["world"][0];
        assert!((w[0].as_f64().unwrap() - 0.1).abs() < 1e-5 && (w[2].as_f64().unwrap() - 1.5).abs() < 1e-5, "{w}");
    }
    assert_eq!(lines[4]["hands"][0]["landmarks"], lines[3]["hands"][0]["landmarks"], "filled from the most recent earlier frame");
    // Tracked (video mode) instead: the same hands, lost at the gap and found again (how close
    // tracking stays to MediaPipe's is the hands crate's parity test).
    let tracked = d.join("tracked.jsonl");
    let msg = ok(&[
        "hands",
        "--frames",
        frames.to_str().unwrap(),
        "--body",
        body_file.to_str().unwrap(),
        "--out",
        tracked.to_str().unwrap(),
        "--max-dist",
        "60",
        "--crop",
        "400",
        "--tracking",
        "--quiet",
    ]);
    assert!(msg.contains("12 frames, 10 hands found, 2 filled"), "{msg}");
    let tl: Vec<Value> = std::fs::read_to_string(&tracked).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    for (t, l) in tl.iter().enumerate() {
        assert_eq!(l["hands"].as_array().unwrap().len(), 1, "frame {t}");
        assert_eq!((l["hands"][0]["side"].as_str(), l["hands"][0]["filled"].as_bool()), (Some("left"), Some((4..6).contains(&t))), "frame {t}");
    }

    // Import: an Azure Kinect recording p1 of 12 frames and a clip list, with the hands folder.
    let az = d.join("azure");
    std::fs::create_dir_all(&az).unwrap();
    let recording: Vec<Value> = (0..12)
        .map(
            |t| json!({"frame_id": t, "bodies": [{"body_id": 1, "joint_positions": (0..32).map(|j| [j as f64 * 10.0, t as f64, 2000.0]).collect::<Vec<_>>()}]}),
        )
        .collect();
    std::fs::write(az.join("p1.json"), json!({"frames": recording}).to_string()).unwrap();
    std::fs::write(d.join("clips.csv"), "p1,0,6,screw,A\np1,6,6,hold,B\np1,2,6,screw,C\n").unwrap();
    let data = d.join("data");
    ok(&[
        "import",
        "--format",
        "azure-kinect-json",
        "--input",
        az.to_str().unwrap(),
        "--clip-list",
        d.join("clips.csv").to_str().unwrap(),
        "--hands",
        rec.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    let inspect = ok(&["inspect", data.to_str().unwrap()]);
    assert!(inspect.contains("left_hand_2d") && inspect.contains("left_hand_3d"), "{inspect}");

    // A video of the same frames (where Debian's ffmpeg is installed; CI installs it).
    let has_ffmpeg = std::process::Command::new("ffmpeg").arg("-version").output().is_ok_and(|o| o.status.success());
    if has_ffmpeg {
        let video = d.join("frames.mp4");
        let st = std::process::Command::new("ffmpeg")
            .args(["-loglevel", "error", "-y", "-framerate", "10", "-i"])
            .arg(frames.join("frame_%03d.png"))
            .args(["-c:v", "libx264", "-pix_fmt", "yuv420p"])
            .arg(&video)
            .status()
            .unwrap();
        assert!(st.success());
        let msg = ok(&[
            "hands",
            "--frames",
            video.to_str().unwrap(),
            "--body",
            body_file.to_str().unwrap(),
            "--out",
            d.join("video.jsonl").to_str().unwrap(),
            "--max-dist",
            "60",
            "--crop",
            "400",
            "--quiet",
        ]);
        assert!(msg.contains("12 frames, 10 hands found, 2 filled"), "{msg}");
    } else {
        skelfuse_core::testing::skip("the video case: no ffmpeg (apt-get install ffmpeg)");
    }

    // Without the models: how to get them.
    let err = fails(&["hands", "--frames", frames.to_str().unwrap(), "--out", d.join("x.jsonl").to_str().unwrap(), "--models", "/nonexistent"]);
    assert!(err.contains("scripts/hand-models.sh"), "{err}");
    assert!(!d.join("x.jsonl").exists());
}

#[test]
fn hands_over_many_recordings_resume_skip_bad_ones_and_fan_out_to_slurm() {
    let Some(models) = hand_models() else { return };
    let d = common::scratch("hands-many");
    let _ = std::fs::remove_dir_all(&d);
    let videos = d.join("videos");
    // Three 5-frame recordings with the photo's hand at moving places; c's frame 4 is corrupt.
    let photo = image::open(models.join("photos/zidane.png")).unwrap().to_rgb8();
    let hand = image::imageops::crop_imm(&photo, 900, 300, 300, 300).to_image();
    for (r, name) in ["a", "b", "c"].iter().enumerate() {
        let dir = videos.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for t in 0..5 {
            let mut f = image::RgbImage::from_pixel(480, 400, image::Rgb([90, 90, 90]));
            image::imageops::replace(&mut f, &hand, 40 * r as i64 + 5 * t as i64, 50);
            f.save(dir.join(format!("frame_{t:03}.png"))).unwrap();
        }
    }
    std::fs::write(videos.join("c/frame_003.png"), b"\x89PNG not really").unwrap();
    let out = d.join("out");
    let v = videos.to_str().unwrap();
    // Strict: a and b are written, c stops the run with its name and frame.
    let err = fails(&["hands", "--videos", v, "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(err.contains("c: frame 4 (") && err.contains("frame_003.png") && err.contains("--skip-bad"), "{err}");
    assert!(out.join("a.jsonl").exists() && out.join("b.jsonl").exists() && !out.join("c.jsonl").exists());
    // Again with --skip-bad: a and b are not redone, c is reported and skipped.
    let a_before = std::fs::metadata(out.join("a.jsonl")).unwrap().modified().unwrap();
    let o = common::run(&["hands", "--videos", v, "--out", out.to_str().unwrap(), "--skip-bad", "--quiet"]);
    assert!(o.status.success());
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(stderr.contains("2 of 3 recordings already have their output"), "{stderr}");
    assert!(stdout.contains("skipped 1 bad recording") && stdout.contains("c: frame 4"), "{stdout}");
    assert_eq!(std::fs::metadata(out.join("a.jsonl")).unwrap().modified().unwrap(), a_before);
    // Each file is what a single-recording run on one thread writes.
    let single = d.join("single-a.jsonl");
    ok(&["hands", "--frames", videos.join("a").to_str().unwrap(), "--out", single.to_str().unwrap(), "--threads", "1", "--quiet"]);
    assert_eq!(std::fs::read(&single).unwrap(), std::fs::read(out.join("a.jsonl")).unwrap());
    let lines = std::fs::read_to_string(out.join("b.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 5);
    assert!(lines.lines().all(|l| l.contains("\"side\"")), "a hand in every frame of b");

    // A list file, killed with SIGKILL once the first output exists, then run again: the same
    // files as the uninterrupted run.
    std::fs::write(d.join("list.txt"), "# recordings\nvideos/a\nvideos/b\n").unwrap();
    let out2 = d.join("out2");
    let list = d.join("list.txt");
    let mut child =
        common::bin().args(["hands", "--videos", list.to_str().unwrap(), "--out", out2.to_str().unwrap(), "--threads", "1", "--quiet"]).spawn().unwrap();
    let t0 = std::time::Instant::now();
    while !out2.join("a.jsonl").exists() && t0.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    for f in std::fs::read_dir(&out2).unwrap().filter_map(|e| e.ok()) {
        let name = f.file_name().to_string_lossy().into_owned();
        assert!(name == "a.jsonl" || name == "b.jsonl" || name.ends_with(".tmp"), "unexpected {name}");
        if name.ends_with(".jsonl") {
            assert_eq!(std::fs::read(f.path()).unwrap(), std::fs::read(out.join(&name)).unwrap(), "{name} is whole");
        }
    }
    ok(&["hands", "--videos", list.to_str().unwrap(), "--out", out2.to_str().unwrap(), "--quiet"]);
    for name in ["a.jsonl", "b.jsonl"] {
        assert_eq!(std::fs::read(out2.join(name)).unwrap(), std::fs::read(out.join(name)).unwrap(), "{name} after the resumed run");
    }
    // Tracked recordings run several at a time (one per core by default); each file is what
    // one at a time writes.
    let (one_at_a_time, two_at_a_time) = (d.join("tracked-1"), d.join("tracked-2"));
    ok(&["hands", "--videos", list.to_str().unwrap(), "--out", one_at_a_time.to_str().unwrap(), "--tracking", "--recordings", "1", "--quiet"]);
    ok(&["hands", "--videos", list.to_str().unwrap(), "--out", two_at_a_time.to_str().unwrap(), "--tracking", "--recordings", "2", "--quiet"]);
    for name in ["a.jsonl", "b.jsonl"] {
        let one = std::fs::read(one_at_a_time.join(name)).unwrap();
        assert_eq!(one, std::fs::read(two_at_a_time.join(name)).unwrap(), "{name}: 2 recordings in flight");
        assert_eq!(String::from_utf8_lossy(&one).lines().count(), 5);
    }
    // With several in flight, a failing recording still stops the run with its name and frame
    // and the others' files are whole.
    let out5 = d.join("out5");
    let err = fails(&["hands", "--videos", v, "--out", out5.to_str().unwrap(), "--tracking", "--recordings", "3", "--quiet"]);
    assert!(err.contains("c: frame 4 (") && err.contains("--skip-bad"), "{err}");
    assert!(!out5.join("c.jsonl").exists());
    for name in ["a.jsonl", "b.jsonl"] {
        assert_eq!(std::fs::read(out5.join(name)).unwrap(), std::fs::read(two_at_a_time.join(name)).unwrap(), "{name} beside a failing recording");
    }
    // Bodies from a folder of <name>.jsonl: a's wrists where the whole-frame search found its
    // hand; b has no body file, which --skip-bad reports.
    let bodies = d.join("bodies");
    std::fs::create_dir_all(&bodies).unwrap();
    let mut body = String::new();
    for l in std::fs::read_to_string(out.join("a.jsonl")).unwrap().lines() {
        let v: Value = serde_json::from_str(l).unwrap();
        let w = &v["hands"][0]["landmarks"][0];
        body += &json!({"left": [w[0], w[1]], "right": null}).to_string();
        body.push('\n');
    }
    std::fs::write(bodies.join("a.jsonl"), body).unwrap();
    let out4 = d.join("out4");
    let msg = ok(&["hands", "--videos", list.to_str().unwrap(), "--out", out4.to_str().unwrap(), "--body", bodies.to_str().unwrap(), "--skip-bad", "--quiet"]);
    assert!(msg.contains("b: no body file"), "{msg}");
    let a4: Vec<Value> = std::fs::read_to_string(out4.join("a.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(a4.len(), 5);
    assert!(a4.iter().all(|f| f["hands"].as_array().unwrap().len() == 1 && f["hands"][0]["side"] == "left"), "the hand at the body's left wrist");
    assert!(!out4.join("b.jsonl").exists());
    // One recording (a Slurm task), and the job-array script.
    let out3 = d.join("out3");
    ok(&["hands", "--videos", list.to_str().unwrap(), "--out", out3.to_str().unwrap(), "--only", "1", "--quiet"]);
    assert!(!out3.join("a.jsonl").exists() && out3.join("b.jsonl").exists());
    let script = d.join("hands.sbatch");
    let msg = ok(&[
        "hands",
        "--videos",
        list.to_str().unwrap(),
        "--out",
        out3.to_str().unwrap(),
        "--emit-slurm",
        script.to_str().unwrap(),
        "--sbatch=--time=01:00:00",
    ]);
    assert!(msg.contains("2 array tasks"), "{msg}");
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(text.contains("--array=0-1") && text.contains("--only \"$SLURM_ARRAY_TASK_ID\"") && text.contains("#SBATCH --time=01:00:00"), "{text}");
    assert!(fails(&["hands", "--videos", list.to_str().unwrap(), "--out", out3.to_str().unwrap(), "--only", "2"]).contains("--only 2"));
}

/// Runs ffmpeg (Debian's; CI installs it) with `args`, or `None` with a message (a failure
/// under CI) where it is missing.
fn ffmpeg(args: &[&str]) -> Option<()> {
    let Ok(o) = std::process::Command::new("ffmpeg").args(["-loglevel", "error", "-y"]).args(args).output() else {
        skelfuse_core::testing::skip("no ffmpeg (apt-get install ffmpeg)");
        return None;
    };
    assert!(o.status.success(), "ffmpeg {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    Some(())
}

#[test]
fn a_video_is_estimated_as_the_frames_ffmpeg_extracts_from_it() {
    let Some(models) = hand_models() else { return };
    let d = common::scratch("hands-video");
    let _ = std::fs::remove_dir_all(&d);
    // Eight frames of the photo's hand moving, as an H.264 video (yuv420p, as cameras record).
    let photo = image::open(models.join("photos/zidane.png")).unwrap().to_rgb8();
    let hand = image::imageops::crop_imm(&photo, 900, 300, 300, 300).to_image();
    let made = d.join("made");
    std::fs::create_dir_all(&made).unwrap();
    for t in 0..8 {
        let mut f = image::RgbImage::from_pixel(480, 400, image::Rgb([90, 90, 90]));
        image::imageops::replace(&mut f, &hand, 20 + 12 * t as i64, 50 + 4 * t as i64);
        f.save(made.join(format!("frame_{t:03}.png"))).unwrap();
    }
    let video = d.join("moving.mp4");
    let (v, made_pattern) = (video.to_str().unwrap(), made.join("frame_%03d.png"));
    if ffmpeg(&["-framerate", "10", "-i", made_pattern.to_str().unwrap(), "-c:v", "libx264", "-pix_fmt", "yuv420p", v]).is_none() {
        return;
    }
    // The same video cut into PNG files by ffmpeg, named as the streamed frames are.
    let cut = d.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    ffmpeg(&["-i", v, cut.join("frame_%06d.png").to_str().unwrap()]).unwrap();
    assert_eq!(std::fs::read_dir(&cut).unwrap().count(), 8);
    for mode in ["--tracking", "--no-tracking"] {
        let (streamed, from_files) = (d.join(format!("streamed{mode}.jsonl")), d.join(format!("files{mode}.jsonl")));
        let msg = ok(&["hands", "--frames", v, "--out", streamed.to_str().unwrap(), mode, "--quiet"]);
        assert!(msg.contains("8 frames"), "{msg}");
        ok(&["hands", "--frames", cut.to_str().unwrap(), "--out", from_files.to_str().unwrap(), mode, "--quiet"]);
        // The same lines but for the numbers: a video's frames count from 0 (as OpenPose numbers
        // a video's), ffmpeg's files from the 1 in their names.
        let numbered = |p: &Path| -> (String, Vec<u64>) {
            let mut numbers = Vec::new();
            let mut text = String::new();
            for l in std::fs::read_to_string(p).unwrap().lines() {
                let mut v: Value = serde_json::from_str(l).unwrap();
                numbers.push(v.as_object_mut().unwrap().remove("number").unwrap().as_u64().unwrap());
                text += &v.to_string();
                text.push('\n');
            }
            (text, numbers)
        };
        let ((text, from_video), (files_text, from_names)) = (numbered(&streamed), numbered(&from_files));
        assert_eq!(text, files_text, "{mode}: the video streamed and its frames as files");
        assert_eq!((from_video, from_names), ((0..8).collect(), (1..9).collect()));
        assert!(text.lines().all(|l| l.contains("\"side\"")), "{mode}: a hand in every frame");
        assert!(std::fs::read_to_string(&streamed).unwrap().starts_with("{\"frame\":\"frame_000001.png\",\"number\":0,"), "{text}");
    }
    // A body file one line short: the frame without a skeleton is named, and nothing written.
    let body = d.join("body.jsonl");
    std::fs::write(&body, "{\"left\": [100, 300], \"right\": null}\n".repeat(7)).unwrap();
    let out = d.join("short-body.jsonl");
    let err = fails(&["hands", "--frames", v, "--body", body.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(err.contains("frame 8 (") && err.contains("moving.mp4") && err.contains("no body skeleton"), "{err}");
    assert!(!out.exists());
    // One line too many: the counts are compared once the video is decoded.
    std::fs::write(&body, "{\"left\": [100, 300], \"right\": null}\n".repeat(9)).unwrap();
    let err = fails(&["hands", "--frames", v, "--body", body.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(err.contains("8 frames but 9 body skeletons"), "{err}");
    assert!(!out.exists());
    // A file that is no video, among good recordings: named, skipped with --skip-bad, the
    // others written.
    let many = d.join("many");
    std::fs::create_dir_all(&many).unwrap();
    std::fs::copy(&video, many.join("good.mp4")).unwrap();
    std::fs::write(many.join("broken.mp4"), b"not a video at all").unwrap();
    let outs = d.join("outs");
    let err = fails(&["hands", "--videos", many.to_str().unwrap(), "--out", outs.to_str().unwrap(), "--recordings", "1", "--quiet"]);
    assert!(err.contains("broken") && err.contains("ffmpeg could not decode it"), "{err}");
    let msg = ok(&["hands", "--videos", many.to_str().unwrap(), "--out", outs.to_str().unwrap(), "--skip-bad", "--quiet"]);
    assert!(msg.contains("skipped 1 bad recording") && msg.contains("broken"), "{msg}");
    assert!(!outs.join("broken.jsonl").exists());
    assert_eq!(std::fs::read_to_string(outs.join("good.jsonl")).unwrap(), std::fs::read_to_string(d.join("streamed--tracking.jsonl")).unwrap());
}

#[test]
fn a_closed_stdout_ends_skelfuse_quietly() {
    // `skelfuse ... | head -1`: the reader goes away before skelfuse writes; skelfuse must end by
    // SIGPIPE, as Unix tools do, not panic with status 101.
    use std::os::unix::process::ExitStatusExt;
    let mut child = common::bin().args(["inspect", d()]).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(libc_sigpipe()), "{:?}: {stderr}", out.status);
}

#[test]
fn a_closed_stderr_or_a_closed_descriptor_does_not_panic() {
    use std::os::unix::process::ExitStatusExt;
    // An error message written into a pipe nobody reads: ended by SIGPIPE, not a panic (101).
    let mut child =
        common::bin().args(["inspect", "/nonexistent/dataset"]).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert_ne!(status.code(), Some(101), "{status:?}");
    assert!(status.signal() == Some(libc_sigpipe()) || status.code() == Some(1), "{status:?}");
    // Closed descriptors (`>&- 2>&-`): the normal exit status.
    let sh = |redir: &str, args: &str| {
        std::process::Command::new("sh").arg("-c").arg(format!("\"$0\" {args} {redir}")).arg(env!("CARGO_BIN_EXE_skelfuse")).status().unwrap()
    };
    assert_eq!(sh(">&- 2>&-", &format!("inspect {}", d())).code(), Some(0));
    assert_eq!(sh(">&- 2>&-", "inspect /nonexistent/dataset").code(), Some(1));
}

fn libc_sigpipe() -> i32 {
    13 // SIGPIPE on Linux
}

/// Exit status and stderr of a run expected to fail.
fn refused(args: &[&str]) -> (i32, String) {
    let out = common::run(args);
    assert!(!out.status.success(), "skelfuse {args:?} should fail");
    (out.status.code().unwrap_or(-1), String::from_utf8(out.stderr).unwrap())
}

#[test]
fn invalid_parameter_values_are_refused_at_parse_time_with_the_valid_ones() {
    let (code, err) = refused(&["encode", "--data", d(), "--clip", "#0", "--fusion", "stacked-s9"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("stacked-s9") && err.contains("stacked-s8") && err.contains("multi3"), "{err}");
    let (code, err) = refused(&["encode", "--data", d(), "--clip", "#0", "--fusion", "body", "--select", "body4d"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("body3d+hands2d"), "{err}");
    let (code, err) = refused(&["bench-step", "--arch", "resnet34"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("resnet50") && err.contains("swinv2_t"), "{err}");
    let (code, err) = refused(&["bench-step", "--arch", "resnet18", "--device", "tpu"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("cuda") && err.contains("auto"), "{err}");
    let (code, err) =
        refused(&["import", "--format", "openpose", "--input", "/tmp", "--out", "/tmp/never", "--clip-list", "x.csv", "--image-size", "1920by1080"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("WIDTHxHEIGHT"), "{err}");
    let help = ok(&["encode", "--help"]);
    assert!(help.contains("stacked-s4") && help.contains("body2d+hands3d"), "{help}");
}

/// The allocator serves libtorch's tensors and keeps freed memory (BENCHMARKS.md: a training
/// step on the fused graph took 1.3x as long with glibc's, which gives large buffers back on
/// every free); `MIMALLOC_PURGE_DELAY` still sets the option, which checks the option's index.
#[test]
fn the_allocator_serves_libtorch_and_keeps_freed_memory() {
    let args = ["bench-step", "--arch", "stgcn", "--layout", "coco_17", "--batch", "1", "--persons", "1", "--frames", "8", "--steps", "1", "--device", "cpu"];
    let t: Value = serde_json::from_str(&ok(&args)).unwrap();
    let a = &t["allocator"];
    assert_eq!(a["name"], "mimalloc", "{t}");
    assert_eq!(a["purge_delay_ms"], -1, "{t}");
    assert_eq!(a["serves_libtorch"], true, "{t}");
    assert!(a["version"].as_i64().unwrap() >= 30000, "{t}");
    assert_eq!(t["step_s"].as_array().map(Vec::len), Some(1), "{t}");
    // libtorch alone is over 100 MiB resident.
    assert!(t["peak_rss_mb"].as_f64().unwrap() > 100.0, "{t}");
    let out = common::bin().args(args).env("MIMALLOC_PURGE_DELAY", "1234").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(t["allocator"]["purge_delay_ms"], 1234, "{t}");
}

#[test]
fn one_fusion_spelling_works_wherever_a_fusion_is_named() {
    let json =
        |args: &[&str]| -> Value { serde_json::from_str(&ok(&[&["encode", "--data", d(), "--clip", "#0", "--size", "64", "--json"], args].concat())).unwrap() };
    let a = json(&["--fusion", "stacked-s4"]);
    assert_eq!(a["fusion"], "stacked-s4");
    assert_eq!(a["images"][0]["height"], 64 + 42 * 4);
    // The synonym gives the same.
    assert_eq!(json(&["--fusion", "stacked", "--scale", "4"]), a);
    // The demo config names it so, and a sweep grid too.
    let cfg = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    assert!(cfg.contains("fusion = \"stacked-s4\"") && !cfg.contains("scale ="), "{cfg}");
    let t: Value =
        serde_json::from_str(&ok(&["bench-stream", "--arch", "resnet18", "--size", "32", "--fusion", "stacked-s2", "--window", "8", "--windows", "1"]))
            .unwrap();
    assert_eq!((t["fusion"].as_str(), t["arch"].as_str()), (Some("stacked-s2"), Some("resnet18")));
}

#[test]
fn a_config_or_run_in_the_old_spelling_says_what_to_write() {
    let dir = scratch().join("old-style");
    std::fs::create_dir_all(&dir).unwrap();
    let base = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    let write = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let old = write("old.toml", base.replace("fusion = \"stacked-s4\"", "fusion = \"stacked\"\nscale = 4"));
    let err = fails(&["train", "--config", old.to_str().unwrap(), "--data", d()]);
    assert!(err.contains("old.toml") && err.contains("fusion = \"stacked-s4\""), "{err}");
    let bad_arch = write("arch.toml", base.replace("arch = \"resnet18\"", "arch = \"resnet34\""));
    let err = fails(&["train", "--config", bad_arch.to_str().unwrap(), "--data", d()]);
    assert!(err.contains("resnet34") && err.contains("resnet18") && err.contains("swinv2_t"), "{err}");
    let bad_fusion = write("fusion.toml", base.replace("stacked-s4", "stacked-s9"));
    let err = fails(&["train", "--config", bad_fusion.to_str().unwrap(), "--data", d()]);
    assert!(err.contains("stacked-s9") && err.contains("stacked-s8"), "{err}");
    // A run directory whose normalization.json writes the fusion as an object.
    let run = dir.join("old-run");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("config.toml"), &base).unwrap();
    let enc = serde_json::json!({"selection": "body3d+hands3d", "encode": {"fusion": {"fusion": "stacked", "scale": 4}, "width": 64, "height": 64, "range": "byte"}, "stats": {}, "classes": [], "channels": 3});
    std::fs::write(run.join("normalization.json"), enc.to_string()).unwrap();
    std::fs::write(run.join("best.safetensors"), b"").unwrap();
    let err = fails(&["predict", "--run", run.to_str().unwrap(), "--data", d(), "--clip", "#0"]);
    assert!(err.contains("normalization.json") && err.contains("\"stacked-s4\""), "{err}");
}

#[test]
fn import_options_belong_to_their_format() {
    let out = scratch().join("never-2");
    // An option of another format is refused when the arguments are parsed.
    let (code, err) = refused(&["import", "--format", "msr-action3d", "--input", "/tmp", "--out", out.to_str().unwrap(), "--camera", "dev1"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--camera"), "{err}");
    let (code, err) = refused(&["import", "pyskl", "--input", "/tmp/x.pkl", "--out", out.to_str().unwrap(), "--hands", "h.json"]);
    assert_eq!(code, 2, "{err}");
    assert!(!out.exists());
    // Each format's help lists its own options.
    let help = ok(&["import", "openpose", "--help"]);
    assert!(help.contains("--clip-list") && help.contains("--image-size") && !help.contains("--pose-method"), "{help}");
    let help = ok(&["import", "--help"]);
    assert!(help.contains("msr-action3d") && help.contains("ikea-asm"), "{help}");
}

#[test]
fn classes_order_the_labels_of_every_format() {
    let Some(data) = shared_data() else { return };
    let dir = scratch().join("msr-classes");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let input = data.join("msr_action3d");
    let first = dir.join("first");
    ok(&["import", "msr-action3d", "--input", input.to_str().unwrap(), "--out", first.to_str().unwrap(), "--skip-bad"]);
    let v: Value = serde_json::from_str(&ok(&["inspect", first.to_str().unwrap(), "--json"])).unwrap();
    let mut names: Vec<String> = v["classes"].as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    names.reverse();
    let list = dir.join("classes.txt");
    std::fs::write(&list, names.join("\n")).unwrap();
    let second = dir.join("second");
    ok(&[
        "import",
        "--format",
        "msr-action3d",
        "--input",
        input.to_str().unwrap(),
        "--out",
        second.to_str().unwrap(),
        "--skip-bad",
        "--classes",
        list.to_str().unwrap(),
    ]);
    let v: Value = serde_json::from_str(&ok(&["inspect", second.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(v["classes"], json!(names));
    // A label missing from the list is an error naming it.
    std::fs::write(&list, names[1..].join("\n")).unwrap();
    let err = fails(&[
        "import",
        "msr-action3d",
        "--input",
        input.to_str().unwrap(),
        "--out",
        dir.join("third").to_str().unwrap(),
        "--skip-bad",
        "--classes",
        list.to_str().unwrap(),
    ]);
    assert!(err.contains(&names[0]) && err.contains("class list"), "{err}");
}

fn pose_models() -> Option<PathBuf> {
    skelfuse_core::testing::files_in(
        skelfuse_hands::runtime::default_dir(),
        &["pose_landmark_full.onnx", "hand_recrop.onnx", "photos/bus.png"],
        "run scripts/hand-models.sh",
    )
}

/// From a folder of videos and a labels file to a trained run: `holistic --videos`, `import
/// pose`, `train` with stacked-s8 on the 3D body and 2D hands, `eval`; and what goes wrong on
/// the way is refused with the recording and frame named.
#[test]
fn videos_become_a_dataset_through_holistic_and_train() {
    let Some(models) = pose_models() else { return };
    let d = common::scratch("holistic-videos");
    let _ = std::fs::remove_dir_all(&d);
    let (frames, videos, labels) = (d.join("frames"), d.join("videos"), d.join("labels"));
    for p in [&videos, &labels] {
        std::fs::create_dir_all(p).unwrap();
    }
    // Two 20-frame videos of people (400 x 600 windows panning over the photo), each labelled
    // reach, screw, reach, screw in runs of 5 frames.
    let photo = image::open(models.join("photos/bus.png")).unwrap().to_rgb8();
    for (r, name) in ["worker_a", "worker_b"].iter().enumerate() {
        let dir = frames.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for t in 0..20u32 {
            image::imageops::crop_imm(&photo, 190 + 10 * r as u32 + 2 * t, 400, 400, 600).to_image().save(dir.join(format!("f{t:03}.png"))).unwrap();
        }
        let v = videos.join(format!("{name}.mkv"));
        if ffmpeg(&["-framerate", "30", "-i", dir.join("f%03d.png").to_str().unwrap(), "-c:v", "ffv1", v.to_str().unwrap()]).is_none() {
            return;
        }
        let text: String = (0..20).map(|t| if (t / 5) % 2 == 0 { "reach\n" } else { "screw\n" }).collect();
        std::fs::write(labels.join(format!("{name}.txt")), text).unwrap();
    }
    std::fs::write(videos.join("notes.txt"), "not a video").unwrap();
    let est = d.join("estimates");
    let out = ok(&["holistic", "--videos", videos.to_str().unwrap(), "--out", est.to_str().unwrap(), "--quiet"]);
    assert!(out.contains("2 recordings done (2 now, 0 before), 40 frames"), "{out}");
    let lines = std::fs::read_to_string(est.join("worker_a.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 20);
    let first: Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert_eq!(first["frame"], "frame_000001.png");
    assert_eq!(first["pose"]["landmarks"].as_array().unwrap().len(), 33);
    assert!(first["hands"].is_array() && first["world_frame"] == "hand", "{first}");
    // The same lines as `pose` for the body (holistic's pose is MediaPipe Pose).
    let pose_only = d.join("pose-a.jsonl");
    ok(&["pose", "--frames", videos.join("worker_a.mkv").to_str().unwrap(), "--out", pose_only.to_str().unwrap(), "--quiet"]);
    let p: Value = serde_json::from_str(std::fs::read_to_string(&pose_only).unwrap().lines().next().unwrap()).unwrap();
    assert_eq!(p["pose"], first["pose"]);

    std::fs::write(d.join("split.csv"), "worker_a,train\nworker_b,test\n").unwrap();
    let data = d.join("data");
    let out = ok(&[
        "import",
        "pose",
        "--input",
        est.to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--split-file",
        d.join("split.csv").to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(out.contains("imported 8 clips, 2 classes"), "{out}");
    let info: Value = serde_json::from_str(&ok(&["inspect", data.to_str().unwrap(), "--json"])).unwrap();
    let views = info.to_string();
    for v in ["body_2d", "body_3d", "left_hand_2d", "right_hand_2d", "left_hand_3d", "right_hand_3d"] {
        assert!(views.contains(v), "{v} in {info}");
    }
    let cfg = d.join("tiny.toml");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    let text = text
        .replace("fusion = \"stacked-s4\"", "fusion = \"stacked-s8\"")
        .replace("dir = \"out/demo/dataset\"", "dir = \"out/demo/dataset\"\nselect = \"body3d+hands2d\"")
        .replace("size = 64", "size = 32")
        .replace("epochs = 24", "epochs = 2")
        .replace("batch_size = 16", "batch_size = 2")
        .replace("device = \"auto\"", "device = \"cpu\"");
    std::fs::write(&cfg, text).unwrap();
    let run = d.join("run");
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    let results: Value = serde_json::from_str(&std::fs::read_to_string(run.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["status"], "ok", "{results}");
    let eval = ok(&["eval", "--run", run.to_str().unwrap(), "--data", data.to_str().unwrap()]);
    assert!(eval.contains("test") && eval.to_lowercase().contains("acc"), "{eval}");

    // A corrupt video is named; with --skip-bad the others are still done.
    std::fs::write(videos.join("worker_c.mkv"), b"\x1a\x45\xdf\xa3 not a video").unwrap();
    let est2 = d.join("estimates2");
    let err = fails(&["pose", "--videos", videos.to_str().unwrap(), "--out", est2.to_str().unwrap(), "--quiet"]);
    assert!(err.contains("worker_c") && err.contains("--skip-bad"), "{err}");
    let o = ok(&["pose", "--videos", videos.to_str().unwrap(), "--out", est2.to_str().unwrap(), "--skip-bad", "--quiet"]);
    assert!(o.contains("skipped 1 bad recording") && o.contains("worker_c"), "{o}");
    assert!(est2.join("worker_a.jsonl").exists() && est2.join("worker_b.jsonl").exists() && !est2.join("worker_c.jsonl").exists());
    // A frame without a person is "pose": null, not an error.
    let grey = d.join("grey");
    std::fs::create_dir_all(&grey).unwrap();
    image::RgbImage::from_pixel(320, 240, image::Rgb([128; 3])).save(grey.join("f0.png")).unwrap();
    let g = d.join("grey.jsonl");
    ok(&["pose", "--frames", grey.to_str().unwrap(), "--out", g.to_str().unwrap(), "--quiet"]);
    assert!(std::fs::read_to_string(&g).unwrap().contains("\"pose\":null"));
    // The Slurm script runs the command it was made by.
    let script = d.join("holistic.sh");
    ok(&["holistic", "--videos", videos.to_str().unwrap(), "--out", est.to_str().unwrap(), "--emit-slurm", script.to_str().unwrap()]);
    let s = std::fs::read_to_string(&script).unwrap();
    assert!(s.contains(" holistic --videos ") && s.contains("--array=0-2"), "{s}");
}

/// Recordings to evaluate a run trained elsewhere on: IKEA ASM segments that are all
/// `testing` import (with a note) and cannot train; a BISINDO7 subset imported as test only is
/// evaluated and predicted with the run's own normalization, its two classes matched by name
/// to the run's seven.
#[test]
fn a_dataset_without_training_clips_is_evaluated_with_a_run_trained_elsewhere() {
    let Some(shared) = common::shared_data() else { return };
    let d = common::scratch("test-only");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    // IKEA ASM: the real annotations with the scan whose predictions are here made `testing`.
    let ikea = d.join("ikea");
    std::fs::create_dir_all(&ikea).unwrap();
    let real = shared.join("real_formats/ikea_asm");
    let mut seg: Value = serde_json::from_str(&std::fs::read_to_string(real.join("gt_segments.json")).unwrap()).unwrap();
    for (_, v) in seg["database"].as_object_mut().unwrap() {
        v["subset"] = "testing".into();
    }
    std::fs::write(ikea.join("gt_segments.json"), seg.to_string()).unwrap();
    std::os::unix::fs::symlink(real.join("Kallax_Shelf_Drawer"), ikea.join("Kallax_Shelf_Drawer")).unwrap();
    let ikea_data = d.join("ikea-data");
    let out = ok(&["import", "ikea-asm", "--input", ikea.to_str().unwrap(), "--out", ikea_data.to_str().unwrap(), "--skip-bad"]);
    assert!(out.contains("can only be evaluated"), "{out}");
    let info: Value = serde_json::from_str(&ok(&["inspect", ikea_data.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(info["split_clips"], serde_json::json!({"test": 1}), "{info}");
    let cfg = d.join("tiny.toml");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    let text = text.replace("size = 64", "size = 32").replace("epochs = 24", "epochs = 1").replace("device = \"auto\"", "device = \"cpu\"");
    std::fs::write(&cfg, text.replace("dir = \"out/demo/dataset\"", "dir = \"out/demo/dataset\"\nselect = \"body2d+hands2d\"")).unwrap();
    let err = fails(&["train", "--config", cfg.to_str().unwrap(), "--data", ikea_data.to_str().unwrap(), "--out", d.join("no-run").to_str().unwrap()]);
    assert!(err.contains("no training split") && err.contains("test") && err.contains("eval --run"), "{err}");
    assert!(!d.join("no-run").join("config.toml").exists());

    // A run on the whole of BISINDO7; ten sequences of two signs imported as test only.
    let bisindo = shared.join("bisindo7/MP_Data");
    let full = d.join("bisindo7");
    ok(&["import", "mediapipe-npy", "--input", bisindo.to_str().unwrap(), "--out", full.to_str().unwrap()]);
    let run = d.join("run");
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", full.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    let sub = d.join("two-signs");
    let mut split = String::new();
    for sign in ["pagi", "hello"] {
        for q in 0..5 {
            let (from, to) = (bisindo.join(sign).join(q.to_string()), sub.join(sign).join(q.to_string()));
            std::fs::create_dir_all(&to).unwrap();
            for f in std::fs::read_dir(&from).unwrap().flatten() {
                std::fs::copy(f.path(), to.join(f.file_name())).unwrap();
            }
            split += &format!("{sign}/{q},test\n");
        }
    }
    std::fs::write(d.join("split.csv"), split).unwrap();
    let sub_data = d.join("two-signs-data");
    let out = ok(&[
        "import",
        "mediapipe-npy",
        "--input",
        sub.to_str().unwrap(),
        "--out",
        sub_data.to_str().unwrap(),
        "--split-file",
        d.join("split.csv").to_str().unwrap(),
    ]);
    assert!(out.contains("can only be evaluated"), "{out}");
    let manifest: Value = serde_json::from_str(&std::fs::read_to_string(sub_data.join("manifest.json")).unwrap()).unwrap();
    assert!(manifest["normalization"].is_null(), "no normalization of its own");
    let (r, s) = (run.to_str().unwrap(), sub_data.to_str().unwrap());
    let m: Value = serde_json::from_str(&ok(&["eval", "--run", r, "--data", s, "--split", "test", "--json"])).unwrap();
    assert_eq!(m["samples"], 10);
    // The same clips predicted in the run's own dataset and in this one: the same probabilities
    // (the run's normalization), and eval's top-1 is the share of them whose top class is the
    // clip's sign.
    let mut right = 0;
    for sign in ["pagi", "hello"] {
        for q in 0..5 {
            let id = format!("{sign}/{q}");
            let here: Value = serde_json::from_str(&ok(&["predict", "--run", r, "--data", s, "--clip", &id, "--json"])).unwrap();
            let there: Value = serde_json::from_str(&ok(&["predict", "--run", r, "--data", full.to_str().unwrap(), "--clip", &id, "--json"])).unwrap();
            assert_eq!(here["top"][0]["class"], there["top"][0]["class"], "{id}");
            let (p, q2) = (here["top"][0]["probability"].as_f64().unwrap(), there["top"][0]["probability"].as_f64().unwrap());
            assert!((p - q2).abs() < 1e-6, "{id}: {here} vs {there}");
            right += usize::from(here["top"][0]["class"] == sign);
        }
    }
    assert!((m["top1"].as_f64().unwrap() - right as f64 / 10.0).abs() < 1e-9, "{m} vs {right} of 10");
    // Evaluating a dataset of other views is refused naming the view.
    let err = fails(&["eval", "--run", r, "--data", ikea_data.to_str().unwrap(), "--split", "test"]);
    assert!(err.contains("body_2d") && err.contains("coco_17"), "{err}");
}

/// The string literals of a Rust source, with the line each starts on (comments, char
/// literals and lifetimes skipped; raw strings and escapes understood).
fn string_literals(src: &str) -> Vec<(usize, String)> {
    let b = src.as_bytes();
    let (mut i, mut line, mut out) = (0, 1, Vec::new());
    while i < b.len() {
        match b[i] {
            b'\n' => line += 1,
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
                continue;
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let end = src[i + 2..].find("*/").map_or(b.len(), |e| i + 2 + e + 2);
                line += src[i..end].matches('\n').count();
                i = end;
                continue;
            }
            // A char literal ('x', '\n', '"'); a lifetime ('a) has no closing quote after one char.
            b'\'' => {
                if b.get(i + 1) == Some(&b'\\') {
                    i += src[i + 2..].find('\'').map_or(b.len(), |e| e + 3);
                    continue;
                }
                let ch = src[i + 1..].chars().next().map_or(1, char::len_utf8);
                if b.get(i + 1 + ch) == Some(&b'\'') {
                    i += ch + 2;
                    continue;
                }
            }
            b'r' if (b.get(i + 1) == Some(&b'"') || b.get(i + 1) == Some(&b'#')) && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')) => {
                let hashes = b[i + 1..].iter().take_while(|&&c| c == b'#').count();
                if b.get(i + 1 + hashes) == Some(&b'"') {
                    let close = format!("\"{}", "#".repeat(hashes));
                    let start = i + 2 + hashes;
                    let end = src[start..].find(&close).map_or(b.len(), |e| start + e);
                    out.push((line, src[start..end].to_string()));
                    line += src[start..end].matches('\n').count();
                    i = end + close.len();
                    continue;
                }
            }
            b'"' => {
                let (start, mut j) = (i + 1, i + 1);
                while j < b.len() && b[j] != b'"' {
                    j += if b[j] == b'\\' { 2 } else { 1 };
                }
                out.push((line, src[start..j.min(b.len())].to_string()));
                line += src[start..j.min(b.len())].matches('\n').count();
                i = j + 1;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    out
}

/// A command-line flag in `text`: `--name` at the start or after a space or bracket.
fn flag_in(text: &str) -> Option<&str> {
    let b = text.as_bytes();
    (0..b.len().saturating_sub(2)).find_map(|i| {
        let starts = i == 0 || matches!(b[i - 1], b' ' | b'(' | b'[' | b'`' | b'\'' | b'"' | b',' | b'\n' | b'\t');
        (starts && b[i] == b'-' && b[i + 1] == b'-' && b[i + 2].is_ascii_lowercase()).then(|| {
            let end = text[i + 2..].find(|c: char| !(c.is_ascii_alphanumeric() || c == '-')).map_or(text.len(), |e| i + 2 + e);
            &text[i..end]
        })
    })
}

#[test]
fn the_source_scan_finds_flags_in_strings_and_not_in_comments() {
    let src = "// pass --force\nlet a = 'x'; fn f<'a>(s: &'a str) {}\nlet s = \"use \\\"--out\\\" here\";\n/* --skip */ let r = r#\"x --resume\"#; let q = '\"'; let t = \"a -- b, x--y\";";
    let found: Vec<(usize, Option<String>)> = string_literals(src).iter().map(|(l, s)| (*l, flag_in(s).map(str::to_string))).collect();
    assert_eq!(found, [(3, Some("--out".to_string())), (4, Some("--resume".to_string())), (4, None)]);
}

/// Library crates say what went wrong in terms of settings, values and files; the binary alone
/// maps typed errors to its flags (`hint` in main.rs). The one exception is the `import`
/// arguments module (skelfuse-data's `import/cli.rs`), which *is* the flag parser that the
/// binary and the Python package's `import_dataset` share.
#[test]
fn library_crates_name_no_command_line_flags() {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let allowed = [Path::new("skelfuse-data/src/import/cli.rs")];
    let mut found = Vec::new();
    let mut files = 0;
    for krate in ["skelfuse-core", "skelfuse-data", "skelfuse-hands", "skelfuse-nn", "skelfuse-py"] {
        let mut stack = vec![crates.join(krate).join("src")];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).unwrap().flatten() {
                let path = entry.path();
                if path.is_dir() {
                    stack.push(path);
                    continue;
                }
                let rel = path.strip_prefix(&crates).unwrap();
                if path.extension().is_none_or(|e| e != "rs") || allowed.contains(&rel) {
                    continue;
                }
                files += 1;
                for (line, lit) in string_literals(&std::fs::read_to_string(&path).unwrap()) {
                    if let Some(flag) = flag_in(&lit) {
                        found.push(format!("{}:{line}: {flag} in {lit:?}", rel.display()));
                    }
                }
            }
        }
    }
    assert!(files > 50, "{files} library sources scanned");
    assert!(found.is_empty(), "library strings that name command-line flags (say what is wrong; map it to a flag in the binary's hint):\n{}", found.join("\n"));
}

/// CI runs the README's test command as it is written there (a step it leaves out would
/// otherwise pass CI unnoticed).
#[test]
fn ci_runs_the_readme_test_command() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let ci = std::fs::read_to_string(root.join(".ci/run")).unwrap();
    let command = readme.lines().find(|l| l.starts_with("scripts/hand-models.sh && ")).expect("the README's test command");
    assert!(command.contains("cargo test") && command.contains("scripts/install-check.sh"), "{command}");
    assert!(ci.lines().any(|l| l.trim() == command), ".ci/run does not run the README's test command {command:?}");
}

/// The README's first command, as `scripts/readme-command.sh first` reads it from README.md, is
/// what `.ci/run` builds first: no step before it builds anything (only `cargo fmt`, and set-up
/// in the background that runs no cargo), so that a binary or step the first command needs but
/// does not build fails CI. (CI was green once while that command failed on a fresh clone:
/// CI's own build had built the binary the command ran.)
#[test]
fn ci_runs_the_readme_first_command_first() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = std::process::Command::new("bash").arg(root.join("scripts/readme-command.sh")).arg("first").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let first = String::from_utf8(out.stdout).unwrap().trim().to_string();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    assert!(readme.lines().any(|l| l == first) && first.contains("cargo run") && first.ends_with(" demo"), "{first:?}");
    let ci = std::fs::read_to_string(root.join(".ci/run")).unwrap();
    let lines: Vec<&str> = ci.lines().map(str::trim).filter(|l| !l.starts_with('#')).collect();
    let at = lines.iter().position(|l| *l == "step first-command bash -c \"$first\"").expect(".ci/run runs the first command as a step");
    assert!(lines[..at].contains(&"first=$(scripts/readme-command.sh first)"), "{:?}", &lines[..at]);
    for l in &lines[..at] {
        let builds = l.contains("cargo ") && !l.contains("cargo fmt");
        assert!(!builds && !l.contains("scripts/dev") && !l.contains("deploy-build"), ".ci/run builds before the first command: {l}");
    }
}

/// The feature sets each crate is compiled with, per `cargo tree` (`{p} {f}` lines, the package
/// name and version to its sets of features; a crate built for the host and the target can
/// have two).
fn feature_sets(args: &[&str]) -> std::collections::BTreeMap<String, std::collections::BTreeSet<String>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = std::process::Command::new(cargo)
        .current_dir(&root)
        .args(["tree", "--locked", "--offline", "--prefix", "none", "-f", "{p}|{f}"])
        .args(args)
        .output()
        .expect("cargo tree runs");
    assert!(out.status.success(), "cargo tree {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    let mut sets: std::collections::BTreeMap<String, std::collections::BTreeSet<String>> = Default::default();
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        let Some((pkg, features)) = line.trim_end_matches(" (*)").split_once('|') else { continue };
        // "name vX.Y.Z (path or proc-macro)": the name and version.
        let pkg: Vec<&str> = pkg.split_whitespace().take(2).collect();
        sets.entry(pkg.join(" ")).or_default().insert(features.trim().to_string());
    }
    sets
}

/// Every crate that the README's first command compiles (`-p skelfuse`, default features), and
/// every crate that the installed command compiles, is compiled with the same features by the
/// tests (`--workspace --all-features`, dev-dependencies
/// too), so that CI's test build after the first command compiles only what tract adds (and
/// the crates with a `tract` feature) instead of every crate above one whose features differ
/// (the feature pins in crates/skelfuse/Cargo.toml).
#[test]
fn feature_pins_unify_the_first_command_and_the_tests() {
    let first = feature_sets(&["-p", "skelfuse", "-e", "normal,build"]);
    let tests = feature_sets(&["--workspace", "--all-features", "-e", "normal,build,dev"]);
    assert!(first.len() > 100 && tests.len() > first.len(), "{} {}", first.len(), tests.len());
    let ours = ["skelfuse ", "skelfuse-hands ", "skelfuse-nn "];
    let differ: Vec<String> = first
        .iter()
        .filter(|(pkg, _)| !ours.iter().any(|o| pkg.starts_with(o)))
        .filter(|(pkg, sets)| !tests.get(*pkg).is_some_and(|t| sets.is_subset(t)))
        .map(|(pkg, sets)| format!("{pkg}: {sets:?} -> {:?}", tests.get(pkg)))
        .collect();
    assert!(differ.is_empty(), "compiled with other features by the tests than by the first command:\n{}", differ.join("\n"));
    // `cargo install --all-features` (scripts/install-check.sh) compiles nothing the tests did not.
    let install = feature_sets(&["-p", "skelfuse", "--all-features", "-e", "normal,build"]);
    let differ: Vec<String> = install
        .iter()
        .filter(|(pkg, sets)| !tests.get(*pkg).is_some_and(|t| sets.is_subset(t)))
        .map(|(pkg, sets)| format!("{pkg}: {sets:?} -> {:?}", tests.get(pkg)))
        .collect();
    assert!(differ.is_empty(), "compiled with other features by the install than by the tests:\n{}", differ.join("\n"));
}

/// skelfuse-nn in rooms by purpose: a short map of top-level modules, and inference (`infer/`)
/// never reaching into the training module.
#[test]
fn the_model_crate_is_in_rooms_and_inference_imports_no_training() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../skelfuse-nn/src");
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let modules: Vec<&str> = lib.lines().filter(|l| l.starts_with("pub mod ") || l.starts_with("mod ")).collect();
    assert!(modules.len() <= 8, "skelfuse-nn/src/lib.rs declares {} modules: {modules:?}", modules.len());
    let mut found = Vec::new();
    for entry in std::fs::read_dir(src.join("infer")).unwrap().flatten() {
        let text = std::fs::read_to_string(entry.path()).unwrap();
        for (n, line) in text.lines().enumerate() {
            if line.contains("crate::train") {
                found.push(format!("infer/{}:{}: {}", entry.file_name().to_string_lossy(), n + 1, line.trim()));
            }
        }
    }
    assert!(found.is_empty(), "inference imports the training module:\n{}", found.join("\n"));
}

/// The shell scripts run under `set -o pipefail`, where `cmd | grep -q PATTERN` (or `| head`)
/// fails with SIGPIPE (141) whenever the reader exits before `cmd` has written everything: CI
/// failed once that way, by chance, on `skelfuse layouts | grep -q`. Outputs are read whole
/// before they are matched (`grep -q PATTERN <<<"$(cmd)"`).
#[test]
fn shell_scripts_pipe_into_no_reader_that_exits_early() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let early = reads_early;
    let mut scripts = vec![root.join(".ci/run")];
    for dir in ["scripts", "bench"] {
        for entry in std::fs::read_dir(root.join(dir)).unwrap().flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "sh") || path.file_name().is_some_and(|n| n == "dev") {
                scripts.push(path);
            }
        }
    }
    assert!(scripts.len() > 5, "{scripts:?}");
    let mut found = Vec::new();
    for path in &scripts {
        for (n, line) in std::fs::read_to_string(path).unwrap().lines().enumerate() {
            if !line.trim_start().starts_with('#') && early(line) {
                found.push(format!("{}:{}: {line}", path.strip_prefix(&root).unwrap().display(), n + 1));
            }
        }
    }
    assert!(found.is_empty(), "pipes into a reader that may exit before the writer is done (read the output whole first):\n{}", found.join("\n"));
    assert!(early("x | grep -q y") && early("a|head -1") && early("a | grep -Eq b") && early("a | grep -m1 b"));
    assert!(!early("grep -q y <<<\"$(x)\"") && !early("a | grep b >/dev/null") && !early("a || head"));
}

/// `| grep` with `-q` or `-m` among its options, or `| head`: readers that stop early.
fn reads_early(line: &str) -> bool {
    line.match_indices('|').any(|(i, _)| {
        let before = line[..i].ends_with('|');
        let rest = &line[i + 1..];
        if before || rest.starts_with('|') {
            return false;
        }
        let mut words = rest.split_whitespace();
        match words.next() {
            Some("head") => true,
            Some("grep") => words.take_while(|w| w.starts_with('-')).any(|w| !w.starts_with("--") && (w.contains('q') || w.contains('m'))),
            _ => false,
        }
    })
}
