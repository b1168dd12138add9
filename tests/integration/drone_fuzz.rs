//! Property tests: the navdata, PaVE and AT parsers never panic on arbitrary bytes, and valid
//! records survive arbitrary garbage and chunking. Each property runs `PROPTEST_CASES` inputs (default 5 000).

use proptest::prelude::*;
use sudav::drone::at::{parse_datagram, AtCommand};
use sudav::drone::navdata::{self, ctrl, Demo, NavdataBuilder};
use sudav::drone::pave::{build_record, PaveHeader, PaveReader, FRAME_IDR};

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5_000)
}

fn good_navdata(seq: u32, battery: u32) -> Vec<u8> {
    let d = Demo {
        battery_percent: battery,
        altitude_mm: 800,
        ..Demo::new(ctrl::FLYING, 0)
    };
    NavdataBuilder::new(0x0F80_0481, seq)
        .demo(&d)
        .option(26, &[9; 4])
        .build()
}

proptest! {
    // 5 000 cases each by default (fast suite); PROPTEST_CASES=20000 was run for the report.
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// random byte strings (0-600 bytes, the magic forced in half of them).
    #[test]
    fn navdata_random_bytes_never_panic(mut bytes in proptest::collection::vec(any::<u8>(), 0..600), magic in any::<bool>()) {
        if magic && bytes.len() >= 4 {
            bytes[..4].copy_from_slice(&navdata::MAGIC.to_le_bytes());
        }
        let _ = navdata::parse(&bytes);
    }

    /// mutations (1-4 byte changes, or a truncation) of a valid demo packet: each is
    /// rejected, or parses to a packet whose checksum really matches.
    #[test]
    fn navdata_mutations_are_rejected_or_consistent(
        edits in proptest::collection::vec((0usize..200, any::<u8>()), 1..4),
        cut in 0usize..220,
    ) {
        let mut b = good_navdata(5, 50);
        for (i, v) in edits {
            let n = b.len();
            b[i % n] = v;
        }
        b.truncate(cut.max(1));
        if let Ok(nav) = navdata::parse(&b) {
            let end = b.len() - 8;
            prop_assert_eq!(nav.checksum, navdata::checksum(&b[..end]));
        }
    }

    /// random byte streams fed in random pieces to the PaVE reader.
    #[test]
    fn pave_reader_random_bytes_never_panic(
        bytes in proptest::collection::vec(any::<u8>(), 0..2000),
        piece in 1usize..300,
        sig_at in proptest::collection::vec(0usize..2000, 0..4),
    ) {
        let mut bytes = bytes;
        for at in sig_at {
            if at + 8 <= bytes.len() {
                bytes[at..at + 4].copy_from_slice(b"PaVE");
                bytes[at + 6] = 64;
                bytes[at + 7] = 0;
            }
        }
        let mut r = PaveReader::new();
        let mut consumed = 0u64;
        for p in bytes.chunks(piece) {
            r.push(p);
            while let Some((h, payload)) = r.next_record() {
                prop_assert_eq!(payload.len(), h.payload_size as usize);
                consumed += u64::from(h.header_size) + u64::from(h.payload_size);
            }
        }
        prop_assert_eq!(consumed + r.skipped_bytes() + r.buffered() as u64, bytes.len() as u64);
    }

    /// streams of 3 valid records with random garbage (no `P` byte, so no false
    /// signature) between them, in random pieces: all 3 come out intact.
    #[test]
    fn pave_reader_recovers_every_record(
        garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>().prop_filter("no P", |b| *b != b'P'), 0..100), 3),
        piece in 1usize..200,
        big in any::<bool>(),
    ) {
        let mut stream = Vec::new();
        for (i, g) in garbage.iter().enumerate() {
            stream.extend(g);
            let h = PaveHeader { header_size: if big { 68 } else { 64 }, frame_number: i as u32, frame_type: FRAME_IDR, ..PaveHeader::default() };
            let payload: Vec<u8> = (0..(i * 37 + 5)).map(|k| k as u8).collect();
            stream.extend(build_record(&h, &payload));
        }
        let mut r = PaveReader::new();
        let mut n = 0u32;
        for p in stream.chunks(piece) {
            r.push(p);
            while let Some((h, payload)) = r.next_record() {
                prop_assert_eq!(h.frame_number, n);
                prop_assert_eq!(payload.len(), n as usize * 37 + 5);
                n += 1;
            }
        }
        prop_assert_eq!(n, 3);
        prop_assert_eq!(r.skipped_bytes() as usize, garbage.iter().map(Vec::len).sum::<usize>());
    }

    /// random AT datagrams (printable-ish bytes plus CR/LF/NUL/quotes): never a panic.
    #[test]
    fn at_random_datagrams_never_panic(bytes in proptest::collection::vec(prop_oneof![
        Just(b'\r'), Just(b'\n'), Just(0u8), Just(b'"'), Just(b','), Just(b'='), Just(b'*'),
        Just(b'A'), Just(b'T'), 0x20u8..0x7f, any::<u8>()], 0..1100)) {
        let _ = parse_datagram(&bytes);
    }

    /// random PCMDs: encode then parse gives the same clamped values, bit for bit.
    #[test]
    fn at_pcmd_round_trip(r in -2.0f32..2.0, p in -2.0f32..2.0, g in -2.0f32..2.0, y in -2.0f32..2.0, seq in 1u32..u32::MAX) {
        let cmd = AtCommand::pcmd(r, p, g, y);
        let parsed = parse_datagram(cmd.encode(seq).as_bytes());
        prop_assert_eq!(parsed, vec![Ok((seq, cmd))]);
    }
}
