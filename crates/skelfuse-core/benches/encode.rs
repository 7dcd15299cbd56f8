//! Encoding time per clip for every fusion variant at the paper's sizes (224 for ResNet, 256 for
//! Swin) on synthetic clips: 3D body (Azure Kinect 32) + 2D hands (MediaPipe 21).
//!   cargo bench -p skelfuse-core --bench encode
//! bench/compare.py measures the same encoding against the PyTorch reference pipeline.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use skelfuse_core::encode::{encode, EncodeConfig, Fusion, ValueRange};
use skelfuse_core::normalize::{NormMode, NormStats, PartStats};
use skelfuse_core::synth::{generate, SynthConfig};
use skelfuse_core::Clip;

fn bench_encode(c: &mut Criterion) {
    let out = generate(&SynthConfig { seed: 0, persons: 3, clips_per_class: 1, ..SynthConfig::default() }).unwrap();
    let clips: Vec<Clip> = out
        .clips
        .iter()
        .take(8)
        .map(|s| Clip {
            id: s.id.clone(),
            label: s.label,
            person: s.person.clone(),
            source: String::new(),
            body: s.body_3d.clone(),
            left_hand: Some(s.left_2d.clone()),
            right_hand: Some(s.right_2d.clone()),
        })
        .collect();
    let stats = NormStats {
        body: PartStats::fit(clips.iter().map(|c| &c.body), NormMode::PerChannel).unwrap(),
        hands: Some(PartStats::fit(clips.iter().flat_map(|c| [c.left_hand.as_ref().unwrap(), c.right_hand.as_ref().unwrap()]), NormMode::PerChannel).unwrap()),
    };
    let mut g = c.benchmark_group("encode");
    g.throughput(Throughput::Elements(clips.len() as u64));
    for size in [224usize, 256] {
        for fusion in [Fusion::Body, Fusion::Naive, Fusion::Stacked { scale: 1 }, Fusion::Stacked { scale: 8 }, Fusion::Multi2, Fusion::Multi3] {
            let cfg = EncodeConfig::new(fusion, size, ValueRange::Byte).unwrap();
            g.bench_with_input(BenchmarkId::new(fusion.to_string(), size), &cfg, |b, cfg| {
                b.iter(|| {
                    for clip in &clips {
                        std::hint::black_box(encode(clip, &stats, cfg).unwrap());
                    }
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_encode);
criterion_main!(benches);
