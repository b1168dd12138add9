//! Hand-computed cases, symmetry properties, a naive re-implementation for non-default specs,
//! and finiteness over random frames.

use proptest::prelude::*;
use sudav::features::{extract, synth, FeatureSpec, Workspace};
use sudav::image::GrayFrame;

fn features(spec: &FeatureSpec, frame: &GrayFrame) -> Vec<f32> {
    let mut ws = Workspace::new(spec).unwrap();
    let mut out = vec![0.0f32; spec.len()];
    extract(&mut ws, frame, &mut out).unwrap();
    out
}

fn close(a: f32, b: f32) -> bool {
    ((a - b).abs() as f64) <= 1e-4 + 1e-3 * (b.abs() as f64)
}

#[test]
fn constant_image_has_no_tensor_energy_and_only_l3l3() {
    let spec = FeatureSpec::default();
    for v in [0u8, 77, 255] {
        let frame = GrayFrame {
            width: 320,
            height: 240,
            data: vec![v; 320 * 240],
        };
        let out = features(&spec, &frame);
        let c = v as f32 / 255.0;
        for w in 0..49 {
            let win = &out[w * 54..w * 54 + 54];
            assert!(
                win[..15].iter().all(|&t| t == 0.0),
                "tensor of a constant image: {:?}",
                &win[..15]
            );
            // L3L3 sums to 16: its response is 16 c everywhere; every other mask sums to 0.
            assert!(
                (win[45] - 16.0 * c).abs() < 1e-5,
                "L3L3 {} vs {}",
                win[45],
                16.0 * c
            );
            assert!(
                win[46..].iter().all(|&l| l.abs() < 1e-6),
                "other Laws masks: {:?}",
                &win[46..]
            );
            // Radon of a constant window: every bin mean is c times the bin's mean column
            // coverage, at most 60 c (a full column, angle 0).
            for k in 0..15 {
                assert!(
                    win[15 + 2 * k] <= 60.0 * c * (1.0 + 1e-5) + 1e-4,
                    "angle {k}: {} > 60 c = {}",
                    win[15 + 2 * k],
                    60.0 * c
                );
                assert!(win[16 + 2 * k] <= win[15 + 2 * k]);
            }
            assert!(
                (win[15] - 60.0 * c).abs() < 1e-4 + 1e-5 * 60.0 * c,
                "angle 0 max {}",
                win[15]
            );
        }
    }
}

#[test]
fn vertical_edge_puts_all_tensor_weight_in_bin_zero() {
    let spec = FeatureSpec::default();
    let mut frame = GrayFrame::new(320, 240);
    for y in 0..240 {
        for x in 170..320 {
            frame.data[y * 320 + x] = 200;
        }
    }
    let out = features(&spec, &frame);
    let mut total = 0.0;
    for w in 0..49 {
        let win = &out[w * 54..w * 54 + 15];
        assert!(win[1..].iter().all(|&t| t == 0.0), "window {w}: {win:?}");
        total += win[0];
        // Hand-computed: windows with column 4c..4c+80 containing the edge (x = 169 | 170) get
        // energy, the others none.
        let c = w % 7;
        let touches = 40 * c < 175 && 40 * c + 80 > 165;
        assert_eq!(win[0] > 0.0, touches, "window {w}");
    }
    assert!(total > 0.0);
}

fn mirrored(f: &GrayFrame) -> GrayFrame {
    let mut m = f.clone();
    for y in 0..f.height {
        for x in 0..f.width {
            m.data[y * f.width + x] = f.data[y * f.width + f.width - 1 - x];
        }
    }
    m
}

#[test]
fn mirrored_frame_mirrors_the_windows() {
    let spec = FeatureSpec::default();
    let frame = synth::forest_frames(1, 320, 240, 99).remove(0);
    let a = features(&spec, &frame);
    let m = features(&spec, &mirrored(&frame));
    let (mut tensor_miss, mut tensor_n) = (0, 0);
    for r in 0..7 {
        for c in 0..7 {
            let wa = &a[(7 * r + c) * 54..(7 * r + c) * 54 + 54];
            let wm = &m[(7 * r + 6 - c) * 54..(7 * r + 6 - c) * 54 + 54];
            // Tensor: Ixy changes sign, theta -> pi - theta, so bin b -> 14 - b.
            let (ta, tm): (f32, f32) = (wa[..15].iter().sum(), wm[..15].iter().sum());
            assert!(
                (ta - tm).abs() <= 1e-5 * ta.max(1e-3),
                "tensor totals {ta} vs {tm}"
            );
            for b in 0..15 {
                tensor_n += 1;
                if !close(wm[14 - b], wa[b]) {
                    tensor_miss += 1;
                }
            }
            // Radon: the mirrored window at angle 12k is the window at 180 - 12k (k >= 1).
            for k in 1..15 {
                for j in 0..2 {
                    let (x, y) = (wm[15 + 2 * k + j], wa[15 + 2 * (15 - k) + j]);
                    assert!(close(x, y), "window ({r}, {c}) angle {k}: {x} vs {y}");
                }
            }
            // Laws: L and S are symmetric, E antisymmetric (|.| keeps it): all nine equal.
            for l in 45..54 {
                assert!(
                    close(wm[l], wa[l]),
                    "window ({r}, {c}) Laws {}: {} vs {}",
                    l - 45,
                    wm[l],
                    wa[l]
                );
            }
        }
    }
    assert!(
        tensor_miss * 200 <= tensor_n,
        "{tensor_miss} of {tensor_n} mirrored tensor bins differ"
    );
}

/// The spec written out the slow, obvious way (f64 throughout), for any 50 %-overlap spec.
fn naive(spec: &FeatureSpec, frame: &GrayFrame) -> Vec<f64> {
    let (w, h, n) = (spec.width, spec.height, spec.grid);
    let img: Vec<f64> = frame
        .data
        .iter()
        .map(|&v| (v as f32 / 255.0) as f64)
        .collect();
    let refl = |i: isize, len: usize| -> usize {
        let len = len as isize;
        let i = if i < 0 { -i } else { i };
        (if i >= len { 2 * (len - 1) - i } else { i }) as usize
    };
    let px = |x: isize, y: isize| img[refl(y, h) * w + refl(x, w)];
    let mut ix = vec![0.0; w * h];
    let mut iy = vec![0.0; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            ix[y as usize * w + x as usize] = (px(x + 1, y - 1) - px(x - 1, y - 1))
                + 2.0 * (px(x + 1, y) - px(x - 1, y))
                + (px(x + 1, y + 1) - px(x - 1, y + 1));
            iy[y as usize * w + x as usize] =
                (px(x - 1, y + 1) + 2.0 * px(x, y + 1) + px(x + 1, y + 1))
                    - (px(x - 1, y - 1) + 2.0 * px(x, y - 1) + px(x + 1, y - 1));
        }
    }
    let r = (spec.tensor_neighbourhood / 2) as isize;
    let nb = spec.tensor_bins;
    let mut l1 = vec![0.0; w * h];
    let mut bin = vec![0usize; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
            for dy in -r..=r {
                for dx in -r..=r {
                    let i = refl(y + dy, h) * w + refl(x + dx, w);
                    a += ix[i] * ix[i];
                    b += ix[i] * iy[i];
                    c += iy[i] * iy[i];
                }
            }
            let k = ((2 * r + 1) * (2 * r + 1)) as f64;
            let (a, b, c) = (a / k, b / k, c / k);
            let i = y as usize * w + x as usize;
            l1[i] = (a + c) / 2.0 + (((a - c) / 2.0).powi(2) + b * b).sqrt();
            let theta = (0.5 * (2.0 * b).atan2(a - c)).rem_euclid(std::f64::consts::PI);
            bin[i] = ((theta / (std::f64::consts::PI / nb as f64)) as usize).min(nb - 1);
        }
    }
    let l3 = [1.0, 2.0, 1.0];
    let e3 = [-1.0, 0.0, 1.0];
    let s3 = [-1.0, 2.0, -1.0];
    let kernels = [l3, e3, s3];
    let span = |i: usize, len: usize| (i * len / (n + 1), (i + 2) * len / (n + 1));
    let mut out = Vec::new();
    for wr in 0..n {
        for wc in 0..n {
            let (y0, y1) = span(wr, h);
            let (x0, x1) = span(wc, w);
            let (ww, wh) = (x1 - x0, y1 - y0);
            let pixels = (ww * wh) as f64;
            let mut hist = vec![0.0; nb];
            for y in y0..y1 {
                for x in x0..x1 {
                    hist[bin[y * w + x]] += l1[y * w + x];
                }
            }
            out.extend(hist.iter().map(|v| v / pixels));
            // Radon.
            let (cx, cy) = ((ww as f64 - 1.0) / 2.0, (wh as f64 - 1.0) / 2.0);
            let get = |x: isize, y: isize| -> f64 {
                if x < 0 || y < 0 || x >= ww as isize || y >= wh as isize {
                    0.0
                } else {
                    img[(y0 + y as usize) * w + x0 + x as usize]
                }
            };
            for k in 0..spec.radon_angles {
                let t = (k as f64 * 180.0 / spec.radon_angles as f64).to_radians();
                let mut cols = vec![0.0; ww];
                for (x, col) in cols.iter_mut().enumerate() {
                    for y in 0..wh {
                        let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                        let sx = cx + t.cos() * dx + t.sin() * dy;
                        let sy = cy - t.sin() * dx + t.cos() * dy;
                        let (fx0, fy0) = (sx.floor(), sy.floor());
                        let (fx, fy) = (sx - fx0, sy - fy0);
                        let (xi, yi) = (fx0 as isize, fy0 as isize);
                        *col += (1.0 - fy) * ((1.0 - fx) * get(xi, yi) + fx * get(xi + 1, yi))
                            + fy * ((1.0 - fx) * get(xi, yi + 1) + fx * get(xi + 1, yi + 1));
                    }
                }
                let nbins = spec.radon_bins;
                let mut means: Vec<f64> = (0..nbins)
                    .map(|b| {
                        let (e0, e1) = (b * ww / nbins, (b + 1) * ww / nbins);
                        cols[e0..e1].iter().sum::<f64>() / (e1 - e0) as f64
                    })
                    .collect();
                means.sort_by(|a, b| b.total_cmp(a));
                out.push(means[0]);
                out.push(means[1]);
            }
            // Laws.
            for av in &kernels {
                for bh in &kernels {
                    let mut s = 0.0;
                    for y in y0..y1 {
                        for x in x0..x1 {
                            let mut resp = 0.0;
                            for (i, a) in av.iter().enumerate() {
                                for (j, b) in bh.iter().enumerate() {
                                    resp += a
                                        * b
                                        * px(
                                            x as isize + j as isize - 1,
                                            y as isize + i as isize - 1,
                                        );
                                }
                            }
                            s += resp.abs();
                        }
                    }
                    out.push(s / pixels);
                }
            }
        }
    }
    out
}

fn check_against_naive(spec: &FeatureSpec, seed: u64) {
    let frame = synth::forest_frames(1, spec.width, spec.height, seed).remove(0);
    let got = features(spec, &frame);
    let want = naive(spec, &frame);
    assert_eq!(got.len(), want.len());
    let per = spec.per_window();
    let (mut miss, mut tensor_n) = (0, 0);
    for (w, (g, e)) in got.chunks(per).zip(want.chunks(per)).enumerate() {
        let tb = spec.tensor_bins;
        let (tg, te): (f64, f64) = (
            g[..tb].iter().map(|&v| v as f64).sum(),
            e[..tb].iter().sum(),
        );
        assert!(
            (tg - te).abs() <= 1e-4 + 1e-3 * te,
            "window {w} tensor total {tg} vs {te}"
        );
        for k in 0..per {
            let ok = ((g[k] as f64) - e[k]).abs() <= 1e-4 + 1e-3 * e[k].abs();
            if k < tb {
                tensor_n += 1;
                miss += usize::from(!ok);
            } else {
                assert!(
                    ok,
                    "{spec:?}: window {w} value {k}: {} vs naive {}",
                    g[k], e[k]
                );
            }
        }
    }
    assert!(
        miss * 200 <= tensor_n,
        "{miss} of {tensor_n} tensor bins off"
    );
}

#[test]
fn default_spec_matches_the_naive_implementation() {
    check_against_naive(&FeatureSpec::default(), 5);
}

#[test]
fn non_default_specs_match_the_naive_implementation() {
    let base = FeatureSpec::default();
    let specs = [
        FeatureSpec {
            grid: 5,
            radon_angles: 8,
            ..base.clone()
        },
        FeatureSpec {
            grid: 9,
            radon_angles: 24,
            ..base.clone()
        },
        FeatureSpec {
            width: 200,
            height: 150,
            grid: 5,
            tensor_bins: 8,
            tensor_neighbourhood: 5,
            radon_bins: 10,
            ..base.clone()
        },
        FeatureSpec {
            width: 96,
            height: 64,
            grid: 3,
            tensor_neighbourhood: 3,
            radon_angles: 6,
            radon_bins: 4,
            ..base
        },
    ];
    for (i, spec) in specs.iter().enumerate() {
        check_against_naive(spec, 11 + i as u64);
    }
}

#[test]
fn without_laws_the_vector_is_shorter() {
    let spec = FeatureSpec {
        laws: false,
        ..FeatureSpec::default()
    };
    assert_eq!(spec.len(), 49 * 45);
    let frame = synth::forest_frames(1, 320, 240, 3).remove(0);
    let full = features(&FeatureSpec::default(), &frame);
    let short = features(&spec, &frame);
    for w in 0..49 {
        assert_eq!(&short[w * 45..w * 45 + 45], &full[w * 54..w * 54 + 45]);
    }
}

#[test]
fn extraction_is_deterministic_and_workspaces_are_reusable() {
    let spec = FeatureSpec::default();
    let frames = synth::forest_frames(3, 320, 240, 8);
    let mut ws = Workspace::new(&spec).unwrap();
    let mut first = vec![0.0f32; spec.len()];
    let mut again = vec![0.0f32; spec.len()];
    extract(&mut ws, &frames[0], &mut first).unwrap();
    extract(&mut ws, &frames[1], &mut again).unwrap();
    extract(&mut ws, &frames[0], &mut again).unwrap();
    assert_eq!(first, again);
}

#[test]
fn wrong_sizes_are_errors_not_panics() {
    let spec = FeatureSpec::default();
    let mut ws = Workspace::new(&spec).unwrap();
    let mut out = vec![0.0f32; spec.len()];
    assert!(extract(&mut ws, &GrayFrame::new(640, 480), &mut out).is_err());
    let bad = GrayFrame {
        width: 320,
        height: 240,
        data: vec![0; 10],
    };
    assert!(extract(&mut ws, &bad, &mut out).is_err());
    assert!(extract(&mut ws, &GrayFrame::new(320, 240), &mut out[..10]).is_err());
    for bad in [
        FeatureSpec {
            tensor_neighbourhood: 4,
            ..spec.clone()
        },
        FeatureSpec {
            radon_bins: 1,
            ..spec.clone()
        },
        FeatureSpec {
            radon_bins: 500,
            ..spec.clone()
        },
        FeatureSpec {
            radon_angles: 0,
            ..spec.clone()
        },
        FeatureSpec {
            tensor_bins: 0,
            ..spec.clone()
        },
        FeatureSpec {
            width: 0,
            ..spec.clone()
        },
        FeatureSpec {
            overlap: f64::NAN,
            ..spec.clone()
        },
        FeatureSpec { grid: 200, ..spec },
    ] {
        assert!(Workspace::new(&bad).is_err(), "{bad:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]
    #[test]
    fn random_frames_give_finite_nonnegative_features(seed in any::<u64>(), style in 0u8..3) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let data: Vec<u8> = (0..320 * 240).map(|i| match style {
            0 => rng.gen(),
            1 => if rng.gen_bool(0.01) { 255 } else { 0 },
            _ => ((i % 320) as u8).wrapping_mul(rng.gen_range(1..4)),
        }).collect();
        let spec = FeatureSpec::default();
        let out = features(&spec, &GrayFrame { width: 320, height: 240, data });
        prop_assert!(out.iter().all(|v| v.is_finite() && *v >= 0.0));
    }
}
