//! Streaming equals offline: on random streams (clips, windows, strides, fusions), every window
//! the streamer emits encodes, and predicts, exactly like the same frames cut from the stored
//! clip offline.

use proptest::prelude::*;
use skelfuse_core::synth::SynthConfig;
use skelfuse_data::synth::synthetic_dataset;
use skelfuse_data::Dataset;
use skelfuse_nn::infer::stream::{frame_line, Streamer};
use skelfuse_nn::run::config::TrainConfig;
use skelfuse_nn::run::encoder::encoder_state;
use std::sync::OnceLock;

fn dataset() -> &'static Dataset {
    static DS: OnceLock<Dataset> = OnceLock::new();
    DS.get_or_init(|| synthetic_dataset(&SynthConfig { seed: 4, persons: 3, clips_per_class: 1, ..SynthConfig::default() }).unwrap())
}

fn config(fusion: &str, select: &str) -> TrainConfig {
    let text = include_str!("../../../configs/synthetic-small.toml");
    let mut cfg = TrainConfig::from_toml_str(text).unwrap();
    cfg.encoding.fusion = fusion.parse().unwrap();
    cfg.encoding.size = 32;
    cfg.data.select = Some(select.parse().unwrap());
    cfg
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    #[test]
    fn streamed_windows_equal_offline_windows(
        clip in 0usize..24,
        window in 4usize..40,
        stride in 1usize..6,
        variant in 0usize..4,
    ) {
        let ds = dataset();
        let (fusion, select) = [("body", "body3d"), ("stacked-s2", "body3d+hands3d"), ("naive", "body2d+hands2d"), ("stacked-s1", "body3d+hands2d")][variant];
        let cfg = config(fusion, select);
        let enc = encoder_state(&cfg, ds).unwrap();
        let frames = ds.manifest.clips[clip].frames;
        let window = window.min(frames);
        let keys: Vec<_> = enc.views.keys().copied().collect();
        let data = ds.clip_data(clip).unwrap();
        let views: Vec<_> = keys.iter().map(|k| (*k, &data.views[k])).collect();
        let mut s = Streamer::new(enc.clone(), window, stride).unwrap();
        let mut emitted = 0;
        for t in 0..frames {
            let line = frame_line(&views, t, t as f64 / 30.0);
            if let Some(w) = s.push(&line).unwrap() {
                emitted += 1;
                let live = enc.encode(&w.clip).unwrap();
                let offline = enc.encode_window(ds, clip, t + 1 - window, window).unwrap();
                prop_assert_eq!(live.len(), offline.len());
                for (a, b) in live.iter().zip(&offline) {
                    prop_assert!(a == b, "window ending at frame {} differs", t);
                }
            }
        }
        prop_assert_eq!(emitted, if frames >= window { (frames - window) / stride + 1 } else { 0 });
    }
}

/// A stride longer than the window: the first window as soon as the window is full, then one
/// every `stride` frames (windows ending at frames 3, 8, 13, ...: starts 0, 5, 10, ...).
#[test]
fn a_stride_longer_than_the_window_starts_with_the_first_full_window() {
    let ds = dataset();
    let enc = encoder_state(&config("body", "body3d"), ds).unwrap();
    let keys: Vec<_> = enc.views.keys().copied().collect();
    let data = ds.clip_data(1).unwrap();
    let views: Vec<_> = keys.iter().map(|k| (*k, &data.views[k])).collect();
    let frames = ds.manifest.clips[1].frames;
    assert!(frames >= 20, "clip 1 has {frames} frames");
    let mut s = Streamer::new(enc, 4, 5).unwrap();
    let ends: Vec<usize> = (0..frames).filter(|&t| s.push(&frame_line(&views, t, t as f64 / 30.0)).unwrap().is_some()).collect();
    assert_eq!(ends, (3..frames).step_by(5).collect::<Vec<_>>());
}

#[test]
fn bad_lines_are_rejected_and_change_nothing() {
    let ds = dataset();
    let enc = encoder_state(&config("body", "body3d"), ds).unwrap();
    let keys: Vec<_> = enc.views.keys().copied().collect();
    let data = ds.clip_data(0).unwrap();
    let views: Vec<_> = keys.iter().map(|k| (*k, &data.views[k])).collect();
    let mut s = Streamer::new(enc, 3, 1).unwrap();
    assert!(s.push(&frame_line(&views, 0, 1.0)).unwrap().is_none());
    let errors = [
        "not json".to_string(),
        r#"{"timestamp": 2.0, "body": [[1.0, 2.0, 3.0]]}"#.to_string(),
        frame_line(&views, 1, 0.5),
        frame_line(&views, 1, 2.0).replacen("]", ",4.0]", 1),
    ];
    for e in &errors {
        assert!(s.push(e).is_err(), "{e:.80}");
    }
    assert!(s.push(&frame_line(&views, 1, 2.0)).unwrap().is_none());
    assert!(s.push(&frame_line(&views, 2, 3.0)).unwrap().is_some(), "the third good frame completes the window");
}

#[test]
fn split_encoding_is_the_same_on_any_number_of_threads_and_equals_clip_encoding() {
    let ds = dataset();
    for (fusion, select) in [("stacked-s2", "body3d+hands2d"), ("multi3", "body3d+hands3d"), ("body", "body2d")] {
        let enc = encoder_state(&config(fusion, select), ds).unwrap();
        let (one, labels) = enc.encode_split_with(ds, "train", 1).unwrap();
        let train: Vec<usize> = (0..ds.len()).filter(|&i| ds.manifest.clips[i].split == "train").collect();
        assert_eq!(labels, train.iter().map(|&i| ds.manifest.clips[i].label).collect::<Vec<_>>());
        for threads in [2, 3, 7, 1000] {
            let (many, _) = enc.encode_split_with(ds, "train", threads).unwrap();
            for (a, b) in one.iter().zip(&many) {
                assert!(a.equal(b), "{fusion}: {threads} threads differ from one");
            }
        }
        for (k, &i) in train.iter().enumerate() {
            for (img, split) in skelfuse_nn::run::encoder::tensors(&enc.encode_clip(ds, i).unwrap()).iter().zip(&one) {
                assert!(img.equal(&split.get(k as i64)), "{fusion}: clip {i}");
            }
        }
    }
}

#[test]
fn the_streaming_loader_gives_the_in_memory_batches_in_order_on_any_thread_count() {
    use skelfuse_nn::train::loader::{batches_of, for_each_batch, split_clips, LoaderConfig};
    let ds = dataset();
    for (fusion, select) in [("stacked-s2", "body3d+hands2d"), ("multi3", "body3d+hands3d"), ("body", "body2d")] {
        let enc = encoder_state(&config(fusion, select), ds).unwrap();
        let (split, labels) = enc.encode_split(ds, "train").unwrap();
        let clips = split_clips(ds, "train");
        // A shuffled order, cut into batches of 5 (the last one shorter), as an epoch does.
        let mut order: Vec<usize> = (0..clips.len()).collect();
        order.reverse();
        order.swap(0, 3);
        let batches: Vec<Vec<usize>> = batches_of(&order, 5).into_iter().map(|b| b.into_iter().map(|o| clips[o]).collect()).collect();
        for (threads, depth) in [(1, 1), (2, 1), (3, 2)] {
            let mut seen = 0;
            let stats = for_each_batch(ds, &enc, &batches, LoaderConfig { threads, depth, ..LoaderConfig::default() }, &mut |k, b| {
                assert_eq!(k, seen, "batches arrive in order");
                let rows: Vec<i64> = batches_of(&order, 5)[k].iter().map(|&o| o as i64).collect();
                let idx = tch::Tensor::from_slice(&rows);
                for (img, whole) in b.images.iter().zip(&split) {
                    assert!(img.equal(&whole.index_select(0, &idx)), "{fusion}: batch {k} on {threads} threads differs from the in-memory split");
                }
                let want: Vec<i64> = rows.iter().map(|&r| labels[r as usize] as i64).collect();
                assert_eq!(Vec::<i64>::try_from(&b.labels).unwrap(), want);
                seen += 1;
                Ok(true)
            })
            .unwrap();
            assert_eq!((seen, stats.batches), (batches.len(), batches.len()));
        }
        // The consumer can stop early; the workers then stop too.
        let mut taken = 0;
        let stats = for_each_batch(ds, &enc, &batches, LoaderConfig { threads: 2, depth: 1, ..LoaderConfig::default() }, &mut |_, _| {
            taken += 1;
            Ok(taken < 2)
        })
        .unwrap();
        assert_eq!((taken, stats.batches), (2, 2));
    }
}

/// A graph encoding with `sample = "uniform"`: a training pass draws each clip's frames from
/// the pass seed and the clip (the same batches on any thread count, other batches with
/// another seed); evaluation (no seed) takes the fixed draw, which is what encoding a split
/// gives.
#[test]
fn uniform_frame_draws_depend_on_the_pass_seed_and_the_clip_only() {
    use skelfuse_core::graph_input::{FrameSampling, GraphNorm};
    use skelfuse_nn::train::loader::{batches_of, for_each_batch, split_clips, LoaderConfig};
    let ds = dataset();
    let mut cfg = config("graph-fused", "body3d+hands3d");
    cfg.encoding.size = 8;
    cfg.encoding.sample = FrameSampling::Uniform;
    cfg.encoding.normalize = GraphNorm::PreNormalize;
    let enc = encoder_state(&cfg, ds).unwrap();
    let clips = split_clips(ds, "train");
    let batches = batches_of(&clips, 4);
    let pass = |draw: Option<u64>, threads: usize| -> Vec<tch::Tensor> {
        let mut out = Vec::new();
        for_each_batch(ds, &enc, &batches, LoaderConfig { threads, draw, ..LoaderConfig::default() }, &mut |_, b| {
            out.push(b.images[0].shallow_clone());
            Ok(true)
        })
        .unwrap();
        out
    };
    let same = |a: &[tch::Tensor], b: &[tch::Tensor]| a.iter().zip(b).all(|(x, y)| x.equal(y));
    let (one, three) = (pass(Some(7), 1), pass(Some(7), 3));
    assert!(same(&one, &three), "a pass's draw does not depend on the thread count");
    assert!(!same(&one, &pass(Some(8), 2)), "another pass seed draws other frames");
    let (split, _) = enc.encode_split(ds, "train").unwrap();
    let fixed = tch::Tensor::cat(&pass(None, 2), 0);
    assert!(fixed.equal(&split[0]), "evaluation takes the fixed draw, as encoding the split does");
    assert!(!fixed.equal(&tch::Tensor::cat(&one, 0)));
    // Pre-normalized: metres about the spine, not statistics in [0, 1].
    let (lo, hi) = (fixed.min().double_value(&[]), fixed.max().double_value(&[]));
    assert!(lo < -0.05 && hi < 3.0, "pre-normalized coordinates span {lo}..{hi}");
}
