//! PaVE video framing (TCP 5555): the 64/68-byte header, record building, and a streaming reader
//! that resynchronises on the `PaVE` signature after garbage (protocol doc §6, vectors §9.5).

/// The 4-byte signature at the start of every header.
pub const SIGNATURE: [u8; 4] = *b"PaVE";
/// The documented header size.
pub const HEADER_LEN: usize = 64;
/// Codec id of H.264 (MPEG4 AVC).
pub const CODEC_H264: u8 = 4;
/// Frame type: IDR (SPS + PPS + IDR slice).
pub const FRAME_IDR: u8 = 1;
/// Frame type: I.
pub const FRAME_I: u8 = 2;
/// Frame type: P.
pub const FRAME_P: u8 = 3;
/// Frame type: headers only.
pub const FRAME_HEADERS: u8 = 4;
/// Largest payload the reader accepts; a bigger `payload_size` is taken as garbage.
pub const MAX_PAYLOAD: usize = 4 << 20;
/// Largest header size the reader accepts (the field is honoured up to this).
pub const MAX_HEADER: usize = 256;

/// Why a PaVE header could not be parsed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PaveError {
    /// Fewer bytes than the header needs.
    #[error("PaVE header truncated: {len} bytes, need {need}")]
    Truncated {
        /// Bytes available.
        len: usize,
        /// Bytes needed.
        need: usize,
    },
    /// The first 4 bytes are not `PaVE`.
    #[error("no PaVE signature: {0:02x?}")]
    BadSignature([u8; 4]),
    /// A header_size below 64 or above [`MAX_HEADER`].
    #[error("PaVE header_size {0} out of range 64..=256")]
    BadHeaderSize(u16),
    /// A payload_size above [`MAX_PAYLOAD`].
    #[error("PaVE payload_size {0} too large")]
    PayloadTooLarge(u32),
}

impl From<PaveError> for crate::Error {
    fn from(err: PaveError) -> Self {
        crate::Error::Link(err.to_string())
    }
}

/// Every field of a PaVE header (§6.2), little-endian on the wire.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PaveHeader {
    /// Version (2 from the SDK; not validated).
    pub version: u8,
    /// Codec ([`CODEC_H264`]).
    pub video_codec: u8,
    /// Header size in bytes (64, or 68 on some firmware).
    pub header_size: u16,
    /// Payload bytes after the header.
    pub payload_size: u32,
    /// Coded width (640 / 1280).
    pub encoded_width: u16,
    /// Coded height (368 / 720).
    pub encoded_height: u16,
    /// Displayed width (640 / 1280).
    pub display_width: u16,
    /// Displayed height (360 / 720): crop to it.
    pub display_height: u16,
    /// Frame number in the stream.
    pub frame_number: u32,
    /// Timestamp, milliseconds.
    pub timestamp_ms: u32,
    /// Chunks carrying this frame (1 on TCP).
    pub total_chunks: u8,
    /// Index of this chunk (0 first).
    pub chunk_index: u8,
    /// Frame type ([`FRAME_IDR`], [`FRAME_P`], ...).
    pub frame_type: u8,
    /// Control bits (0 = data follows).
    pub control: u8,
    /// Payload position in the stream, low word.
    pub stream_byte_position_lw: u32,
    /// Payload position in the stream, high word.
    pub stream_byte_position_uw: u32,
    /// Stream id (opaque).
    pub stream_id: u16,
    /// Slices in the frame.
    pub total_slices: u8,
    /// Index of this slice.
    pub slice_index: u8,
    /// Size of the SPS at the start of the payload (0 if none).
    pub header1_size: u8,
    /// Size of the PPS after it (0 if none).
    pub header2_size: u8,
    /// Reserved bytes 46-47.
    pub reserved2: [u8; 2],
    /// Size of an advertised frame.
    pub advertised_size: u32,
    /// Reserved bytes 52-63.
    pub reserved3: [u8; 12],
}

impl Default for PaveHeader {
    fn default() -> Self {
        PaveHeader {
            version: 2,
            video_codec: CODEC_H264,
            header_size: HEADER_LEN as u16,
            payload_size: 0,
            encoded_width: 640,
            encoded_height: 368,
            display_width: 640,
            display_height: 360,
            frame_number: 0,
            timestamp_ms: 0,
            total_chunks: 1,
            chunk_index: 0,
            frame_type: FRAME_P,
            control: 0,
            stream_byte_position_lw: 0,
            stream_byte_position_uw: 0,
            stream_id: 1,
            total_slices: 1,
            slice_index: 0,
            header1_size: 0,
            header2_size: 0,
            reserved2: [0; 2],
            advertised_size: 0,
            reserved3: [0; 12],
        }
    }
}

fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}

fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

impl PaveHeader {
    /// Parses the first 64 bytes of `b` (the header's `header_size` says how many follow).
    pub fn parse(b: &[u8]) -> Result<PaveHeader, PaveError> {
        if b.len() < HEADER_LEN {
            return Err(PaveError::Truncated {
                len: b.len(),
                need: HEADER_LEN,
            });
        }
        let sig = [b[0], b[1], b[2], b[3]];
        if sig != SIGNATURE {
            return Err(PaveError::BadSignature(sig));
        }
        let header_size = u16_at(b, 6);
        if usize::from(header_size) < HEADER_LEN || usize::from(header_size) > MAX_HEADER {
            return Err(PaveError::BadHeaderSize(header_size));
        }
        let payload_size = u32_at(b, 8);
        if payload_size as usize > MAX_PAYLOAD {
            return Err(PaveError::PayloadTooLarge(payload_size));
        }
        let mut reserved3 = [0u8; 12];
        reserved3.copy_from_slice(&b[52..64]);
        Ok(PaveHeader {
            version: b[4],
            video_codec: b[5],
            header_size,
            payload_size,
            encoded_width: u16_at(b, 12),
            encoded_height: u16_at(b, 14),
            display_width: u16_at(b, 16),
            display_height: u16_at(b, 18),
            frame_number: u32_at(b, 20),
            timestamp_ms: u32_at(b, 24),
            total_chunks: b[28],
            chunk_index: b[29],
            frame_type: b[30],
            control: b[31],
            stream_byte_position_lw: u32_at(b, 32),
            stream_byte_position_uw: u32_at(b, 36),
            stream_id: u16_at(b, 40),
            total_slices: b[42],
            slice_index: b[43],
            header1_size: b[44],
            header2_size: b[45],
            reserved2: [b[46], b[47]],
            advertised_size: u32_at(b, 48),
            reserved3,
        })
    }

    /// The header's bytes: 64, then `header_size - 64` zero bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(usize::from(self.header_size).max(HEADER_LEN));
        b.extend_from_slice(&SIGNATURE);
        b.push(self.version);
        b.push(self.video_codec);
        b.extend_from_slice(&self.header_size.to_le_bytes());
        b.extend_from_slice(&self.payload_size.to_le_bytes());
        for v in [
            self.encoded_width,
            self.encoded_height,
            self.display_width,
            self.display_height,
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&self.frame_number.to_le_bytes());
        b.extend_from_slice(&self.timestamp_ms.to_le_bytes());
        b.extend_from_slice(&[
            self.total_chunks,
            self.chunk_index,
            self.frame_type,
            self.control,
        ]);
        b.extend_from_slice(&self.stream_byte_position_lw.to_le_bytes());
        b.extend_from_slice(&self.stream_byte_position_uw.to_le_bytes());
        b.extend_from_slice(&self.stream_id.to_le_bytes());
        b.extend_from_slice(&[
            self.total_slices,
            self.slice_index,
            self.header1_size,
            self.header2_size,
        ]);
        b.extend_from_slice(&self.reserved2);
        b.extend_from_slice(&self.advertised_size.to_le_bytes());
        b.extend_from_slice(&self.reserved3);
        b.resize(usize::from(self.header_size).max(HEADER_LEN), 0);
        b
    }

    /// Whether the record holds an IDR frame.
    pub fn is_idr(&self) -> bool {
        self.frame_type == FRAME_IDR
    }
}

/// One whole record: `header` with its `payload_size` set to `payload.len()`, then the payload.
pub fn build_record(header: &PaveHeader, payload: &[u8]) -> Vec<u8> {
    let mut h = header.clone();
    h.payload_size = payload.len() as u32;
    let mut out = h.to_bytes();
    out.extend_from_slice(payload);
    out
}

/// Buffers TCP bytes and yields whole `(header, payload)` records, skipping (and counting) any
/// bytes that are not part of a valid record.
#[derive(Debug, Default)]
pub struct PaveReader {
    buf: Vec<u8>,
    start: usize,
    skipped: u64,
    records: u64,
}

impl PaveReader {
    /// An empty reader.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends bytes received from the socket.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && (self.start >= self.buf.len() / 2 || self.start > 1 << 20) {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes skipped so far while resynchronising.
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped
    }

    /// Records yielded so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Bytes buffered and not yet consumed.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Forgets buffered bytes (after a reconnect).
    pub fn clear(&mut self) {
        self.buf.clear();
        self.start = 0;
    }

    /// The next whole record, or `None` until more bytes arrive.
    pub fn next_record(&mut self) -> Option<(PaveHeader, Vec<u8>)> {
        loop {
            let data = &self.buf[self.start..];
            // Find the signature; keep a possible partial signature at the end.
            let pos = data.windows(4).position(|w| w == SIGNATURE);
            let Some(pos) = pos else {
                let keep = (1..4)
                    .rev()
                    .find(|&k| data.len() >= k && SIGNATURE.starts_with(&data[data.len() - k..]))
                    .unwrap_or(0);
                let drop = data.len() - keep;
                self.skipped += drop as u64;
                self.start += drop;
                return None;
            };
            if pos > 0 {
                self.skipped += pos as u64;
                self.start += pos;
                continue;
            }
            if data.len() < HEADER_LEN {
                return None;
            }
            match PaveHeader::parse(data) {
                Ok(h) => {
                    let hs = usize::from(h.header_size);
                    let total = hs + h.payload_size as usize;
                    if data.len() < total {
                        return None;
                    }
                    let payload = data[hs..total].to_vec();
                    self.start += total;
                    self.records += 1;
                    return Some((h, payload));
                }
                Err(_) => {
                    // A false signature: skip one byte and search again.
                    self.skipped += 1;
                    self.start += 1;
                }
            }
        }
    }
}
