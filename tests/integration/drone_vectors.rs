//! Protocol test vectors of docs/ardrone2-protocol.md §9: AT commands, navdata, PaVE.

use sudav::drone::at::{self, parse_datagram, AtCommand, AtSequencer};
use sudav::drone::navdata::{self, ctrl, state, Demo, DroneTime, NavdataBuilder, NavdataError};
use sudav::drone::pave::{build_record, PaveHeader, PaveReader, FRAME_IDR, FRAME_P};

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

fn vectors() -> Vec<(u32, AtCommand, &'static str)> {
    use AtCommand::*;
    vec![
        (
            1,
            Ref {
                input: at::REF_BASE,
            },
            "AT*REF=1,290717696\r",
        ),
        (
            2,
            Ref {
                input: at::REF_TAKEOFF,
            },
            "AT*REF=2,290718208\r",
        ),
        (
            3,
            Ref {
                input: at::REF_EMERGENCY,
            },
            "AT*REF=3,290717952\r",
        ),
        (4, AtCommand::hover(), "AT*PCMD=4,0,0,0,0,0\r"),
        (
            5,
            AtCommand::pcmd(0.0, -0.5, 0.0, 0.0),
            "AT*PCMD=5,1,0,-1090519040,0,0\r",
        ),
        (
            6,
            AtCommand::pcmd(-0.1, 0.0, 0.0, 0.3),
            "AT*PCMD=6,1,-1110651699,0,0,1050253722\r",
        ),
        (
            7,
            AtCommand::pcmd(0.0, 0.0, 1.0, 0.0),
            "AT*PCMD=7,1,0,0,1065353216,0\r",
        ),
        (
            8,
            AtCommand::pcmd(0.5, 0.5, -0.5, -0.5),
            "AT*PCMD=8,1,1056964608,1056964608,-1090519040,-1090519040\r",
        ),
        (
            9,
            PcmdMag {
                flag: 1,
                roll: 0.5,
                pitch: 0.0,
                gaz: 0.0,
                yaw: 0.0,
                psi: 0.0,
                psi_accuracy: 0.0,
            },
            "AT*PCMD_MAG=9,1,1056964608,0,0,0,0,0\r",
        ),
        (10, Ftrim, "AT*FTRIM=10\r"),
        (11, Calib { device: 0 }, "AT*CALIB=11,0\r"),
        (
            12,
            AtCommand::config("general:navdata_demo", "TRUE").unwrap(),
            "AT*CONFIG=12,\"general:navdata_demo\",\"TRUE\"\r",
        ),
        (
            13,
            ConfigIds {
                session: "d2e081a3".into(),
                profile: "be27e2e4".into(),
                application: "d87f7e0c".into(),
            },
            "AT*CONFIG_IDS=13,\"d2e081a3\",\"be27e2e4\",\"d87f7e0c\"\r",
        ),
        (
            14,
            Ctrl {
                mode: at::CTRL_ACK,
                arg: 0,
            },
            "AT*CTRL=14,5,0\r",
        ),
        (
            15,
            Ctrl {
                mode: at::CTRL_GET_CONFIG,
                arg: 0,
            },
            "AT*CTRL=15,4,0\r",
        ),
        (16, Comwdg, "AT*COMWDG=16\r"),
        (
            17,
            Led {
                anim: 0,
                freq: 2.0,
                duration: 3,
            },
            "AT*LED=17,0,1073741824,3\r",
        ),
        (
            18,
            AtCommand::config("leds:leds_anim", "0,1073741824,3").unwrap(),
            "AT*CONFIG=18,\"leds:leds_anim\",\"0,1073741824,3\"\r",
        ),
        (
            19,
            AtCommand::config("control:flight_anim", "18,15").unwrap(),
            "AT*CONFIG=19,\"control:flight_anim\",\"18,15\"\r",
        ),
        (
            20,
            AtCommand::config("video:video_codec", "131").unwrap(),
            "AT*CONFIG=20,\"video:video_codec\",\"131\"\r",
        ),
    ]
}

#[test]
fn at_vectors_encode_exactly_and_parse_back() {
    for (seq, cmd, text) in vectors() {
        assert_eq!(cmd.encode(seq), text);
        let parsed = parse_datagram(text.as_bytes());
        assert_eq!(parsed, vec![Ok((seq, cmd.clone()))], "{text:?}");
    }
}

#[test]
fn at_packed_ref_pcmd() {
    let mut seq = AtSequencer::new();
    for _ in 0..20 {
        seq.pack(&[AtCommand::Comwdg]);
    }
    let grams = seq.pack(&[
        AtCommand::Ref {
            input: at::REF_BASE,
        },
        AtCommand::hover(),
    ]);
    assert_eq!(
        grams,
        vec![b"AT*REF=21,290717696\rAT*PCMD=22,0,0,0,0,0\r".to_vec()]
    );
    let parsed = parse_datagram(&grams[0]);
    assert_eq!(parsed.len(), 2);
    assert_eq!(parsed[1], Ok((22, AtCommand::hover())));
}

#[test]
fn at_parser_cases_of_section_9_1() {
    assert_eq!(
        parse_datagram(b"AT*FTRIM=5,\r"),
        vec![Ok((5, AtCommand::Ftrim))]
    );
    assert_eq!(
        parse_datagram(b"AT*COMWDG=6\r\0"),
        vec![Ok((6, AtCommand::Comwdg))]
    );
    assert_eq!(
        parse_datagram(b"AT*CTRL=7,0\r"),
        vec![Ok((7, AtCommand::Ctrl { mode: 0, arg: 0 }))]
    );
    match &parse_datagram(b"AT*PCMD=4,1,-1110651699,0,0,0\r")[0] {
        Ok((4, AtCommand::Pcmd { roll, .. })) => assert_eq!(roll.to_bits(), (-0.1f32).to_bits()),
        other => panic!("{other:?}"),
    }
    // NAD forms without the base.
    assert_eq!(
        parse_datagram(b"AT*REF=2,512\r"),
        vec![Ok((2, AtCommand::Ref { input: 512 }))]
    );
    assert_eq!(
        parse_datagram(b"AT*CTRL=0,5,0\r"),
        vec![Ok((0, AtCommand::Ctrl { mode: 5, arg: 0 }))]
    );
    // LF, CRLF and NUL-terminated commands in one datagram.
    let mixed = parse_datagram(b"AT*REF=1,0\nAT*COMWDG=2\r\nAT*FTRIM=3\r\0AT*PMODE=4,2\r");
    assert_eq!(mixed.len(), 4);
    assert_eq!(mixed[2], Ok((3, AtCommand::Ftrim)));
    assert_eq!(
        mixed[3],
        Ok((
            4,
            AtCommand::Other {
                name: "PMODE".into(),
                args: vec!["2".into()]
            }
        ))
    );
    // Malformed commands are errors, the good ones around them still parse.
    let bad = parse_datagram(b"XX*REF=1,0\rAT*REF=x,0\rAT*PCMD=3,1,0\rAT*ref=4,1\rAT*REF=5,0\r");
    assert!(matches!(bad[0], Err(at::AtError::NoPrefix(_))));
    assert!(matches!(bad[1], Err(at::AtError::BadSequence(_))));
    assert!(matches!(bad[2], Err(at::AtError::MissingArgument { .. })));
    assert!(matches!(bad[3], Err(at::AtError::BadName(_))));
    assert_eq!(bad[4], Ok((5, AtCommand::Ref { input: 0 })));
    assert!(matches!(
        parse_datagram(&[b'A'; 1025])[0],
        Err(at::AtError::TooLong(1025))
    ));
}

const BOOTSTRAP: &str = "88 77 66 55 10 0c 80 4f 01 00 00 00 00 00 00 00 ff ff 08 00 a6 02 00 00";

#[test]
fn navdata_bootstrap_9_2() {
    let bytes = hex(BOOTSTRAP);
    let nav = navdata::parse(&bytes).unwrap();
    assert_eq!(nav.header.state, 0x4F80_0C10);
    assert_eq!(nav.header.sequence, 1);
    assert_eq!(nav.checksum, 678);
    assert!(nav.has(state::NAVDATA_BOOTSTRAP) && nav.has(state::COM_WATCHDOG));
    assert!(nav.demo.is_none() && nav.tags.is_empty());
    assert_eq!(NavdataBuilder::bootstrap(0x4F80_0C10, 1), bytes);
    let acked = NavdataBuilder::bootstrap(0x4F80_0C50, 1);
    assert_eq!(navdata::parse(&acked).unwrap().checksum, 742);
}

fn demo_9_3() -> Demo {
    Demo {
        battery_percent: 87,
        theta_mdeg: 1500.0,
        phi_mdeg: -2500.0,
        psi_mdeg: 90000.0,
        altitude_mm: 1000,
        vx: 120.5,
        vy: -30.25,
        vz: 0.0,
        ..Demo::new(ctrl::HOVERING, 0)
    }
}

#[test]
fn navdata_demo_9_3() {
    let mut expected = hex("88 77 66 55 81 04 80 0f d2 04 00 00 00 00 00 00
         00 00 94 00 00 00 04 00 57 00 00 00 00 80 bb 44
         00 40 1c c5 00 c8 af 47 e8 03 00 00 00 00 f1 42
         00 00 f2 c1 00 00 00 00 00 00 00 00 00 00 00 00");
    expected.resize(0x70, 0);
    expected.extend(hex("03 00 00 00 00 00 80 3f 00 00 00 00 00 00 00 00
         00 00 00 00 00 00 80 3f 00 00 00 00 00 00 00 00
         00 00 00 00 00 00 80 3f 00 00 00 00 00 00 00 00
         00 00 00 00 ff ff 08 00 02 0f 00 00"));
    assert_eq!(expected.len(), 172);
    let built = NavdataBuilder::new(0x0F80_0481, 1234)
        .demo(&demo_9_3())
        .build();
    assert_eq!(built, expected);
    let nav = navdata::parse(&expected).unwrap();
    assert_eq!(nav.header.sequence, 1234);
    assert_eq!(nav.checksum, 3842);
    for bit in [
        state::FLY,
        state::CAMERA,
        state::NAVDATA_DEMO,
        state::PIC_VERSION,
        state::ACQ_THREAD_ON,
    ] {
        assert!(nav.has(bit));
    }
    let d = nav.demo.unwrap();
    assert_eq!(d, demo_9_3());
    assert_eq!((d.major(), d.minor()), (ctrl::HOVERING, 0));
    assert_eq!(d.theta_mdeg / 1000.0, 1.5);
    assert_eq!(d.detection_camera_type, 3);
}

const TIME_9_4: &str =
    "88 77 66 55 81 04 80 0f d3 04 00 00 00 00 00 00 01 00 08 00 90 d0 a3 00 ff ff 08 00 b1 05 00 00";

#[test]
fn navdata_time_9_4() {
    let bytes = hex(TIME_9_4);
    let nav = navdata::parse(&bytes).unwrap();
    let t = nav.time.unwrap();
    assert_eq!((t.seconds(), t.micros()), (5, 250_000));
    assert_eq!(nav.checksum, 1457);
    assert_eq!(nav.tags, vec![navdata::TAG_TIME]);
    assert_eq!(
        NavdataBuilder::new(0x0F80_0481, 1235)
            .time(DroneTime::new(5, 250_000))
            .build(),
        bytes
    );
}

#[test]
fn navdata_unknown_options_are_skipped_by_size() {
    let bytes = NavdataBuilder::new(0x0F80_0481, 7)
        .option(16, &[0xAB; 324])
        .demo(&demo_9_3())
        .option(26, &[1, 2, 3, 4])
        .build();
    let nav = navdata::parse(&bytes).unwrap();
    assert_eq!(nav.tags, vec![16, 0, 26]);
    assert_eq!(nav.demo.unwrap().battery_percent, 87);
}

#[test]
fn navdata_every_malformed_case_is_a_typed_error() {
    let good = NavdataBuilder::new(0x0F80_0481, 1234)
        .demo(&demo_9_3())
        .build();
    // Truncated at every length.
    for n in 0..good.len() {
        let e = navdata::parse(&good[..n]).unwrap_err();
        assert!(
            matches!(
                e,
                NavdataError::Truncated { .. }
                    | NavdataError::OptionPastEnd { .. }
                    | NavdataError::NoChecksum
            ),
            "{n}: {e:?}"
        );
    }
    // Wrong magic.
    let mut b = good.clone();
    b[0] = 0x00;
    assert_eq!(navdata::parse(&b), Err(NavdataError::BadMagic(0x5566_7700)));
    // The alternative magic is accepted (checksum recomputed by the builder).
    let alt = NavdataBuilder::with_header(navdata::Header {
        magic: navdata::MAGIC_ALT,
        ..Default::default()
    })
    .build();
    assert!(navdata::parse(&alt).is_ok());
    // Bad checksum: flip one payload byte.
    let mut b = good.clone();
    b[30] ^= 1;
    assert!(matches!(
        navdata::parse(&b),
        Err(NavdataError::BadChecksum { found: 3842, .. })
    ));
    // Option size past the end.
    let mut b = good.clone();
    b[18..20].copy_from_slice(&500u16.to_le_bytes());
    assert!(matches!(
        navdata::parse(&b),
        Err(NavdataError::OptionPastEnd {
            offset: 16,
            size: 500,
            ..
        })
    ));
    // Option size below 4.
    let mut b = good.clone();
    b[18..20].copy_from_slice(&3u16.to_le_bytes());
    assert!(matches!(
        navdata::parse(&b),
        Err(NavdataError::OptionTooSmall { size: 3, .. })
    ));
    // Demo of the wrong size (consistent otherwise).
    let short_demo = NavdataBuilder::new(1, 1).option(0, &[0; 100]).build();
    assert!(matches!(
        navdata::parse(&short_demo),
        Err(NavdataError::OptionSize {
            tag: 0,
            size: 104,
            expected: 148
        })
    ));
    // Checksum option of the wrong size.
    let mut b = hex(BOOTSTRAP);
    b[18] = 12;
    b.extend([0; 4]);
    assert!(matches!(
        navdata::parse(&b),
        Err(NavdataError::OptionSize { tag: 0xFFFF, .. })
    ));
    // No checksum option at all.
    let mut b = NavdataBuilder::new(1, 1).option(26, &[0; 4]).build();
    b.truncate(24);
    assert_eq!(navdata::parse(&b), Err(NavdataError::NoChecksum));
}

const PAVE_A: &str = "50 61 56 45 02 04 40 00 06 00 00 00 80 02 70 01
    80 02 68 01 01 00 00 00 e8 03 00 00 01 00 01 00
    00 00 00 00 00 00 00 00 01 00 01 00 00 00 00 00
    00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00
    00 00 00 01 09 f0";
const PAVE_B: &str = "50 61 56 45 02 04 44 00 06 00 00 00 80 02 70 01
    80 02 68 01 02 00 00 00 09 04 00 00 01 00 03 00
    00 00 00 00 00 00 00 00 01 00 01 00 00 00 00 00
    00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00
    00 00 00 00 00 00 00 01 09 f0";

#[test]
fn pave_headers_9_5() {
    let a = hex(PAVE_A);
    let b = hex(PAVE_B);
    assert_eq!((a.len(), b.len()), (70, 74));
    let ha = PaveHeader::parse(&a).unwrap();
    assert_eq!(
        (ha.version, ha.video_codec, ha.header_size, ha.payload_size),
        (2, 4, 64, 6)
    );
    assert_eq!(
        (
            ha.encoded_width,
            ha.encoded_height,
            ha.display_width,
            ha.display_height
        ),
        (640, 368, 640, 360)
    );
    assert_eq!(
        (
            ha.frame_number,
            ha.timestamp_ms,
            ha.total_chunks,
            ha.chunk_index
        ),
        (1, 1000, 1, 0)
    );
    assert_eq!(
        (ha.frame_type, ha.stream_id, ha.total_slices, ha.slice_index),
        (FRAME_IDR, 1, 1, 0)
    );
    let hb = PaveHeader::parse(&b).unwrap();
    assert_eq!(
        (
            hb.header_size,
            hb.frame_type,
            hb.frame_number,
            hb.timestamp_ms
        ),
        (68, FRAME_P, 2, 1033)
    );
    // The builder reproduces both records byte for byte.
    let payload = [0, 0, 0, 1, 9, 0xf0];
    let ha2 = PaveHeader {
        frame_number: 1,
        timestamp_ms: 1000,
        frame_type: FRAME_IDR,
        ..PaveHeader::default()
    };
    assert_eq!(build_record(&ha2, &payload), a);
    let hb2 = PaveHeader {
        header_size: 68,
        frame_number: 2,
        timestamp_ms: 1033,
        frame_type: FRAME_P,
        ..PaveHeader::default()
    };
    assert_eq!(build_record(&hb2, &payload), b);
}

#[test]
fn pave_reader_5_byte_pieces_and_garbage() {
    let mut stream = hex(PAVE_A);
    stream.extend(hex(PAVE_B));
    let mut r = PaveReader::new();
    let mut out = Vec::new();
    for piece in stream.chunks(5) {
        r.push(piece);
        while let Some(rec) = r.next_record() {
            out.push(rec);
        }
    }
    assert_eq!(out.len(), 2);
    for (_, p) in &out {
        assert_eq!(p, &vec![0, 0, 0, 1, 9, 0xf0]);
    }
    assert_eq!(r.skipped_bytes(), 0);
    // Garbage (including a false "PaVE" with a bad header size) before and between records.
    let mut g = b"junkPa".to_vec();
    g.extend(
        b"PaVE\x02\x04\x10\x00rest-of-false-header-------------------------------------------",
    );
    g.extend(hex(PAVE_A));
    g.extend(b"xyz");
    g.extend(hex(PAVE_B));
    let mut r = PaveReader::new();
    let mut n = 0;
    for piece in g.chunks(7) {
        r.push(piece);
        while let Some((h, p)) = r.next_record() {
            assert_eq!(p, vec![0, 0, 0, 1, 9, 0xf0]);
            assert_eq!(h.frame_number, n + 1);
            n += 1;
        }
    }
    assert_eq!(n, 2);
    assert_eq!(r.skipped_bytes() as usize, g.len() - 70 - 74);
}
