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
    expected.data_file = back.manifest.data_file.clone();
    assert_eq!(back.manifest, expected);
    assert_eq!(back.clips, ds.clips);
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
fn saving_over_a_dataset_needs_overwrite_and_keeps_one_data_file() {
    let dir = temp_dir("overwrite");
    small(1).save(&dir, false).unwrap();
    let err = small(2).save(&dir, false).unwrap_err();
    assert!(matches!(&err, skelfuse_data::DataError::Exists(p) if p == &dir), "{err}");
    assert!(err.to_string().contains("already holds a dataset") && !err.to_string().contains("--"), "a library names no flag: {err}");
    // The refused save left the first dataset intact.
    assert_eq!(Dataset::open(&dir).unwrap().clips, small(1).clips);
    small(2).save(&dir, true).unwrap();
    assert_eq!(Dataset::open(&dir).unwrap().clips, small(2).clips);
    let data_files = std::fs::read_dir(&dir).unwrap().filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().ends_with(".safetensors")).count();
    assert_eq!(data_files, 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_truncated_data_file_is_an_error_naming_the_file() {
    let dir = temp_dir("truncated");
    small(1).save(&dir, false).unwrap();
    let ds = Dataset::open(&dir).unwrap();
    let path = dir.join(&ds.manifest.data_file);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = Dataset::open(&dir).unwrap_err().to_string();
    assert!(err.contains(&ds.manifest.data_file), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn nan_in_the_data_file_is_an_error_naming_clip_frame_and_joint() {
    let dir = temp_dir("nan");
    small(1).save(&dir, false).unwrap();
    let ds = Dataset::open(&dir).unwrap();
    let path = dir.join(&ds.manifest.data_file);
    let mut bytes = std::fs::read(&path).unwrap();
    // safetensors: u64 LE header length, JSON header, then the data; put NaN into joint 0's y
    // of frame 0 of clip 0's 3D body.
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let start = header["0/body_3d"]["data_offsets"][0].as_u64().unwrap() as usize + 8 + n;
    bytes[start + 4..start + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = Dataset::open(&dir).unwrap_err().to_string();
    assert!(err.contains(&ds.manifest.clips[0].id) && err.contains("frame 0") && err.contains("PELVIS"), "{err}");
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
    for (info, data) in ds.manifest.clips.iter().zip(ds.clips.iter_mut()) {
        if info.split == "train" {
            continue;
        }
        for seq in data.views.values_mut() {
            let coords: Vec<f32> = seq.coords().iter().map(|v| v * 3.0 + offset).collect();
            *seq = Sequence::new(seq.layout, seq.space, seq.frames(), coords, seq.conf().to_vec()).unwrap();
        }
    }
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
