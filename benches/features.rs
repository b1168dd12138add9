//! Criterion benchmarks of the feature extractor: one per family and the whole vector, on
//! synthetic 320 x 240 forest frames, single thread, plus the rayon batch.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use sudav::features::{extract_frames, synth, Family, FeatureSpec, Workspace};

fn bench_features(c: &mut Criterion) {
    let spec = FeatureSpec::default();
    let frames = synth::forest_frames(8, spec.width, spec.height, 2024);
    let mut ws = Workspace::new(&spec).expect("default spec is valid");
    let mut out = vec![0.0f32; spec.len()];
    let mut group = c.benchmark_group("features");
    group.throughput(Throughput::Elements(1));
    for (name, family) in [
        ("tensor", Family::Tensor),
        ("radon", Family::Radon),
        ("laws", Family::Laws),
    ] {
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % frames.len();
                ws.extract_family(black_box(&frames[i]), family, &mut out)
                    .expect("extract");
            })
        });
    }
    let mut i = 0;
    group.bench_function("total", |b| {
        b.iter(|| {
            i = (i + 1) % frames.len();
            ws.extract(black_box(&frames[i]), &mut out)
                .expect("extract");
        })
    });
    group.finish();

    let batch: Vec<_> = (0..8).flat_map(|_| frames.iter().cloned()).collect();
    let mut group = c.benchmark_group("features_batch");
    group.throughput(Throughput::Elements(batch.len() as u64));
    group.sample_size(20);
    group.bench_function("all_threads", |b| {
        b.iter(|| extract_frames(black_box(&batch), &spec, &|_| {}).expect("batch"))
    });
    group.finish();
}

criterion_group!(benches, bench_features);
criterion_main!(benches);
