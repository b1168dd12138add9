//! Frame conversion: BT.601 luma, area averaging when shrinking, bilinear when growing, for
//! `image` crate buffers, files and OpenCV `Mat`s.

use opencv::core::{Mat, Scalar, CV_8UC3, CV_8UC4};
use sudav::features::FeatureSpec;
use sudav::image::{to_spec_frame, GrayFrame};

#[test]
fn gray_frames_of_the_right_size_pass_unchanged() {
    let f = sudav::features::synth::forest_frames(1, 320, 240, 1).remove(0);
    assert_eq!(to_spec_frame(&f, &FeatureSpec::default()).unwrap(), f);
    let img = image::DynamicImage::ImageLuma8(
        image::GrayImage::from_raw(320, 240, f.data.clone()).unwrap(),
    );
    assert_eq!(to_spec_frame(&img, &FeatureSpec::default()).unwrap(), f);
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
        let f = to_spec_frame(&img, &spec).unwrap();
        let expect =
            (0.299 * rgb[0] as f32 + 0.587 * rgb[1] as f32 + 0.114 * rgb[2] as f32).round() as u8;
        assert_eq!(expect, y);
        assert!(f.data.iter().all(|&v| v == y), "{rgb:?}");
        // The same colour as an OpenCV BGR and BGRA Mat.
        let bgr = Scalar::new(rgb[2] as f64, rgb[1] as f64, rgb[0] as f64, 255.0);
        for typ in [CV_8UC3, CV_8UC4] {
            let mat = Mat::new_rows_cols_with_default(480, 640, typ, bgr).unwrap();
            let g = to_spec_frame(&mat, &spec).unwrap();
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
    let f = to_spec_frame(
        &image::DynamicImage::ImageLuma8(img),
        &FeatureSpec::default(),
    )
    .unwrap();
    assert!(f.data.iter().all(|&v| v == 100), "{:?}", &f.data[..8]);
    // Two-by-two blocks: each output pixel is one block's mean.
    let img = image::GrayImage::from_fn(640, 480, |x, y| {
        image::Luma([((x / 2 + y / 2) % 2 * 100) as u8])
    });
    let f = to_spec_frame(
        &image::DynamicImage::ImageLuma8(img),
        &FeatureSpec::default(),
    )
    .unwrap();
    assert_eq!((f.get(0, 0), f.get(1, 0), f.get(1, 1)), (0, 100, 0));
}

#[test]
fn growing_is_bilinear() {
    // A horizontal ramp stays a monotone ramp between its end values.
    let img = image::GrayImage::from_fn(160, 120, |x, _| image::Luma([(x * 255 / 159) as u8]));
    let f = to_spec_frame(
        &image::DynamicImage::ImageLuma8(img),
        &FeatureSpec::default(),
    )
    .unwrap();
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
    assert!(to_spec_frame(&Mat::default(), &spec).is_err());
    let empty = GrayFrame {
        width: 0,
        height: 0,
        data: vec![],
    };
    assert!(to_spec_frame(&empty, &spec).is_err());
    let gray16 =
        Mat::new_rows_cols_with_default(10, 10, opencv::core::CV_16UC1, Scalar::all(0.0)).unwrap();
    assert!(to_spec_frame(&gray16, &spec).is_err());
}

#[test]
fn files_are_read_and_converted() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("x.png");
    image::RgbImage::from_pixel(100, 50, image::Rgb([0, 255, 0]))
        .save(&path)
        .unwrap();
    let f = to_spec_frame(path.as_path(), &FeatureSpec::default()).unwrap();
    assert!(f.data.iter().all(|&v| v == 150));
    let g = sudav::image::load_spec_frame(&path, &FeatureSpec::default()).unwrap();
    assert_eq!(f, g);
    let err = sudav::image::load_spec_frame(&tmp.path().join("nope.png"), &FeatureSpec::default())
        .unwrap_err();
    assert!(err.to_string().contains("nope.png"), "{err}");
}
