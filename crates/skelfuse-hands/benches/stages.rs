//! Where a frame's time goes in `skelfuse hands`, one thread, per stage: PNG decoding, the
//! palm model's letterboxed input, the palm model, its decoding and NMS, a hand's 224 x 224
//! crop, the landmark model, and whole frames (static: palms then landmarks; tracked: the two
//! hands of the frame before looked for again), all on one core (ONNX Runtime sessions of one
//! intra-op thread, as `skelfuse hands` gives each of its threads; tract plans run on the
//! calling thread). The frame is the video parity sequence's first window (300 x 300 of
//! bus.png, two hands). Needs `scripts/hand-models.sh`; ONNX Runtime where built with the
//! `ort` feature and ORT_DYLIB_PATH is set.
//! `pose_stages` does the same for `skelfuse pose`.
//!   scripts/dev cargo bench -p skelfuse-hands --features ort,tract --bench stages
//!   python3 bench/criterion_json.py target/criterion/hands_stages > bench/results/hands_stages.json
//!   python3 bench/criterion_json.py target/criterion/pose_stages > bench/results/pose_stages.json

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use skelfuse_hands::palm::{anchors, decode, weighted_nms, AnchorOptions};
use skelfuse_hands::pipeline::{palm_rects, Options, Pipeline, Tracking};
use skelfuse_hands::runtime::{default_dir, Models, Runtime, Variant};
use skelfuse_hands::warp::{crop, letterbox_rect, Border};
use std::hint::black_box;

fn runtimes() -> Vec<(&'static str, Runtime)> {
    let mut r = vec![("tract", Runtime::Tract)];
    if cfg!(feature = "ort") && std::env::var_os("ORT_DYLIB_PATH").is_some() {
        r.push(("ort", Runtime::Ort));
    } else {
        eprintln!("ONNX Runtime left out: build with --features ort and set ORT_DYLIB_PATH");
    }
    r
}

fn bench_stages(c: &mut Criterion) {
    let dir = default_dir();
    let Ok(photo) = image::open(dir.join("photos/bus.png")) else {
        eprintln!("no photos in {} (run scripts/hand-models.sh); nothing to measure", dir.display());
        return;
    };
    let img = image::imageops::crop_imm(&photo.to_rgb8(), 0, 450, 300, 300).to_image();
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
    let o = Options::default();
    let anchors = anchors(&AnchorOptions::palm());
    let mut g = c.benchmark_group("hands_stages");
    g.sample_size(30);
    g.bench_function("png decode", |b| b.iter(|| black_box(skelfuse_hands::frame::decode_rgb(&png).unwrap())));
    let letterbox = letterbox_rect(300, 300);
    g.bench_function("letterbox crop", |b| b.iter(|| black_box(crop(&img, &letterbox, 192, Border::Zero))));
    let input = crop(&img, &letterbox, 192, Border::Zero);
    for (name, runtime) in runtimes() {
        // Two sessions: each of one intra-op thread, as with --threads 2.
        let models = Models::load_pooled(&dir, Variant::Full, runtime, 2).unwrap();
        let (raw, logits) = models.palm(&input).unwrap();
        let rects = palm_rects(&models, &anchors, &img, &o).unwrap();
        assert_eq!(rects.len(), 2, "the frame holds two hands");
        let hand_input = crop(&img, &rects[0].0, 224, Border::Replicate);
        g.bench_function(BenchmarkId::new("palm model", name), |b| b.iter(|| black_box(models.palm(&input).unwrap())));
        g.bench_function(BenchmarkId::new("landmark model", name), |b| b.iter(|| black_box(models.landmark(&hand_input).unwrap())));
        if name == "tract" {
            g.bench_function("palm decode and nms", |b| b.iter(|| black_box(weighted_nms(decode::<7>(&raw, &logits, &anchors, 192.0, o.min_palm_score), 0.3))));
            g.bench_function("landmark crop", |b| b.iter(|| black_box(crop(&img, &rects[0].0, 224, Border::Replicate))));
        }
        let mut pipeline = Pipeline::new(models, o);
        pipeline.overlap = false;
        g.bench_function(BenchmarkId::new("static frame", name), |b| b.iter(|| black_box(pipeline.detect(&img).unwrap())));
        let mut state = Tracking::default();
        pipeline.track(&img, &mut state).unwrap();
        assert_eq!(state.rects.len(), 2, "both hands tracked");
        g.bench_function(BenchmarkId::new("tracked frame", name), |b| {
            b.iter(|| {
                let mut s = Tracking { rects: state.rects.clone(), ahead: None };
                black_box(pipeline.track(&img, &mut s).unwrap())
            })
        });
    }
    g.finish();
}

/// Where a frame's time goes in `skelfuse pose`, per stage on one core, on the pose parity
/// video's first frame (400 x 600 of bus.png, one person): PNG decoding, the detector's
/// letterboxed input, the detector, its decoding and NMS, the 256 x 256 region crop, the
/// landmark model, and whole frames (static: detector then landmarks; tracked: the region of the
/// frame before, with the filters).
fn bench_pose_stages(c: &mut Criterion) {
    use skelfuse_hands::estimator::RuntimeChoice;
    use skelfuse_hands::pose::{PoseModels, PoseOptions, PosePipeline, PoseTracking};
    let dir = default_dir();
    let Ok(photo) = image::open(dir.join("photos/bus.png")) else {
        eprintln!("no photos in {} (run scripts/hand-models.sh); nothing to measure", dir.display());
        return;
    };
    let img = image::imageops::crop_imm(&photo.to_rgb8(), 0, 400, 400, 600).to_image();
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
    let mut g = c.benchmark_group("pose_stages");
    g.sample_size(30);
    g.bench_function("png decode", |b| b.iter(|| black_box(skelfuse_hands::frame::decode_rgb(&png).unwrap())));
    let letterbox = letterbox_rect(400, 600);
    g.bench_function("detector crop", |b| b.iter(|| black_box(crop(&img, &letterbox, 224, Border::Zero))));
    for (name, runtime) in runtimes() {
        let choice = if runtime == Runtime::Ort { RuntimeChoice::Ort } else { RuntimeChoice::Tract };
        // Two sessions: each of one intra-op thread, as with --threads 2.
        let pipe = PosePipeline::new(PoseModels::load(&dir, choice, 2).unwrap(), PoseOptions::default());
        let region = pipe.detect(&img).unwrap().expect("the frame holds a person");
        g.bench_function(BenchmarkId::new("detector (crop, model, decoding, nms)", name), |b| b.iter(|| black_box(pipe.detect(&img).unwrap())));
        if name == "tract" {
            g.bench_function("landmark crop", |b| b.iter(|| black_box(crop(&img, &region, 256, Border::Replicate))));
        }
        g.bench_function(BenchmarkId::new("landmarks (crop, model, refinement, projection)", name), |b| {
            b.iter(|| black_box(pipe.landmarks_in(&img, &region).unwrap()))
        });
        g.bench_function(BenchmarkId::new("static frame", name), |b| b.iter(|| black_box(pipe.estimate(&img).unwrap())));
        let mut state = PoseTracking::default();
        pipe.track(&img, &mut state).unwrap();
        g.bench_function(BenchmarkId::new("tracked frame", name), |b| {
            b.iter(|| {
                let mut s = state.clone();
                black_box(pipe.track(&img, &mut s).unwrap())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_stages, bench_pose_stages);
criterion_main!(benches);
