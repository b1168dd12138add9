//! The extractor against the Python/OpenCV reference implementation of `docs/features.md` (its
//! frames and features in `tests/data`), within the tolerances of that page.

use sudav::features::{extract, FeatureSpec, Workspace};
use sudav::image::GrayFrame;

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn reference_frames() -> Vec<GrayFrame> {
    let bytes = std::fs::read(data("frames20.npy")).expect("tests/data/frames20.npy");
    let npy = npyz::NpyFile::new(&bytes[..]).expect("npy header");
    let shape = npy.shape().to_vec();
    assert_eq!(shape, vec![20, 240, 320]);
    let pixels: Vec<u8> = npy.into_vec().expect("u8 data");
    pixels
        .chunks(320 * 240)
        .map(|c| GrayFrame {
            width: 320,
            height: 240,
            data: c.to_vec(),
        })
        .collect()
}

fn reference_features() -> Vec<f32> {
    let (rows, cols, data) =
        sudav::npy::read_f32_2d(&data("features20.npy")).expect("features20.npy");
    assert_eq!((rows, cols), (20, 2646));
    data
}

fn ok(a: f32, b: f32) -> bool {
    ((a - b).abs() as f64) <= 1e-4 + 1e-3 * (b.abs() as f64)
}

#[test]
fn agrees_with_the_python_reference() {
    let spec = FeatureSpec::default();
    let frames = reference_frames();
    let expected = reference_features();
    let mut ws = Workspace::new(&spec).unwrap();
    let mut out = vec![0.0f32; spec.len()];
    let (mut tensor_miss, mut tensor_values) = (0usize, 0usize);
    let mut worst = [0.0f64; 3]; // tensor total (relative), radon, laws: max |a - b| / (1e-4 + 1e-3 |b|)
    let mut max_abs = [0.0f64; 3];
    for (i, frame) in frames.iter().enumerate() {
        extract(&mut ws, frame, &mut out).unwrap();
        let exp = &expected[i * 2646..(i + 1) * 2646];
        for w in 0..49 {
            let (a, b) = (&out[w * 54..w * 54 + 54], &exp[w * 54..w * 54 + 54]);
            for k in 0..15 {
                tensor_values += 1;
                if !ok(a[k], b[k]) {
                    tensor_miss += 1;
                }
                max_abs[0] = max_abs[0].max((a[k] - b[k]).abs() as f64);
            }
            let (ta, tb): (f64, f64) = (
                a[..15].iter().map(|&v| v as f64).sum(),
                b[..15].iter().map(|&v| v as f64).sum(),
            );
            worst[0] = worst[0].max((ta - tb).abs() / (1e-4 + 1e-3 * tb.abs()));
            for k in 15..54 {
                let fam = if k < 45 { 1 } else { 2 };
                let err = (a[k] - b[k]).abs() as f64;
                max_abs[fam] = max_abs[fam].max(err);
                worst[fam] = worst[fam].max(err / (1e-4 + 1e-3 * b[k].abs() as f64));
                assert!(
                    ok(a[k], b[k]),
                    "frame {i} window {w} value {k}: {} vs reference {}",
                    a[k],
                    b[k]
                );
            }
        }
    }
    eprintln!(
        "max |error|: tensor {:.3e}, radon {:.3e}, laws {:.3e}; error / tolerance: tensor totals {:.3}, radon {:.3}, laws {:.3}; tensor bins outside tolerance {tensor_miss} of {tensor_values}",
        max_abs[0], max_abs[1], max_abs[2], worst[0], worst[1], worst[2]
    );
    assert!(
        worst[0] <= 1.0,
        "tensor window totals off by {} x the tolerance",
        worst[0]
    );
    assert!(
        tensor_miss as f64 <= 0.005 * tensor_values as f64,
        "{tensor_miss} tensor bins outside tolerance"
    );
}
