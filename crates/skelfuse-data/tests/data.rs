//! Integration tests of the dataset directory format, splits and normalization fitting.

use proptest::prelude::*;
use skelfuse_core::normalize::NormMode;
use skelfuse_core::synth::SynthConfig;
use skelfuse_core::Sequence;
use skelfuse_data::synth::synthetic_dataset;
use skelfuse_data::{Dataset, Selection};
use std::collections::BTreeSet;
use std::path::PathBuf;

fn small(seed: u64) -> Dataset {
    synthetic_dataset(&SynthConfig { seed, persons: 6, clips_per_class: 1, ..SynthConfig::default() }).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skelfuse-data-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn a_saved_dataset_reads_back_identically() {
    let ds = small(3);
    let dir = temp_dir("roundtrip");
    ds.save(&dir, false).unwrap();
    let back = Dataset::open(&dir).unwrap();
    let mut expected = ds.manifest.clone();
    expected.shards = back.manifest.shards.clone();
    expected.recording_shards = back.manifest.recording_shards.clone();
    assert_eq!(back.manifest, expected);
    assert_eq!(back.load_all().unwrap(), ds.load_all().unwrap());
    assert!(!ds.manifest.recordings.is_empty());
    let sel: Selection = "body3d+hands3d".parse().unwrap();
    for (r, info) in ds.manifest.recordings.iter().enumerate() {
        let whole = |d: &Dataset| d.recording_raw(r, sel, 0..info.frames).unwrap();
        let (a, b) = (whole(&ds), whole(&back));
        assert_eq!((&a.body, &a.left_hand, &a.right_hand), (&b.body, &b.left_hand, &b.right_hand), "{}", info.id);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn recordings_keep_every_frame_labelled_and_read_by_frames() {
    let ds = small(5);
    let dir = temp_dir("recording-frames");
    ds.save_sharded(&dir, false, 400_000).unwrap();
    let back = Dataset::open(&dir).unwrap();
    assert!(back.manifest.recording_shards.len() >= 2, "small shards split the recordings too: {:?}", back.manifest.recording_shards);
    let sel: Selection = "body2d+hands2d".parse().unwrap();
    for (r, info) in back.manifest.recordings.iter().enumerate() {
        assert_eq!(info.frame_labels().len(), info.frames);
        assert_eq!(info.split, ds.manifest.clips.iter().find(|c| c.person == info.person).unwrap().split, "a recording's split is its person's");
        let whole = back.recording_raw(r, sel, 0..info.frames).unwrap();
        let part = back.recording_raw(r, sel, 10..40).unwrap();
        assert_eq!(part.body, whole.body.slice(10, 40).unwrap());
        assert_eq!(part.right_hand, whole.right_hand.as_ref().map(|h| h.slice(10, 40).unwrap()));
        assert!(back.recording_raw(r, sel, info.frames - 1..info.frames + 1).is_err());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn windows_are_clips_cut_from_the_recordings_with_the_background_last() {
    use skelfuse_data::windows::{WindowLabel, WindowSpec};
    let ds = small(6);
    let dir = temp_dir("windows");
    ds.save(&dir, false).unwrap();
    let back = Dataset::open(&dir).unwrap();
    for label in [WindowLabel::Last, WindowLabel::Centre] {
        let spec = WindowSpec { length: 24, stride: 8, label, balanced: false };
        let w = back.windows(&spec, &dir).unwrap();
        let n = ds.manifest.classes.len();
        assert_eq!(w.manifest.classes.len(), n + 1);
        assert_eq!(w.manifest.classes[n], "background");
        let expected: usize = ds.manifest.recordings.iter().map(|r| (r.frames - 24) / 8 + 1).sum();
        assert_eq!(w.len(), expected);
        assert!(w.manifest.clips.iter().any(|c| c.label == n) && w.manifest.clips.iter().any(|c| c.label < n));
        let sel: Selection = "body3d+hands3d".parse().unwrap();
        for i in [0, 7, w.len() - 1] {
            let c = &w.manifest.clips[i];
            let r = ds.manifest.recordings.iter().position(|r| Some(&r.id) == c.recording.as_ref()).unwrap();
            let start = c.start_frame.unwrap();
            let want = ds.manifest.recordings[r].frame_labels()[label.frame(start, 24)].unwrap_or(n);
            assert_eq!(c.label, want, "{}", c.id);
            assert_eq!(c.split, ds.manifest.recordings[r].split);
            let clip = w.clip(i, sel).unwrap();
            let direct = skelfuse_data::dataset::assemble(ds.recording_raw(r, sel, start..start + 24).unwrap(), sel).unwrap();
            assert_eq!((clip.body, clip.left_hand), (direct.body, direct.left_hand), "{}", c.id);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn windows_of_a_dataset_without_recordings_are_refused_naming_it() {
    use skelfuse_data::windows::{WindowLabel, WindowSpec};
    let ds = small(7);
    let mut m = ds.manifest.clone();
    m.recordings.clear();
    let clips_only = Dataset::new(m, ds.load_all().unwrap()).unwrap();
    let spec = WindowSpec { length: 24, stride: 8, label: WindowLabel::Last, balanced: false };
    let err = clips_only.windows(&spec, std::path::Path::new("some/dataset")).unwrap_err();
    assert!(matches!(err, skelfuse_data::DataError::NoRecordings(_)), "{err}");
    assert!(err.to_string().contains("some/dataset") && err.to_string().contains("no continuous recordings"), "{err}");
    let long = WindowSpec { length: 100_000, ..spec };
    let err = ds.windows(&long, std::path::Path::new("d")).unwrap_err().to_string();
    assert!(err.contains("no recording is as long as a window"), "{err}");
}

#[test]
fn recording_labels_that_miss_frames_or_name_no_class_are_refused_naming_the_recording() {
    let ds = small(8);
    let dir = temp_dir("bad-labels");
    ds.save(&dir, false).unwrap();
    let mpath = dir.join("manifest.json");
    let good = std::fs::read_to_string(&mpath).unwrap();
    let id = ds.manifest.recordings[1].id.clone();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
        f(&mut v["recordings"][1]);
        std::fs::write(&mpath, serde_json::to_string(&v).unwrap()).unwrap();
        Dataset::open(&dir).unwrap_err().to_string()
    };
    let err = edit(&|r| {
        let n = r["labels"][0]["frames"].as_u64().unwrap();
        r["labels"][0]["frames"] = (n + 1).into();
    });
    assert!(err.contains("manifest.json") && err.contains(&id) && err.contains("labels cover"), "{err}");
    let err = edit(&|r| r["labels"][1]["label"] = 99.into());
    assert!(err.contains(&id) && err.contains("label 99"), "{err}");
    let err = edit(&|r| {
        let n = r["frames"].as_u64().unwrap();
        r["frames"] = (n + 5).into();
    });
    assert!(err.contains(&id), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn splits_are_person_disjoint_and_cover_everyone() {
    let ds = small(11);
    let splits = ds.manifest.split_persons();
    assert_eq!(splits.keys().cloned().collect::<Vec<_>>(), ["test", "train", "val"]);
    let mut seen = BTreeSet::new();
    for persons in splits.values() {
        for p in persons {
            assert!(seen.insert(p.clone()), "{p} is in two splits");
        }
    }
    assert_eq!(seen.len(), 6);
}

#[test]
fn saving_over_a_dataset_needs_overwrite_and_keeps_only_its_shards() {
    let dir = temp_dir("overwrite");
    small(1).save(&dir, false).unwrap();
    let err = small(2).save(&dir, false).unwrap_err();
    assert!(matches!(&err, skelfuse_data::DataError::Exists(p) if p == &dir), "{err}");
    assert!(err.to_string().contains("already holds a dataset") && !err.to_string().contains("--"), "a library names no flag: {err}");
    // The refused save left the first dataset intact.
    assert_eq!(Dataset::open(&dir).unwrap().load_all().unwrap(), small(1).load_all().unwrap());
    small(2).save(&dir, true).unwrap();
    assert_eq!(Dataset::open(&dir).unwrap().load_all().unwrap(), small(2).load_all().unwrap());
    let names = data_files(&dir);
    assert_eq!(names.len(), 2, "one clip shard and one recording shard: {names:?}");
    assert!(names[0].starts_with("clips-") && names[1].starts_with("recordings-"), "{names:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The one shard file of a dataset saved with the default shard size.
fn only_shard(ds: &Dataset) -> String {
    assert_eq!(ds.manifest.shards.len(), 1);
    ds.manifest.shards[0].file.clone()
}

fn data_files(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).filter(|n| n != "manifest.json").collect();
    v.sort();
    v
}

#[test]
fn a_truncated_shard_is_an_error_naming_the_file() {
    let dir = temp_dir("truncated");
    small(1).save(&dir, false).unwrap();
    let file = only_shard(&Dataset::open(&dir).unwrap());
    let path = dir.join(&file);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = Dataset::open(&dir).unwrap_err().to_string();
    assert!(err.contains(&file) && err.contains("truncated"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_missing_shard_is_an_error_naming_the_file() {
    let dir = temp_dir("missing-shard");
    small(1).save_sharded(&dir, false, 200_000).unwrap();
    let ds = Dataset::open(&dir).unwrap();
    assert!(ds.manifest.shards.len() >= 3, "{:?}", ds.manifest.shards);
    let gone = ds.manifest.shards[1].file.clone();
    std::fs::remove_file(dir.join(&gone)).unwrap();
    let err = Dataset::open(&dir).unwrap_err().to_string();
    assert!(err.contains(&gone), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn nan_in_a_shard_is_an_error_naming_file_clip_frame_and_joint_when_the_clip_is_read() {
    let dir = temp_dir("nan");
    small(1).save(&dir, false).unwrap();
    let ds = Dataset::open(&dir).unwrap();
    let file = only_shard(&ds);
    let path = dir.join(&file);
    let mut bytes = std::fs::read(&path).unwrap();
    // safetensors: u64 LE header length, JSON header, then the data; put NaN into joint 0's y
    // of frame 0 of clip 0's 3D body.
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let start = header["0/body_3d"]["data_offsets"][0].as_u64().unwrap() as usize + 8 + n;
    bytes[start + 4..start + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    // Opening reads headers only; the clip's values are checked when it is read.
    let ds = Dataset::open(&dir).unwrap();
    ds.clip(1, "body3d".parse().unwrap()).unwrap();
    let err = ds.clip(0, "body3d".parse().unwrap()).unwrap_err().to_string();
    assert!(err.contains(&file) && err.contains(&ds.manifest.clips[0].id) && err.contains("frame 0") && err.contains("PELVIS"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn small_shards_hold_consecutive_clips_and_read_back_identically() {
    let ds = small(4);
    let dir = temp_dir("shards");
    ds.save_sharded(&dir, false, 150_000).unwrap();
    let back = Dataset::open(&dir).unwrap();
    let shards = &back.manifest.shards;
    assert!(shards.len() >= 4, "{shards:?}");
    assert_eq!(shards.iter().map(|s| s.clips).sum::<usize>(), ds.len());
    let all_shards = |d: &Dataset| d.manifest.shards.iter().chain(&d.manifest.recording_shards).map(|s| s.file.clone()).collect::<Vec<_>>();
    assert_eq!(data_files(&dir), all_shards(&back), "no temporary file is left");
    for s in shards {
        assert!(std::fs::metadata(dir.join(&s.file)).unwrap().len() < 150_000 + 60_000, "{s:?}");
    }
    assert_eq!(back.load_all().unwrap(), ds.load_all().unwrap());
    let sel: Selection = "body3d+hands2d".parse().unwrap();
    for i in [0, ds.len() / 2, ds.len() - 1] {
        assert_eq!(back.clip(i, sel).unwrap(), ds.clip(i, sel).unwrap());
    }
    // Saving over it replaces every old shard.
    small(5).save_sharded(&dir, true, 150_000).unwrap();
    let again = Dataset::open(&dir).unwrap();
    assert_eq!(again.load_all().unwrap(), small(5).load_all().unwrap());
    assert_eq!(data_files(&dir), all_shards(&again));
    // A mapped dataset saves again (re-sharded), one clip at a time.
    let dir2 = temp_dir("shards-resave");
    again.save(&dir2, false).unwrap();
    assert_eq!(Dataset::open(&dir2).unwrap().load_all().unwrap(), small(5).load_all().unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&dir2).unwrap();
}

#[test]
fn a_version_1_single_file_dataset_still_opens() {
    let ds = small(6);
    let dir = temp_dir("v1");
    ds.save(&dir, false).unwrap();
    // A version 1 manifest names its one data file in `data_file`; the tensors are the same.
    let mpath = dir.join("manifest.json");
    let mut m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&mpath).unwrap()).unwrap();
    let file = m["shards"][0]["file"].as_str().unwrap().to_string();
    std::fs::rename(dir.join(&file), dir.join("clips-old.safetensors")).unwrap();
    m["version"] = 1.into();
    m["data_file"] = "clips-old.safetensors".into();
    m.as_object_mut().unwrap().remove("shards");
    // Version 1 had no recordings.
    std::fs::remove_file(dir.join(m["recording_shards"][0]["file"].as_str().unwrap())).unwrap();
    m.as_object_mut().unwrap().remove("recordings");
    m.as_object_mut().unwrap().remove("recording_shards");
    std::fs::write(&mpath, serde_json::to_string(&m).unwrap()).unwrap();
    let back = Dataset::open(&dir).unwrap();
    assert_eq!(back.load_all().unwrap(), ds.load_all().unwrap());
    assert!(back.manifest.recordings.is_empty());
    // Saving over it writes the current version and removes the old data file.
    back.save(&dir, true).unwrap();
    let names = data_files(&dir);
    assert!(names.len() == 1 && names[0] != "clips-old.safetensors", "{names:?}");
    assert_eq!(Dataset::open(&dir).unwrap().manifest.version, skelfuse_data::dataset::VERSION);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_failed_save_leaves_the_previous_dataset_and_no_new_file() {
    use skelfuse_data::store::ShardWriter;
    let dir = temp_dir("failed-save");
    small(1).save_sharded(&dir, false, 150_000).unwrap();
    let before = data_files(&dir);
    // A writer that wrote shards and was dropped unfinished (as on an error or a panic)
    // removes what it wrote.
    let other = small(2);
    {
        let mut w = ShardWriter::new(&dir, other.manifest.views.clone(), 150_000);
        for i in 0..other.len() / 2 {
            w.push(&other.manifest.clips[i], &other.clip_data(i).unwrap()).unwrap();
        }
        assert!(data_files(&dir).len() > before.len());
    }
    assert_eq!(data_files(&dir), before);
    // A clip that does not match the declared views fails the push, and the save.
    let mut bad = other.manifest.clone();
    bad.clips[3].frames += 1;
    let mut w = ShardWriter::new(&dir, other.manifest.views.clone(), 150_000);
    w.push(&bad.clips[0], &other.clip_data(0).unwrap()).unwrap();
    let err = w.push(&bad.clips[3], &other.clip_data(3).unwrap()).unwrap_err().to_string();
    assert!(err.contains(&bad.clips[3].id) && err.contains("frames"), "{err}");
    drop(w);
    assert_eq!(data_files(&dir), before);
    assert_eq!(Dataset::open(&dir).unwrap().load_all().unwrap(), small(1).load_all().unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_missing_or_foreign_manifest_is_a_clear_error() {
    let dir = temp_dir("manifest");
    std::fs::create_dir_all(&dir).unwrap();
    let err = Dataset::open(&dir).unwrap_err().to_string();
    assert!(err.contains("manifest.json"), "{err}");
    std::fs::write(dir.join("manifest.json"), "{\"format\": \"other\"").unwrap();
    let err = Dataset::open(&dir).unwrap_err().to_string();
    assert!(err.contains("manifest.json") && err.contains("JSON"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn clips_are_found_by_id_or_index() {
    let ds = small(1);
    assert_eq!(ds.find_clip("#0").unwrap(), 0);
    let id = ds.manifest.clips[5].id.clone();
    assert_eq!(ds.find_clip(&id).unwrap(), 5);
    assert!(ds.find_clip("#100000").unwrap_err().to_string().contains("clips"));
    assert!(ds.find_clip("nope").is_err());
}

#[test]
fn three_d_hands_are_moved_onto_the_body_wrists() {
    let ds = small(1);
    let sel: Selection = "body3d+hands3d".parse().unwrap();
    let clip = ds.clip(0, sel).unwrap();
    let hand = clip.right_hand.as_ref().unwrap();
    let t = (0..hand.frames()).find(|&t| hand.is_present(t, 0)).unwrap();
    let (hw, bw) = (hand.joint(t, 0), clip.body.joint(t, 14));
    let d: f32 = hw.iter().zip(bw).map(|(a, b)| (a - b).powi(2)).sum::<f32>().sqrt();
    assert!(d < 1e-3, "wrist {hw:?} vs body wrist {bw:?}");
}

/// Replaces every non-training clip's sequences by far-out values.
fn perturb_non_training(ds: &mut Dataset, offset: f32) {
    let mut clips = ds.load_all().unwrap();
    for (info, data) in ds.manifest.clips.iter().zip(clips.iter_mut()) {
        if info.split == "train" {
            continue;
        }
        for seq in data.views.values_mut() {
            let coords: Vec<f32> = seq.coords().iter().map(|v| v * 3.0 + offset).collect();
            *seq = Sequence::new(seq.layout, seq.space, seq.frames(), coords, seq.conf().to_vec()).unwrap();
        }
    }
    let normalization = ds.manifest.normalization.clone();
    let mut m = ds.manifest.clone();
    m.recordings.clear();
    *ds = Dataset::new(m, clips).unwrap();
    ds.manifest.normalization = normalization;
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(6))]

    #[test]
    fn statistics_never_see_validation_or_test_data(seed in 0u64..1000, offset in -1e4f32..1e4) {
        let mut ds = small(seed);
        let before = ds.manifest.normalization.clone().unwrap();
        perturb_non_training(&mut ds, offset);
        ds.fit_normalization(NormMode::PerChannel, "train").unwrap();
        prop_assert_eq!(ds.manifest.normalization.clone().unwrap(), before.clone());
        // And they do see the training data.
        ds.manifest.clips.iter_mut().for_each(|c| c.split = if c.split == "train" { "x".into() } else { "train".into() });
        ds.fit_normalization(NormMode::PerChannel, "train").unwrap();
        prop_assert_ne!(ds.manifest.normalization.clone().unwrap(), before);
    }
}
