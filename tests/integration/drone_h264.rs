//! H.264 round trip through the real encoder and decoder, wrapped in PaVE as the drone sends it.

use sudav::drone::h264::{contains_idr, nal_types, H264Decoder, H264Encoder, NAL_PPS, NAL_SPS};
use sudav::drone::pave::{build_record, PaveHeader, PaveReader, FRAME_IDR, FRAME_P};
use sudav::image::resize::AreaResize;
use sudav::image::GrayFrame;

const W: usize = 640;
const H: usize = 360;

/// A moving pattern: smooth gradient plus a bright bar and a dark box that move with `t`.
fn synthetic(t: usize) -> Vec<u8> {
    let mut f = vec![0u8; W * H];
    for y in 0..H {
        for x in 0..W {
            let mut v = ((x + 2 * t) % 256 / 2 + y / 4) as u8;
            if (x + 7 * t) % W < 40 {
                v = 230;
            }
            if (200..260).contains(&y) && (x + W - 5 * t % W) % W < 80 {
                v = 20;
            }
            f[y * W + x] = v;
        }
    }
    f
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (255.0f64 * 255.0 / mse.max(1e-9)).log10()
}

#[test]
fn encode_wrap_stream_decode_round_trip() {
    let mut enc = H264Encoder::new(W, H, 30.0, 2_000_000, 10).unwrap();
    let mut stream = Vec::new();
    let mut originals = Vec::new();
    for t in 0..25 {
        let frame = synthetic(t);
        let e = enc.encode_gray(&frame).unwrap();
        assert!(!e.data.is_empty(), "frame {t} skipped");
        assert_eq!(e.is_idr, t % 10 == 0, "frame {t}");
        assert_eq!(contains_idr(&e.data), e.is_idr);
        if e.is_idr {
            let types: Vec<u8> = nal_types(&e.data).collect();
            assert_eq!(&types[..2], &[NAL_SPS, NAL_PPS], "{types:?}");
            assert!(e.sps_size > 4 && e.pps_size > 4);
            assert_eq!(&e.data[..4], &[0, 0, 0, 1]);
            assert_eq!(&e.data[e.sps_size..e.sps_size + 4], &[0, 0, 0, 1]);
        } else {
            assert_eq!((e.sps_size, e.pps_size), (0, 0));
        }
        let header = PaveHeader {
            header_size: if t % 2 == 0 { 64 } else { 68 },
            frame_number: t as u32,
            timestamp_ms: (t * 33) as u32,
            frame_type: if e.is_idr { FRAME_IDR } else { FRAME_P },
            header1_size: e.sps_size as u8,
            header2_size: e.pps_size as u8,
            ..PaveHeader::default()
        };
        stream.extend(build_record(&header, &e.data));
        originals.push(frame);
    }
    // Start in the middle of record 3: the reader resynchronises, the decoder waits for the IDR.
    let start = stream.len() / 25 * 3 + 17;
    let mut reader = PaveReader::new();
    let mut dec = H264Decoder::new().unwrap();
    let mut decoded = Vec::new();
    for piece in stream[start..].chunks(1400) {
        reader.push(piece);
        while let Some((h, payload)) = reader.next_record() {
            let display = (usize::from(h.display_width), usize::from(h.display_height));
            if dec.decode(&payload, h.is_idr(), display).unwrap() {
                let (luma, w, hh) = dec.luma();
                assert_eq!((w, hh), (W, H));
                decoded.push((h.frame_number as usize, luma.to_vec()));
            }
        }
    }
    assert!(reader.skipped_bytes() > 0);
    // Frames 4..9 are P frames before the first IDR seen: skipped.
    assert_eq!(decoded.first().map(|d| d.0), Some(10));
    assert_eq!(decoded.len(), 15);
    for (n, luma) in &decoded {
        let p = psnr(luma, &originals[*n]);
        assert!(p > 30.0, "frame {n}: PSNR {p:.1} dB");
    }
    // The 320 x 240 gray frame matches the area-averaged original.
    let mut gray = GrayFrame::new(320, 240);
    dec.gray_into(&mut gray);
    let mut want = GrayFrame::new(320, 240);
    AreaResize::default().resize(&originals[24], W, H, W, &mut want);
    assert!(psnr(&gray.data, &want.data) > 32.0);
}

#[test]
fn coded_368_rows_are_cropped_to_display_360() {
    // An encoder at 640 x 368 stands in for the drone's coded size; PaVE says 360 are shown.
    let mut enc = H264Encoder::new(640, 368, 30.0, 2_000_000, 30).unwrap();
    let mut full = vec![0u8; 640 * 368];
    for (i, p) in full.iter_mut().enumerate() {
        *p = if i / 640 >= 360 {
            255
        } else {
            ((i % 640) / 3) as u8
        };
    }
    let e = enc.encode_gray(&full).unwrap();
    let mut dec = H264Decoder::new().unwrap();
    assert!(dec.decode(&e.data, true, (640, 360)).unwrap());
    let (luma, w, h) = dec.luma();
    assert_eq!((w, h), (640, 360));
    assert!(psnr(luma, &full[..640 * 360]) > 30.0);
    let g = dec
        .decode_gray(
            &enc.encode_gray(&full).unwrap().data,
            false,
            (640, 360),
            320,
            240,
        )
        .unwrap()
        .unwrap();
    assert_eq!((g.width, g.height, g.data.len()), (320, 240, 320 * 240));
}

#[test]
fn garbage_payloads_are_errors_or_skips_not_panics() {
    let mut dec = H264Decoder::new().unwrap();
    assert!(!dec.decode(&[1, 2, 3, 4, 5], false, (640, 360)).unwrap());
    assert_eq!(dec.skipped(), 1);
    // Claimed IDR but junk: an error or no picture, never a panic.
    let junk: Vec<u8> = (0..2000u32)
        .map(|i| (i.wrapping_mul(2654435761u32) >> 13) as u8)
        .collect();
    let _ = dec.decode(&junk, true, (640, 360));
}

#[test]
fn area_resize_matches_the_crate_image_conversion() {
    // The drone path scales in-process without allocating; it must agree with the conversion
    // every other frame source uses (OpenCV INTER_AREA in crate::image).
    let mut src = GrayFrame::new(W, H);
    let mut x = 12345u32;
    for p in src.data.iter_mut() {
        x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        *p = (x >> 24) as u8;
    }
    let want = sudav::image::convert(&src, 320, 240).unwrap();
    let mut got = GrayFrame::new(320, 240);
    AreaResize::default().resize(&src.data, W, H, W, &mut got);
    let max = want
        .data
        .iter()
        .zip(&got.data)
        .map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs())
        .max();
    assert!(max <= Some(1), "max difference {max:?}");
}
