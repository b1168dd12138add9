//! Criterion benchmark of the simulator's camera renderer (one 320 x 240 frame, one thread).

use criterion::{criterion_group, criterion_main, Criterion};
use sudav::flight::SimPose;
use sudav::image::GrayFrame;
use sudav::sim::{Forest, Renderer, SimSettings};

fn render(c: &mut Criterion) {
    let settings = SimSettings::default();
    let forest = Forest::generate(0, &settings).expect("forest");
    let mut renderer = Renderer::new(
        &settings.camera,
        settings.vehicle.altitude_m,
        &forest.appearance,
    )
    .expect("renderer");
    let mut frame = GrayFrame::new(settings.camera.width, settings.camera.height);
    let mut i = 0usize;
    c.bench_function("sim_render_320x240", |b| {
        b.iter(|| {
            i += 1;
            let pose = SimPose {
                x_m: 2.0 + 0.1 * (i % 1500) as f64,
                y_m: 50.0 + (i as f64 * 0.05).sin(),
                heading_rad: (i as f64 * 0.03).sin() * 0.5,
            };
            renderer.render(&forest, &pose, &mut frame);
            std::hint::black_box(&frame);
        })
    });
}

criterion_group!(benches, render);
criterion_main!(benches);
