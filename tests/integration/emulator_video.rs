//! The emulator's video stream over loopback TCP: PaVE records of real H.264 that the drone
//! codecs' decoder decodes, starting at an IDR for every client.

use crate::common::emulator as common;

use std::io::Read;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use common::{start_with, Client};
use sudav::drone::h264::{nal_types, H264Decoder, NAL_PPS, NAL_SPS};
use sudav::drone::pave::{PaveHeader, PaveReader};
use sudav::emulator::{EmulatorConfig, EmulatorHandle, Ports};

fn video_emulator(pave_68: bool) -> EmulatorHandle {
    start_with(EmulatorConfig {
        ports: Ports::ephemeral(),
        fps: Some(15),
        pave_header_68: pave_68,
        ..EmulatorConfig::default()
    })
}

/// Reads `n` records from `stream`, also returning the raw bytes of the first header.
fn records(stream: &mut TcpStream, n: usize) -> (Vec<(PaveHeader, Vec<u8>)>, Vec<u8>) {
    stream
        .set_read_timeout(Some(Duration::from_millis(500)))
        .expect("timeout");
    let mut reader = PaveReader::new();
    let mut raw = Vec::new();
    let mut out = Vec::new();
    let mut buf = [0u8; 65536];
    let deadline = Instant::now() + Duration::from_secs(20);
    while out.len() < n {
        assert!(Instant::now() < deadline, "only {} records", out.len());
        match stream.read(&mut buf) {
            Ok(0) => panic!("video connection closed"),
            Ok(k) => {
                if raw.len() < 128 {
                    raw.extend_from_slice(&buf[..k.min(128)]);
                }
                reader.push(&buf[..k]);
            }
            Err(_) => continue,
        }
        while let Some(r) = reader.next_record() {
            out.push(r);
        }
    }
    assert_eq!(
        reader.skipped_bytes(),
        0,
        "nothing but records on the stream"
    );
    (out, raw)
}

#[test]
fn every_client_starts_at_an_idr_that_decodes_to_640x360() {
    let emu = video_emulator(false);
    let p = emu.ports();
    let mut first = TcpStream::connect((p.ip, p.video)).expect("video");
    let (recs, raw) = records(&mut first, 20);
    let (h, payload) = &recs[0];
    assert_eq!(&raw[..4], b"PaVE");
    assert!(h.is_idr(), "first record is an IDR");
    assert_eq!((h.video_codec, h.header_size), (4, 64));
    assert_eq!(
        (
            h.encoded_width,
            h.encoded_height,
            h.display_width,
            h.display_height
        ),
        (640, 368, 640, 360)
    );
    assert_eq!(
        (h.total_chunks, h.chunk_index, h.total_slices, h.slice_index),
        (1, 0, 1, 0)
    );
    assert_eq!(h.frame_number, 1);
    let types: Vec<u8> = nal_types(payload).collect();
    assert_eq!(
        &types[..2],
        &[NAL_SPS, NAL_PPS],
        "IDR record = SPS + PPS + slice: {types:?}"
    );
    assert!(h.header1_size > 0 && h.header2_size > 0);
    let mut decoder = H264Decoder::new().expect("decoder");
    let mut decoded = 0;
    for (i, (h, payload)) in recs.iter().enumerate() {
        assert_eq!(h.frame_number as usize, i + 1, "frame numbers +1");
        if i > 0 {
            assert!(h.timestamp_ms >= recs[i - 1].0.timestamp_ms);
            assert!(h.is_idr() || h.frame_type == 3);
        }
        if decoder
            .decode(payload, h.is_idr(), (640, 360))
            .expect("decodes")
        {
            decoded += 1;
            let (luma, w, hh) = decoder.luma();
            assert_eq!((w, hh), (640, 360));
            let mean = luma.iter().map(|v| f64::from(*v)).sum::<f64>() / luma.len() as f64;
            assert!(
                (20.0..235.0).contains(&mean),
                "a picture, not a blank: mean {mean}"
            );
        }
    }
    assert!(decoded >= 19, "decoded {decoded} of 20");
    // 20 frames at 15 fps span about 1.3 s: at least one more IDR within it (1 s interval).
    assert!(recs.iter().skip(1).any(|(h, _)| h.is_idr()), "periodic IDR");
    // A second client joining later also starts at an IDR with its own frame numbers.
    let mut second = TcpStream::connect((p.ip, p.video)).expect("video 2");
    let (recs2, _) = records(&mut second, 3);
    assert!(recs2[0].0.is_idr());
    assert_eq!(recs2[0].0.frame_number, 1);
    let (more, _) = records(&mut first, 3);
    assert!(!more.is_empty(), "the first client keeps streaming");
}

#[test]
fn header_68_switch_and_video_silence() {
    let emu = video_emulator(true);
    let p = emu.ports();
    let mut s = TcpStream::connect((p.ip, p.video)).expect("video");
    let (recs, raw) = records(&mut s, 2);
    assert_eq!(recs[0].0.header_size, 68);
    assert_eq!(&raw[64..68], &[0, 0, 0, 0]);
    let payload_start = &recs[0].1[..4];
    assert_eq!(payload_start, &[0, 0, 0, 1]);
    emu.silence_video(true);
    std::thread::sleep(Duration::from_millis(300));
    s.set_read_timeout(Some(Duration::from_millis(100)))
        .expect("timeout");
    let mut buf = [0u8; 65536];
    while s.read(&mut buf).is_ok_and(|n| n > 0) {}
    std::thread::sleep(Duration::from_millis(500));
    assert!(s.read(&mut buf).is_err(), "no records while silenced");
    emu.silence_video(false);
    let mut reader_stream = s;
    let (recs, _) = records(&mut reader_stream, 1);
    assert!(recs[0].0.is_idr(), "resumes with an IDR");
}

#[test]
fn video_codec_131_switches_to_720p_with_an_idr() {
    let emu = video_emulator(false);
    let p = emu.ports();
    let mut c = Client::new(p);
    c.demo_mode();
    let mut s = TcpStream::connect((p.ip, p.video)).expect("video");
    let _ = records(&mut s, 1);
    c.until(
        "AT*CONFIG={},\"video:video_codec\",\"131\"\r",
        3.0,
        "ACK",
        |p| p.has(1 << 6),
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        assert!(Instant::now() < deadline, "no 720p record");
        let (recs, _) = records(&mut s, 1);
        let h = &recs[0].0;
        if h.display_width == 1280 {
            assert!(h.is_idr(), "the new resolution starts with an IDR");
            assert_eq!((h.encoded_height, h.display_height), (720, 720));
            let mut d = H264Decoder::new().expect("decoder");
            assert!(d.decode(&recs[0].1, true, (1280, 720)).expect("decodes"));
            break;
        }
    }
}
