//! Integration tests of skelfuse-core: the resize against PyTorch reference numbers and
//! property tests of the encoding invariants, the segmentation metrics against an independent
//! Python implementation.

use proptest::prelude::*;
use skelfuse_core::encode::{encode, output_shapes, EncodeConfig, Fusion, ValueRange};
use skelfuse_core::normalize::{NormMode, NormStats, PartStats};
use skelfuse_core::resize::resize_bilinear;
use skelfuse_core::{Clip, CoordSpace, LayoutId, LengthUnit, Sequence};

#[derive(serde::Deserialize)]
struct Case {
    shape_in: [usize; 3],
    size_out: [usize; 2],
    input: Vec<f32>,
    output: Vec<f64>,
}

#[derive(serde::Deserialize)]
struct Reference {
    torch_version: String,
    cases: Vec<Case>,
}

/// Numbers made by `tests/fixtures/make_resize_reference.py` (PyTorch F.interpolate, bilinear,
/// align_corners=False) in float64, rounded there to 6 decimals.
#[test]
fn resize_matches_pytorch_interpolate_bilinear() {
    let text = include_str!("fixtures/resize_reference.json");
    let reference: Reference = serde_json::from_str(text).unwrap();
    assert!(reference.torch_version.starts_with("2."));
    assert_eq!(reference.cases.len(), 7);
    for case in &reference.cases {
        let [c, h, w] = case.shape_in;
        let [oh, ow] = case.size_out;
        let got = resize_bilinear(&case.input, c, h, w, oh, ow);
        assert_eq!(got.len(), case.output.len());
        let worst = got.iter().zip(&case.output).map(|(a, b)| (*a as f64 - b).abs()).fold(0.0, f64::max);
        assert!(worst <= 2e-5, "{c}x{h}x{w} -> {oh}x{ow}: max abs diff {worst}");
    }
}

fn sequence(layout: LayoutId, space: CoordSpace, frames: usize, values: &[f32], present: &[bool]) -> Sequence {
    let j = layout.num_joints();
    let d = space.dims();
    let coords: Vec<f32> = (0..frames * j * d).map(|i| values[i % values.len()]).collect();
    let conf: Vec<f32> = (0..frames * j).map(|i| if present[i % present.len()] { 1.0 } else { 0.0 }).collect();
    Sequence::new(layout, space, frames, coords, conf).unwrap()
}

fn space(dims: usize) -> CoordSpace {
    if dims == 3 {
        CoordSpace::Camera { unit: LengthUnit::Mm }
    } else {
        CoordSpace::ImagePixels { width: 1920, height: 1080 }
    }
}

prop_compose! {
    fn clips()(
        frames in 1usize..40,
        body_dims in 2usize..=3,
        hand_dims in 2usize..=3,
        values in prop::collection::vec(-3000.0f32..3000.0, 1..200),
        body_present in prop::collection::vec(prop::bool::weighted(0.9), 1..50),
        hand_present in prop::collection::vec(prop::bool::weighted(0.6), 1..50),
        has_left in prop::bool::ANY,
    ) -> Clip {
        let body = sequence(LayoutId::AzureKinect32, space(body_dims), frames, &values, &body_present);
        let right = sequence(LayoutId::MediaPipeHand21, space(hand_dims), frames, &values[values.len() / 2..], &hand_present);
        let left = has_left.then(|| sequence(LayoutId::MediaPipeHand21, space(hand_dims), frames, &values, &hand_present[hand_present.len() / 2..]));
        Clip { id: "c".into(), label: 0, person: "p".into(), source: "prop".into(), body, left_hand: left, right_hand: Some(right) }
    }
}

fn fusions() -> impl Strategy<Value = Fusion> {
    prop::sample::select(Fusion::all().into_iter().chain(Fusion::GRAPH).collect::<Vec<_>>())
}

/// Statistics from a fixed "training" range, so that clip values fall inside and outside it.
fn stats(body_dims: usize, hand_dims: usize) -> NormStats {
    let part = |d: usize| PartStats { mode: NormMode::PerChannel, min: vec![-1000.0; d], max: vec![1000.0; d] };
    NormStats { body: part(body_dims), hands: Some(part(hand_dims)) }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn every_variant_has_its_shape_and_stays_in_range(
        clip in clips(), fusion in fusions(), size in 4usize..48, unit in prop::bool::ANY,
    ) {
        let range = if unit { ValueRange::Unit } else { ValueRange::Byte };
        let cfg = EncodeConfig::new(fusion, size, range).unwrap();
        let hd = clip.right_hand.as_ref().unwrap().dims();
        let images = encode(&clip, &stats(clip.body.dims(), hd), &cfg).unwrap();
        let shapes: Vec<_> = images.iter().map(|i| (i.channels, i.height, i.width)).collect();
        prop_assert_eq!(shapes, output_shapes(&cfg, clip.body.dims(), hd, clip.body.joints(), 21));
        let names: Vec<_> = images.iter().map(|i| i.name).collect();
        prop_assert_eq!(names, fusion.image_names().to_vec());
        for img in &images {
            prop_assert_eq!(img.data.len(), img.channels * img.height * img.width);
            prop_assert!(img.data.iter().all(|v| v.is_finite() && *v >= 0.0 && *v <= range.max()));
        }
    }

    #[test]
    fn stacked_body_block_is_the_body_image(clip in clips(), scale in 1u8..=8, size in 4usize..48) {
        let hd = clip.right_hand.as_ref().unwrap().dims();
        let st = stats(clip.body.dims(), hd);
        let body = &encode(&clip, &st, &EncodeConfig::new(Fusion::Body, size, ValueRange::Byte).unwrap()).unwrap()[0];
        let stacked = &encode(&clip, &st, &EncodeConfig::new(Fusion::Stacked { scale }, size, ValueRange::Byte).unwrap()).unwrap()[0];
        prop_assert_eq!(stacked.height, size + 42 * scale as usize);
        let plane = size * size;
        let splane = stacked.height * size;
        for c in 0..stacked.channels {
            let block = &stacked.data[c * splane..c * splane + plane];
            if c < body.channels {
                prop_assert_eq!(block, &body.data[c * plane..(c + 1) * plane]);
            } else {
                prop_assert!(block.iter().all(|&v| v == 0.0), "a 2D body's padding channel is zero");
            }
        }
    }

    #[test]
    fn multi3_hand_images_encode_each_hand_alone(clip in clips(), size in 4usize..32) {
        // Removing the left hand changes only the left image (which becomes black).
        let hd = clip.right_hand.as_ref().unwrap().dims();
        let st = stats(clip.body.dims(), hd);
        let cfg = EncodeConfig::new(Fusion::Multi3, size, ValueRange::Unit).unwrap();
        let full = encode(&clip, &st, &cfg).unwrap();
        let mut no_left = clip.clone();
        no_left.left_hand = None;
        let partial = encode(&no_left, &st, &cfg).unwrap();
        prop_assert_eq!(&full[0], &partial[0]);
        prop_assert_eq!(&full[2], &partial[2]);
        prop_assert!(partial[1].data.iter().all(|&v| v == 0.0));
    }
}

#[test]
fn rows_are_joints_columns_are_frames_channels_are_coordinates() {
    // A 2D body whose x grows with the frame and y with the joint: encoded at its own size
    // (32 joints x 32 frames), pixel (row j, column t) holds (x(t), y(j)) normalized.
    let frames = 32;
    let mut coords = Vec::new();
    for t in 0..frames {
        for j in 0..32 {
            coords.extend([t as f32, j as f32 * 2.0]);
        }
    }
    let body = Sequence::from_coords(LayoutId::AzureKinect32, space(2), frames, coords).unwrap();
    let clip = Clip { id: "c".into(), label: 0, person: "p".into(), source: "t".into(), body, left_hand: None, right_hand: None };
    let st = NormStats { body: PartStats::fit([&clip.body], NormMode::PerChannel).unwrap(), hands: None };
    let img = &encode(&clip, &st, &EncodeConfig::new(Fusion::Body, 32, ValueRange::Byte).unwrap()).unwrap()[0];
    assert_eq!(img.channels, 2);
    let at = |c: usize, row: usize, col: usize| img.data[(c * 32 + row) * 32 + col];
    assert!((at(0, 5, 31) - 255.0).abs() < 1e-3 && at(0, 5, 0).abs() < 1e-3);
    assert!((at(1, 31, 7) - 255.0).abs() < 1e-3 && at(1, 0, 7).abs() < 1e-3);
    assert!((at(0, 0, 10) - 255.0 * 10.0 / 31.0).abs() < 1e-3);
}

/// The graph encodings keep the joints as rows (body, left hand, right hand) and the frames as
/// columns: with as many columns as frames, every value is the joint's normalized coordinate
/// (hand-computed: statistics 0..10, so value v becomes v / 10 * 255); a missing hand is zeros.
#[test]
fn graph_encodings_are_the_normalized_joints_unresized() {
    let frames = 4;
    let seq = |layout: LayoutId, offset: f32| {
        let j = layout.num_joints();
        let coords: Vec<f32> = (0..frames * j).flat_map(|i| [offset + (i / j) as f32, (i % j) as f32 / j as f32 * 10.0]).collect();
        Sequence::from_coords(layout, space(2), frames, coords).unwrap()
    };
    let part = PartStats { mode: NormMode::PerChannel, min: vec![0.0; 2], max: vec![10.0; 2] };
    let st = NormStats { body: part.clone(), hands: Some(part) };
    let body = seq(LayoutId::Coco17, 0.0);
    let left = seq(LayoutId::MediaPipeHand21, 5.0);
    let clip = Clip { id: "g".into(), label: 0, person: "p".into(), source: "t".into(), body, left_hand: Some(left), right_hand: None };
    let img = &encode(&clip, &st, &EncodeConfig::new(Fusion::GraphFused, frames, ValueRange::Byte).unwrap()).unwrap()[0];
    assert_eq!((img.name, img.channels, img.height, img.width), ("skeleton", 2, 17 + 2 * 21, frames));
    let rows = img.height;
    let at = |c: usize, row: usize, t: usize| img.data[(c * rows + row) * frames + t];
    for t in 0..frames {
        for j in 0..17 {
            assert!((at(0, j, t) - t as f32 * 25.5).abs() < 1e-3, "body x of joint {j}, frame {t}");
            assert!((at(1, j, t) - j as f32 / 17.0 * 255.0).abs() < 1e-3);
        }
        for j in 0..21 {
            assert!((at(0, 17 + j, t) - (5.0 + t as f32) * 25.5).abs() < 1e-3, "left hand x of joint {j}, frame {t}");
            assert!((at(1, 17 + j, t) - j as f32 / 21.0 * 255.0).abs() < 1e-3);
            assert_eq!((at(0, 38 + j, t), at(1, 38 + j, t)), (0.0, 0.0), "the missing right hand");
        }
    }
    let body_only = &encode(&clip, &st, &EncodeConfig::new(Fusion::GraphBody, frames, ValueRange::Byte).unwrap()).unwrap()[0];
    assert_eq!((body_only.height, body_only.width), (17, frames));
    assert_eq!(body_only.data[..17 * frames], img.data[..17 * frames]);
    // Resampled in time only: 8 columns of 4 frames interpolate between neighbouring frames.
    let long = &encode(&clip, &st, &EncodeConfig::new(Fusion::GraphBody, 8, ValueRange::Byte).unwrap()).unwrap()[0];
    assert_eq!((long.height, long.width), (17, 8));
    assert!((long.data[3] - 1.25 * 25.5).abs() < 1e-3, "column 3 lies at frame 1.25: {}", long.data[3]);
}

/// MMAction2's preprocessing as graph-encoding options, hand-computed: `sample = "uniform"`
/// takes exactly the frames `uniform_sample` draws (x = frame index, pre-normalized to
/// `(x - cx) / cx`), the same for the same seed; `normalize = "pre-normalize"` moves a hand in
/// the body's camera frame with the body (its wrist stays on the body's wrist), and a 3D body
/// ends centred on its spine joint (joint 1 at the origin in the first frame), in metres.
#[test]
fn graph_preprocessing_draws_the_frames_and_pre_normalizes_hands_with_the_body() {
    use skelfuse_core::graph_input::{uniform_sample, FrameSampling, GraphNorm};
    let frames = 30;
    let j = LayoutId::Coco17.num_joints();
    let coords: Vec<f32> = (0..frames * j).flat_map(|i| [(i / j) as f32, 50.0]).collect();
    let body = Sequence::from_coords(LayoutId::Coco17, CoordSpace::ImagePixels { width: 200, height: 100 }, frames, coords).unwrap();
    let clip = Clip { id: "u".into(), label: 0, person: "p".into(), source: "t".into(), body, left_hand: None, right_hand: None };
    let mut cfg = EncodeConfig::new(Fusion::GraphBody, 8, ValueRange::Unit).unwrap();
    cfg.sample = FrameSampling::Uniform;
    cfg.normalize = GraphNorm::PreNormalize;
    let st = stats(2, 2);
    let mut out = vec![0.0; 2 * j * 8];
    skelfuse_core::encode::encode_into_drawn(&clip, &st, &cfg, &mut [&mut out], Some(5)).unwrap();
    let want: Vec<f32> = uniform_sample(frames, 8, Some(5)).iter().map(|&t| (t as f32 - 100.0) / 100.0).collect();
    for row in 0..j {
        assert_eq!(out[row * 8..(row + 1) * 8], want[..], "x of joint {row}: the drawn frames");
        assert!(out[(j + row) * 8..(j + row + 1) * 8].iter().all(|&y| y == 0.0), "y = 50 of a 100-pixel image is 0");
    }
    let fixed = &encode(&clip, &st, &cfg).unwrap()[0];
    let eval_want: Vec<f32> = uniform_sample(frames, 8, None).iter().map(|&t| (t as f32 - 100.0) / 100.0).collect();
    assert_eq!(fixed.data[..8], eval_want[..], "without a seed: the fixed draw");

    // 3D: an NTU body in millimetres with a hand in the same camera frame, its wrist (joint 0)
    // on the body's left wrist (joint 6).
    let (bj, hj) = (LayoutId::Ntu25.num_joints(), LayoutId::MediaPipeHand21.num_joints());
    let cam = CoordSpace::Camera { unit: LengthUnit::Mm };
    let point = |t: usize, k: usize| [100.0 + 37.0 * k as f32 + t as f32, -200.0 + 11.0 * (k % 7) as f32, 2500.0 + 5.0 * (k % 5) as f32];
    let body: Vec<f32> = (0..4 * bj).flat_map(|i| point(i / bj, i % bj)).collect();
    let hand: Vec<f32> = (0..4 * hj).flat_map(|i| if i % hj == 0 { point(i / hj, 6) } else { point(i / hj, 40 + i % hj) }).collect();
    let body = Sequence::from_coords(LayoutId::Ntu25, cam, 4, body).unwrap();
    let left = Sequence::from_coords(LayoutId::MediaPipeHand21, cam, 4, hand).unwrap();
    let clip = Clip { id: "n".into(), label: 0, person: "p".into(), source: "t".into(), body, left_hand: Some(left), right_hand: None };
    let mut cfg = EncodeConfig::new(Fusion::GraphFused, 4, ValueRange::Unit).unwrap();
    cfg.normalize = GraphNorm::PreNormalize;
    let img = &encode(&clip, &stats(3, 3), &cfg).unwrap()[0];
    let rows = bj + 2 * hj;
    let at = |c: usize, row: usize, t: usize| img.data[(c * rows + row) * 4 + t];
    for t in 0..4 {
        for c in 0..3 {
            assert!((at(c, 6, t) - at(c, bj, t)).abs() < 1e-6, "frame {t}, coordinate {c}: the hand's wrist on the body's wrist");
        }
    }
    assert!((0..3).all(|c| at(c, 1, 0).abs() < 1e-6), "joint 1 of the first frame is the origin");
    // Frame 1 is frame 0 moved 1 mm along the camera's x: 1 mm in any direction after the turn.
    let moved: f32 = (0..3).map(|c| (at(c, 1, 1) - at(c, 1, 0)).powi(2)).sum::<f32>().sqrt();
    assert!((moved - 1e-3).abs() < 1e-6, "metres: {moved}");
}

#[test]
fn hand_variants_without_hands_are_errors() {
    let body = sequence(LayoutId::AzureKinect32, space(3), 4, &[1.0, 2.0], &[true]);
    let clip = Clip { id: "c7".into(), label: 0, person: "p".into(), source: "t".into(), body, left_hand: None, right_hand: None };
    let err = encode(&clip, &stats(3, 3), &EncodeConfig::new(Fusion::Naive, 16, ValueRange::Byte).unwrap()).unwrap_err();
    assert!(err.to_string().contains("c7"), "{err}");
}

/// The segmentation metrics equal `tests/fixtures/segmentation_reference.py`'s, an independent
/// plain-Python implementation of MS-TCN's definitions, on hand-made cases (perfect, all
/// background, one long segment, over-segmentation, background only, late and shifted, no
/// background class) and seeded random recordings; each case scores its recordings together.
#[test]
fn segmentation_metrics_equal_the_python_reference() {
    use skelfuse_core::segmentation::{combine, score};
    let r: serde_json::Value = serde_json::from_str(include_str!("fixtures/segmentation_reference.json")).unwrap();
    let cases = r["cases"].as_array().unwrap();
    assert!(cases.len() >= 15);
    let close = |a: f64, b: &serde_json::Value, what: &str, name: &str| {
        let b = b.as_f64().unwrap_or_else(|| panic!("{name}: {what} is {b}"));
        assert!((a - b).abs() < 1e-9, "{name}: {what} {a}, the reference {b}");
    };
    for c in cases {
        let name = c["name"].as_str().unwrap();
        let classes = c["classes"].as_u64().unwrap() as usize;
        let background = c["background"].as_u64().map(|b| b as usize);
        let labels = |v: &serde_json::Value| -> Vec<usize> { v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as usize).collect() };
        let scores: Vec<_> =
            c["recordings"].as_array().unwrap().iter().map(|rec| score(&labels(&rec["truth"]), &labels(&rec["pred"]), classes, background).unwrap()).collect();
        let m = combine(&scores, c["fps"].as_f64().unwrap()).unwrap();
        let e = &c["expected"];
        close(m.mof, &e["mof"], "MoF", name);
        close(m.edit, &e["edit"], "edit", name);
        for (k, f) in ["f1@10", "f1@25", "f1@50"].iter().zip(m.f1) {
            close(f, &e[*k], k, name);
        }
        for (i, rc) in m.class_recall.iter().enumerate() {
            match rc {
                Some(v) => close(*v, &e["class_recall"][i], "class recall", name),
                None => assert!(e["class_recall"][i].is_null(), "{name}: class {i}"),
            }
        }
        for (i, cf) in m.class_f1.iter().enumerate() {
            match cf {
                Some(v) => (0..3).for_each(|k| close(v[k], &e["class_f1"][i][k], "class F1", name)),
                None => assert!(e["class_f1"][i].is_null(), "{name}: class {i} F1 is {}", e["class_f1"][i]),
            }
        }
        match (m.delay_mean, m.delay_median) {
            (Some(a), Some(b)) => {
                close(a, &e["delay_mean"], "mean delay", name);
                close(b, &e["delay_median"], "median delay", name);
            }
            _ => assert!(e["delay_mean"].is_null(), "{name}: no delay, the reference {}", e["delay_mean"]),
        }
        assert_eq!(m.missed as u64, e["missed"].as_u64().unwrap(), "{name}: missed");
        close(m.false_starts_per_minute, &e["false_starts_per_minute"], "false starts", name);
    }
}
