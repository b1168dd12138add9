//! Kernel ridge timings at d = 2646 on synthetic data (scikit-learn's on such data: BENCHMARKS.md):
//! exact fit with fixed gamma and lambda at n = 1000, 2000, 4000, 8000; the default fit with LOO
//! selection; the incremental update 8000 + 500; one-frame prediction at n = 5000.
//!
//! `cargo bench --bench model -- fit/1000` etc. selects a subset.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use sudav::model::bench::{synthetic, D};
use sudav::model::{FitOptions, KernelRidge};

fn benches(c: &mut Criterion) {
    let (x, y) = synthetic(8500, D, 1);
    let mut g = c.benchmark_group("fit");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    for n in [1000usize, 2000, 4000, 8000] {
        let opts = FitOptions::exact(1.0 / D as f64, 0.1);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| {
                KernelRidge::fit(&x[..n * D], D, &y[..n], None, &opts)
                    .map(|r| r.1.lambda)
                    .unwrap_or(f64::NAN)
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("select");
    g.sample_size(10).measurement_time(Duration::from_secs(30));
    for n in [1000usize, 4000] {
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| {
                KernelRidge::fit(&x[..n * D], D, &y[..n], None, &FitOptions::default())
                    .map(|r| r.1.lambda)
                    .unwrap_or(f64::NAN)
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("update");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    let opts = FitOptions::exact(1.0 / D as f64, 0.1);
    if let Ok((base, _)) = KernelRidge::fit(&x[..8000 * D], D, &y[..8000], None, &opts) {
        g.bench_function("8000+500", |b| {
            b.iter_batched(
                || base.clone(),
                |mut m| {
                    m.update(&x[8000 * D..], &y[8000..], None)
                        .map(|r| r.n)
                        .unwrap_or(0)
                },
                criterion::BatchSize::LargeInput,
            )
        });
    }
    g.finish();

    let mut g = c.benchmark_group("predict_one");
    let opts = FitOptions {
        standardize: true,
        ..FitOptions::exact(1.0 / D as f64, 0.1)
    };
    if let Ok((model, _)) = KernelRidge::fit(&x[..5000 * D], D, &y[..5000], None, &opts) {
        let mut ws = model.workspace();
        let q = &x[5000 * D..5001 * D];
        g.bench_function("5000", |b| {
            b.iter(|| model.predict_one(std::hint::black_box(q), &mut ws))
        });
    }
    g.finish();
}

criterion_group!(model, benches);
criterion_main!(model);
