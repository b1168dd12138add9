//! Frame conversion: BT.601 luma, area averaging when shrinking, bilinear when growing, for
//! `image` crate buffers, files and OpenCV `Mat`s.

use opencv::core::{Mat, Scalar, CV_8UC3, CV_8UC4};
use opencv::prelude::*;
use sudav::features::FeatureSpec;
use sudav::image::{convert, GrayFrame};

#[test]
fn gray_frames_of_the_right_size_pass_unchanged() {
    let f = sudav::features::synth::forest_frames(1, 320, 240, 1).remove(0);
    assert_eq!(convert(&f, 320, 240).unwrap(), f);
    let img = image::DynamicImage::ImageLuma8(
        image::GrayImage::from_raw(320, 240, f.data.clone()).unwrap(),
    );
    assert_eq!(convert(&img, 320, 240).unwrap(), f);
}

#[test]
fn colour_becomes_bt601_luma() {
    let spec = FeatureSpec::default();
    for (rgb, y) in [
        ([255u8, 0, 0], 76u8),
        ([0, 255, 0], 150),
        ([0, 0, 255], 29),
        ([10, 200, 30], 124),
    ] {
        let img =
            image::DynamicImage::ImageRgb8(image::RgbImage::from_pixel(320, 240, image::Rgb(rgb)));
        let f = convert(&img, spec.width, spec.height).unwrap();
        let expect =
            (0.299 * rgb[0] as f32 + 0.587 * rgb[1] as f32 + 0.114 * rgb[2] as f32).round() as u8;
        assert_eq!(expect, y);
        assert!(f.data.iter().all(|&v| v == y), "{rgb:?}");
        // The same colour as an OpenCV BGR and BGRA Mat.
        let bgr = Scalar::new(rgb[2] as f64, rgb[1] as f64, rgb[0] as f64, 255.0);
        for typ in [CV_8UC3, CV_8UC4] {
            let mat = Mat::new_rows_cols_with_default(480, 640, typ, bgr).unwrap();
            let g = convert(&mat, spec.width, spec.height).unwrap();
            assert!(
                g.data.iter().all(|&v| v == y),
                "Mat type {typ} {rgb:?}: {}",
                g.data[0]
            );
        }
    }
}

#[test]
fn shrinking_averages_areas() {
    // A 640 x 480 checkerboard of single pixels averages to mid-gray at 320 x 240.
    let img = image::GrayImage::from_fn(640, 480, |x, y| {
        image::Luma([if (x + y) % 2 == 0 { 0 } else { 200 }])
    });
    let f = convert(&image::DynamicImage::ImageLuma8(img), 320, 240).unwrap();
    assert!(f.data.iter().all(|&v| v == 100), "{:?}", &f.data[..8]);
    // Two-by-two blocks: each output pixel is one block's mean.
    let img = image::GrayImage::from_fn(640, 480, |x, y| {
        image::Luma([((x / 2 + y / 2) % 2 * 100) as u8])
    });
    let f = convert(&image::DynamicImage::ImageLuma8(img), 320, 240).unwrap();
    assert_eq!((f.get(0, 0), f.get(1, 0), f.get(1, 1)), (0, 100, 0));
}

#[test]
fn growing_is_bilinear() {
    // A horizontal ramp stays a monotone ramp between its end values.
    let img = image::GrayImage::from_fn(160, 120, |x, _| image::Luma([(x * 255 / 159) as u8]));
    let f = convert(&image::DynamicImage::ImageLuma8(img), 320, 240).unwrap();
    assert_eq!((f.width, f.height), (320, 240));
    for y in [0, 100, 239] {
        let row: Vec<u8> = (0..320).map(|x| f.get(x, y)).collect();
        assert!(row.windows(2).all(|p| p[0] <= p[1]));
        assert_eq!(row[0], 0);
        assert_eq!(row[319], 255);
        // Bilinear: output x maps to source (x + 0.5) / 2 - 0.5.
        let sx: f32 = (101.0 + 0.5) / 2.0 - 0.5;
        let expect = 255.0 / 159.0 * sx; // the ramp is linear in x
        assert!(
            (row[101] as f32 - expect).abs() <= 1.5,
            "{} vs {expect}",
            row[101]
        );
    }
}

#[test]
fn empty_inputs_are_errors() {
    let spec = FeatureSpec::default();
    assert!(convert(&Mat::default(), spec.width, spec.height).is_err());
    let empty = GrayFrame {
        width: 0,
        height: 0,
        data: vec![],
    };
    assert!(convert(&empty, spec.width, spec.height).is_err());
    let gray16 =
        Mat::new_rows_cols_with_default(10, 10, opencv::core::CV_16UC1, Scalar::all(0.0)).unwrap();
    assert!(convert(&gray16, spec.width, spec.height).is_err());
}

#[test]
fn files_are_read_and_converted() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("x.png");
    image::RgbImage::from_pixel(100, 50, image::Rgb([0, 255, 0]))
        .save(&path)
        .unwrap();
    let f = convert(path.as_path(), 320, 240).unwrap();
    assert!(f.data.iter().all(|&v| v == 150));
    let g = sudav::image::load_frame(&path, 320, 240).unwrap();
    assert_eq!(f, g);
    let err = sudav::image::load_frame(&tmp.path().join("nope.png"), 320, 240).unwrap_err();
    assert!(err.to_string().contains("nope.png"), "{err}");
}

/// Pseudo-random bytes (a fixed LCG), so the checks are repeatable.
fn noise(n: usize, seed: u32) -> Vec<u8> {
    let mut x = seed;
    (0..n)
        .map(|_| {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            (x >> 24) as u8
        })
        .collect()
}

#[test]
fn the_area_resize_is_opencvs_inter_area_bit_for_bit() {
    use opencv::core::Size;
    use sudav::image::resize::AreaResize;
    for (sw, sh) in [
        (640, 480),
        (640, 360),
        (1280, 720),
        (960, 720),
        (400, 300),
        (321, 241),
    ] {
        let b = noise(3 * sw * sh, 7);
        // Non-integer luma, as colour images give.
        let luma: Vec<f32> = b
            .chunks_exact(3)
            .map(|p| sudav::image::bt601(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect();
        let src = Mat::new_rows_cols_with_data(sh as i32, sw as i32, &luma).unwrap();
        let mut want = Mat::default();
        opencv::imgproc::resize(
            &src,
            &mut want,
            Size::new(320, 240),
            0.0,
            0.0,
            opencv::imgproc::INTER_AREA,
        )
        .unwrap();
        let mut got = Vec::new();
        AreaResize::default().resize_f32(&luma, (sw, sh), (320, 240), &mut got);
        let want: &[f32] = want.data_typed().unwrap();
        let same = want
            .iter()
            .zip(&got)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{sw} x {sh}");
    }
}

#[test]
fn decoded_frames_become_gray_by_cvtcolor_then_the_area_resize() {
    use opencv::core::Vec3b;
    use sudav::image::{mat::MatToFrame, resize::AreaResize};
    let (w, h) = (64, 48);
    let mut bgr = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(0.0)).unwrap();
    for (i, p) in noise((3 * w * h) as usize, 3).chunks_exact(3).enumerate() {
        let (x, y) = (i as i32 % w, i as i32 / w);
        *bgr.at_2d_mut::<Vec3b>(y, x).unwrap() = Vec3b::from([p[0], p[1], p[2]]);
    }
    let mut gray = Mat::default();
    opencv::imgproc::cvt_color_def(&bgr, &mut gray, opencv::imgproc::COLOR_BGR2GRAY).unwrap();
    let mut want = GrayFrame::new(32, 24);
    AreaResize::default().resize(gray.data_bytes().unwrap(), 64, 48, 64, &mut want);
    let mut conv = MatToFrame::default();
    let mut got = GrayFrame::new(32, 24);
    conv.convert(&bgr, &mut got).unwrap();
    assert_eq!(got, want);
    // A gray frame goes straight to the resize.
    let mut a = GrayFrame::new(32, 24);
    conv.convert(&gray, &mut a).unwrap();
    assert_eq!(a, want);
    // The generic conversion goes through the same luma.
    let g = GrayFrame {
        width: 64,
        height: 48,
        data: gray.data_bytes().unwrap().to_vec(),
    };
    assert_eq!(convert(&bgr, 32, 24).unwrap(), convert(&g, 32, 24).unwrap());
    // Not 8-bit gray, BGR or BGRA: errors saying what was wrong.
    let two =
        Mat::new_rows_cols_with_default(4, 4, opencv::core::CV_8UC2, Scalar::all(0.0)).unwrap();
    let e = conv.convert(&two, &mut a).unwrap_err().to_string();
    assert!(e.contains("2 channels"), "{e}");
    let deep =
        Mat::new_rows_cols_with_default(4, 4, opencv::core::CV_16UC1, Scalar::all(0.0)).unwrap();
    let e = conv.convert(&deep, &mut a).unwrap_err().to_string();
    assert!(e.contains("depth"), "{e}");
}
