//! Import tests: the real recordings in ../shared/data (skipped with a message where absent),
//! recordings written by the tests in both MP_Data layouts, bad files, and parsers fed
//! arbitrary bytes.

use proptest::prelude::*;
use skelfuse_data::import::{self, finish, mediapipe_npy, msr, sfinge, ImportOptions};
use skelfuse_data::summary::summarize;
use skelfuse_data::Dataset;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn shared() -> Option<PathBuf> {
    skelfuse_core::testing::shared_data("")
}

fn temp(name: &str) -> PathBuf {
    skelfuse_core::testing::absent_scratch(&format!("import-{name}"))
}

fn skip_bad() -> ImportOptions {
    ImportOptions { skip_bad: true, ..ImportOptions::default() }
}

#[test]
fn msr_action3d_cross_subject() {
    let Some(data) = shared() else { return };
    let parsed = msr::import(&data.join("msr_action3d")).unwrap();
    assert_eq!(parsed.errors.len(), 1, "the all-zero a13_s09_e02 is bad");
    assert!(parsed.errors[0].reason.contains("a13_s09_e02") && parsed.errors[0].reason.contains("zero"));
    let strict = finish(parsed.clone(), &ImportOptions::default()).unwrap_err().to_string();
    assert!(strict.contains("a13_s09_e02") && strict.contains("nothing was written"), "{strict}");
    let imported = finish(parsed, &skip_bad()).unwrap();
    let s = summarize(&imported.dataset);
    assert_eq!((s.clips, s.classes.len(), s.persons.len()), (566, 20, 10));
    let train_side: BTreeSet<String> = s.splits["train"].iter().chain(&s.splits["val"]).cloned().collect();
    let expected: BTreeSet<String> = ["s01", "s03", "s05", "s07", "s09"].iter().map(|s| s.to_string()).collect();
    assert_eq!(train_side, expected);
    assert_eq!(s.splits["test"], ["s02", "s04", "s06", "s08", "s10"]);
    assert_eq!(s.layouts["body"], "kinect_v1_20");
    // Head (joint 20) above the feet in Kinect world coordinates (y up).
    let clip = imported.dataset.clip(0, "body3d".parse().unwrap()).unwrap();
    assert!(clip.body.joint(0, 19)[1] > clip.body.joint(0, 17)[1] + 0.8);
}

#[test]
fn bisindo7_mediapipe_npy() {
    let Some(data) = shared() else { return };
    let imported = finish(mediapipe_npy::import(&data.join("bisindo7/MP_Data")).unwrap(), &ImportOptions::default()).unwrap();
    let s = summarize(&imported.dataset);
    assert_eq!((s.clips, s.classes.len()), (350, 7));
    assert_eq!(s.layouts["body"], "mediapipe_pose_33");
    assert_eq!(s.layouts["left_hand"], "mediapipe_hand_21");
    assert_eq!(s.layouts["right_hand"], "mediapipe_hand_21");
    assert_eq!((s.frames.min, s.frames.max), (60, 90));
    // Some hands are missing in some frames (all-zero vectors).
    let ds = &imported.dataset;
    let missing: usize = (0..ds.len())
        .map(|i| {
            let c = ds.clip(i, "body2d+hands2d".parse().unwrap()).unwrap();
            let h = c.left_hand.unwrap();
            h.frames() - h.present_frames()
        })
        .sum();
    assert!(missing > 0);
}

#[test]
fn sfinge3d_dictionary() {
    let Some(data) = shared() else { return };
    let imported = finish(sfinge::import(&data.join("sfinge3d")).unwrap(), &ImportOptions::default()).unwrap();
    let s = summarize(&imported.dataset);
    assert_eq!((s.clips, s.classes.len()), (468, 13));
    assert_eq!(s.layouts["body"], "leap_motion_20");
    assert!(s.class_counts.iter().all(|c| c.clips == 36));
}

#[test]
fn sfinge3d_sequences_are_recordings_labelled_by_their_ground_truth() {
    let Some(data) = shared() else { return };
    let out = temp("sfinge-seq");
    let imported =
        import::import_streaming(&out, true, &ImportOptions::default(), None, None, None, &mut |s| sfinge::import_into(&data.join("sfinge3d"), s)).unwrap();
    let m = &imported.dataset.manifest;
    assert_eq!((m.clips.len(), m.recordings.len()), (468, 72));
    let count = |split: &str| m.recordings.iter().filter(|r| r.split == split).count();
    assert_eq!((count("train"), count("val"), count("test")), (45, 9, 18));
    // sequencesGT.csv line 1: `1,4,8,51,93,8,155,178,8,242,270,6,358,403` over 426 frames.
    let r = &m.recordings[0];
    assert_eq!((r.id.as_str(), r.frames, r.split.as_str()), ("seq01", 426, "val"));
    let labels = r.frame_labels();
    let (expand, pinch) = (m.classes.iter().position(|c| c == "expand"), m.classes.iter().position(|c| c == "pinch"));
    assert_eq!((labels[49], labels[50], labels[92], labels[93]), (None, expand, expand, None), "frames 51..=93, 1-based");
    assert_eq!((labels[357], labels[402], labels[403]), (pinch, pinch, None));
    assert_eq!(m.recordings.iter().map(|r| r.labels.iter().filter(|l| l.label.is_some()).count()).sum::<usize>(), 278, "278 gestures");
    assert!(imported.dataset.recording_raw(0, "body3d".parse().unwrap(), 0..426).is_ok());
    // Sequence 29's last gesture is listed as 424..=444 over its 443 frames: it ends at the last.
    let r29 = m.recordings.iter().find(|r| r.id == "seq29").unwrap();
    assert_eq!((r29.frames, r29.frame_labels()[442].is_some()), (443, true));
    assert!(m.description.contains("2 gesture(s) ending one frame past"), "{}", m.description);

    // A ground-truth line that does not add up names the file and line, and writes nothing.
    let bad = temp("sfinge-bad");
    let dict = bad.join("Dictionary").join("1");
    std::fs::create_dir_all(&dict).unwrap();
    std::fs::copy(data.join("sfinge3d/Dictionary/1/1.txt"), dict.join("1.txt")).unwrap();
    std::fs::create_dir_all(bad.join("Sequences")).unwrap();
    std::fs::copy(data.join("sfinge3d/Sequences/1.txt"), bad.join("Sequences/1.txt")).unwrap();
    for (gt, why) in [("1,2,8,51,93\n", "5 values"), ("1,1,8,51,428\n", "do not lie in sequence 1's 426 frames"), ("1,1,14,1,2\n", "gesture 14")] {
        std::fs::write(bad.join("Sequences/sequencesGT.csv"), gt).unwrap();
        let o = temp("sfinge-bad-out");
        let err =
            import::import_streaming(&o, true, &ImportOptions::default(), None, None, None, &mut |s| sfinge::import_into(&bad, s)).unwrap_err().to_string();
        assert!(err.contains("sequencesGT.csv") && err.contains("line 1") && err.contains(why), "{err}");
        assert!(!o.join("manifest.json").exists());
    }
}

#[test]
fn a_truncated_real_file_names_the_file_and_writes_nothing() {
    let Some(data) = shared() else { return };
    let input = temp("trunc-in");
    std::fs::create_dir_all(&input).unwrap();
    let src = data.join("msr_action3d/real_world_coordinates/a01_s01_e01_skeleton3D.txt");
    let text = std::fs::read_to_string(&src).unwrap();
    std::fs::write(input.join("a01_s01_e01_skeleton3D.txt"), &text[..text.len() / 3]).unwrap();
    std::fs::write(input.join("a02_s02_e01_skeleton3D.txt"), &text).unwrap();
    let out = temp("trunc-out");
    let result = msr::import(&input).and_then(|p| finish(p, &ImportOptions::default())).and_then(|i| import::write_new(&i.dataset, &out, false));
    let err = result.unwrap_err().to_string();
    assert!(err.contains("a01_s01_e01_skeleton3D.txt") && err.contains("line"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_streamed_import_writes_the_dataset_the_in_memory_import_writes() {
    // The CLI's import: clips stream to shards as they are parsed (small shards here, so that
    // there are several), splits and normalization come after. Same manifest (but the shard
    // list) and the same values as the in-memory path.
    let Some(data) = shared() else { return };
    let input = data.join("msr_action3d");
    let (a, b) = (temp("stream-a"), temp("stream-b"));
    let opts = ImportOptions { skip_bad: true, shard_bytes: 200_000, ..ImportOptions::default() };
    let mut written = 0;
    let streamed = import::import_streaming(&a, false, &opts, None, None, Some(Box::new(|n| assert!(n > 0))), &mut |sink| {
        let p = msr::import_into(&input, sink);
        written += 1;
        p
    })
    .unwrap();
    assert_eq!(written, 1);
    assert_eq!(streamed.skipped.len(), 1);
    let memory = finish(msr::import(&input).unwrap(), &opts).unwrap();
    import::write_new(&memory.dataset, &b, false).unwrap();
    let (sa, sb) = (Dataset::open(&a).unwrap(), Dataset::open(&b).unwrap());
    assert!(sa.manifest.shards.len() > 3, "{} shards", sa.manifest.shards.len());
    let (mut ma, mut mb) = (sa.manifest.clone(), sb.manifest.clone());
    ma.shards.clear();
    mb.shards.clear();
    assert_eq!(serde_json::to_value(&ma).unwrap(), serde_json::to_value(&mb).unwrap());
    assert_eq!(streamed.split_note, memory.split_note);
    for i in 0..sa.len() {
        let (x, y) = (sa.clip_data(i).unwrap(), sb.clip_data(i).unwrap());
        assert_eq!(x.views.len(), y.views.len());
        for (k, v) in &x.views {
            assert_eq!(v.coords(), y.views[k].coords(), "clip {i} {k}");
            assert_eq!(v.conf(), y.views[k].conf(), "clip {i} {k}");
        }
    }
    // Strict, the bad file stops the import after the parse: nothing is left behind, and an
    // existing dataset stays as it was.
    let err = import::import_streaming(&a, true, &ImportOptions { shard_bytes: 200_000, ..ImportOptions::default() }, None, None, None, &mut |sink| {
        msr::import_into(&input, sink)
    })
    .unwrap_err()
    .to_string();
    assert!(err.contains("a13_s09_e02"), "{err}");
    assert_eq!(Dataset::open(&a).unwrap().manifest.shards, sa.manifest.shards);
    let leftovers: Vec<_> = std::fs::read_dir(a.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("stream-a.partial"))
        .collect();
    assert!(leftovers.is_empty());
}

/// Writes a NumPy v1.0 `.npy` file of one float64 vector.
fn write_npy(path: &Path, values: &[f64]) {
    let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({},), }}", values.len());
    let mut header = dict.into_bytes();
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(b' ');
    }
    header.push(b'\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header);
    for v in values {
        bytes.extend(v.to_le_bytes());
    }
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
}

/// An MP_Data tree: `classes` x `seqs` sequences of `frames` frames, vectors of `len` values;
/// the left hand is missing in odd frames.
fn mp_data(root: &Path, len: usize, classes: &[&str], seqs: usize, frames: usize) {
    let (lo, ro) = if len == 258 { (132, 195) } else { (1536, 1599) };
    for (ci, c) in classes.iter().enumerate() {
        for s in 0..seqs {
            for t in 0..frames {
                let mut v = vec![0.0; len];
                for j in 0..33 {
                    v[j * 4] = 0.3 + 0.01 * j as f64 + 0.001 * t as f64;
                    v[j * 4 + 1] = 0.5 + 0.1 * ci as f64;
                    v[j * 4 + 3] = 0.9;
                }
                for j in 0..63 {
                    if t % 2 == 0 {
                        v[lo + j] = 0.2 + 0.001 * j as f64;
                    }
                    v[ro + j] = 0.7 - 0.001 * j as f64;
                }
                write_npy(&root.join(c).join(s.to_string()).join(format!("{t}.npy")), &v);
            }
        }
    }
}

#[test]
fn both_mp_data_layouts_import_with_the_right_counts() {
    for len in [258, 1662] {
        let root = temp(&format!("mp{len}"));
        mp_data(&root, len, &["a", "b", "c"], 7, 12);
        let imported = finish(mediapipe_npy::import(&root).unwrap(), &ImportOptions::default()).unwrap();
        let s = summarize(&imported.dataset);
        assert_eq!((s.clips, s.classes.len(), s.frames.min, s.frames.max), (21, 3, 12, 12), "layout {len}");
        let clip = imported.dataset.clip(0, "body2d+hands2d".parse().unwrap()).unwrap();
        let left = clip.left_hand.as_ref().unwrap();
        assert_eq!(left.present_frames(), 6, "the all-zero left hand is missing in odd frames");
        assert!((clip.right_hand.as_ref().unwrap().joint(0, 0)[0] - 0.7).abs() < 1e-6, "layout {len}: right hand offset");
        assert!((clip.body.joint(3, 2)[0] - (0.3 + 0.02 + 0.003)).abs() < 1e-6, "layout {len}: pose x");
        // The output directory is written whole and reads back.
        let out = temp(&format!("mp{len}-out"));
        import::write_new(&imported.dataset, &out, false).unwrap();
        assert_eq!(Dataset::open(&out).unwrap().len(), 21);
        assert!(import::write_new(&imported.dataset, &out, false).is_err(), "an existing output needs force");
    }
}

#[test]
fn a_missing_frame_or_bad_npy_is_named() {
    let root = temp("mp-gap");
    mp_data(&root, 258, &["a"], 2, 5);
    std::fs::remove_file(root.join("a/1/2.npy")).unwrap();
    std::fs::write(root.join("a/0/3.npy"), b"\x93NUMPY\x01\x00garbage").unwrap();
    let parsed = mediapipe_npy::import(&root).unwrap();
    let reasons: Vec<&str> = parsed.errors.iter().map(|e| e.reason.as_str()).collect();
    assert_eq!(reasons.len(), 2, "{reasons:?}");
    assert!(reasons.iter().any(|r| r.contains("3.npy")), "{reasons:?}");
    assert!(reasons.iter().any(|r| r.contains("frame 2 is missing")), "{reasons:?}");
    assert!(finish(parsed, &ImportOptions::default()).is_err());
}

#[test]
fn a_split_file_overrides_the_split() {
    let root = temp("mp-split");
    mp_data(&root, 258, &["a", "b"], 3, 4);
    let split = root.join("split.csv");
    std::fs::write(&split, "key,split\na/0,test\na/1,val\na/2,train\nb/0,train\nb/1,val\nb/2,test\n").unwrap();
    let opts = ImportOptions { split_file: Some(split.clone()), ..ImportOptions::default() };
    let imported = finish(mediapipe_npy::import(&root).unwrap(), &opts).unwrap();
    let m = &imported.dataset.manifest;
    let of = |id: &str| m.clips.iter().find(|c| c.id == id).unwrap().split.clone();
    assert_eq!((of("a/0"), of("a/1"), of("b/2")), ("test".into(), "val".into(), "test".into()));
    std::fs::write(&split, "a/0,holdout\n").unwrap();
    let err = finish(mediapipe_npy::import(&root).unwrap(), &opts).unwrap_err().to_string();
    assert!(err.contains("split.csv") && err.contains("line 1"), "{err}");
}

#[test]
fn text_parsers_report_line_and_field() {
    let p = Path::new("x.txt");
    let err = msr::parse_text(p, "1 2 3 1\n1 2 nan? 1\n").unwrap_err().to_string();
    assert!(err.contains("x.txt") && err.contains("line 2"), "{err}");
    let err = msr::parse_text(p, &"1 2 3 1\n".repeat(21)).unwrap_err().to_string();
    assert!(err.contains("multiple of 20"), "{err}");
    let row: String = (0..140).map(|i| format!("{i}.5;")).collect();
    assert_eq!(sfinge::parse_text(p, &format!("{row}\n{row}\n")).unwrap().frames(), 2);
    let bad = row.replacen("8.5", "x", 1);
    let err = sfinge::parse_text(p, &format!("{row}\n{bad}\n")).unwrap_err().to_string();
    assert!(err.contains("line 2, field 9"), "{err}");
    let err = sfinge::parse_text(p, "1;2;3\n").unwrap_err().to_string();
    assert!(err.contains("expected 140"), "{err}");
}

/// Cases per fuzz property: `SKELFUSE_FUZZ_CASES` where set (long fuzzing runs), else `default`.
fn fuzz_cases(default: u32) -> u32 {
    std::env::var("SKELFUSE_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(fuzz_cases(2000)))]

    /// Fuzz: the parsers return errors, never panic, on arbitrary bytes.
    #[test]
    fn parsers_never_panic_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let p = Path::new("fuzz");
        let text = String::from_utf8_lossy(&bytes);
        let _ = msr::parse_text(p, &text);
        let _ = sfinge::parse_text(p, &text);
        let _ = mediapipe_npy::parse_npy(p, &bytes);
        let mut npy = b"\x93NUMPY\x01\x00".to_vec();
        npy.extend(&bytes);
        let _ = mediapipe_npy::parse_npy(p, &npy);
    }

    /// Fuzz with inputs near the formats: numbers, separators and line breaks.
    #[test]
    fn parsers_never_panic_on_near_valid_text(text in "([-0-9.e ;]{0,12}\n){0,60}") {
        let p = Path::new("fuzz");
        let _ = msr::parse_text(p, &text);
        let _ = sfinge::parse_text(p, &text);
    }
}

/// `--skip-bad` that then fails (nothing left to import) says what it skipped and why, in
/// memory and streamed.
#[test]
fn a_failed_import_after_skipping_lists_what_it_skipped() {
    let root = temp("mp-all-bad");
    mp_data(&root, 258, &["a"], 2, 5);
    std::fs::remove_file(root.join("a/1/2.npy")).unwrap();
    std::fs::write(root.join("a/0/3.npy"), b"\x93NUMPY\x01\x00garbage").unwrap();
    let err = finish(mediapipe_npy::import(&root).unwrap(), &skip_bad()).unwrap_err().to_string();
    assert!(err.contains("no clip could be imported") && err.contains("skipped 2 bad file(s)"), "{err}");
    assert!(err.contains("3.npy") && err.contains("frame 2 is missing"), "{err}");
    let out = temp("mp-all-bad-out");
    let err =
        import::import_streaming(&out, false, &skip_bad(), None, None, None, &mut |sink| mediapipe_npy::import_into(&root, sink)).unwrap_err().to_string();
    assert!(err.contains("no clip could be imported") && err.contains("skipped 2 bad file(s)") && err.contains("3.npy"), "{err}");
    assert!(!out.exists());
}

/// Clips whose views differ (here the same layout in two coordinate spaces) are refused with
/// both layouts named.
#[test]
fn mixed_views_name_both_layouts() {
    use skelfuse_core::layout::LayoutId;
    use skelfuse_core::sequence::{CoordSpace, Part, Sequence};
    use skelfuse_data::dataset::ViewKey;
    use skelfuse_data::import::{Parsed, RawClip, SplitRule};
    let clip = |i: usize, space: CoordSpace| {
        let seq = Sequence::from_coords(LayoutId::Coco17, space, 2, vec![0.5; 2 * 17 * 2]).unwrap();
        RawClip {
            id: format!("c{i}"),
            label: "a".into(),
            person: None,
            source: format!("rec{i}.json"),
            origin: None,
            views: [(ViewKey::new(Part::Body, 2), seq)].into_iter().collect(),
        }
    };
    let parsed = Parsed {
        name: "mixed".into(),
        description: String::new(),
        fps: 30.0,
        classes: vec!["a".into()],
        clips: vec![clip(0, CoordSpace::ImageNormalized), clip(1, CoordSpace::ImagePixels { width: 640, height: 480 })],
        split: SplitRule::PerClassRandom,
        errors: Vec::new(),
    };
    let err = finish(parsed, &ImportOptions::default()).unwrap_err().to_string();
    assert!(
        err.contains("rec1.json") && err.contains("rec0.json") && err.contains("ImagePixels") && err.contains("ImageNormalized") && err.contains("coco_17"),
        "{err}"
    );
}
