//! docs/protocol.md is the specification of the wire protocol. These tests hold it to
//! the code: its golden vectors are the core's, byte for byte, and a second decoder
//! written from the document alone (no postcard, no core code) reads them back to the
//! values the document states.

use std::collections::BTreeMap;

use untether_core::protocol::{self, Message, golden};

const DOC: &str = include_str!("../../docs/protocol.md");

/// The `<!-- golden: NAME -->` blocks of the document: name → bytes.
fn doc_vectors() -> BTreeMap<String, Vec<u8>> {
    let mut vectors = BTreeMap::new();
    let mut rest = DOC;
    while let Some(at) = rest.find("<!-- golden: ") {
        rest = &rest[at + "<!-- golden: ".len()..];
        let name_end = rest.find(" -->").expect("a golden marker ends with -->");
        let name = rest[..name_end].to_string();
        let fence = rest
            .find("```text\n")
            .expect("a golden marker is followed by a text block");
        let body = &rest[fence + "```text\n".len()..];
        let end = body.find("```").expect("the text block closes");
        let bytes = body[..end]
            .split_whitespace()
            .map(|h| u8::from_str_radix(h, 16).unwrap_or_else(|_| panic!("{name}: bad hex {h:?}")))
            .collect();
        assert!(
            vectors.insert(name.clone(), bytes).is_none(),
            "{name} appears twice"
        );
        rest = &body[end..];
    }
    vectors
}

#[test]
fn the_documents_vectors_are_the_cores_golden_vectors() {
    let doc = doc_vectors();
    assert_eq!(doc.len(), golden::EXAMPLES.len(), "{:?}", doc.keys());
    for example in golden::EXAMPLES {
        let bytes = doc
            .get(example.name)
            .unwrap_or_else(|| panic!("{} missing", example.name));
        assert_eq!(bytes.as_slice(), example.frame, "{}", example.name);
        assert_eq!(
            protocol::decode(bytes),
            Ok(example.message),
            "{}",
            example.name
        );
    }
}

/// A decoder written from docs/protocol.md only.
mod independent {
    pub fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = 0xFFFF_FFFFu32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    /// A frame's kind and payload, after the document's receive checks.
    pub fn open(frame: &[u8]) -> Result<(u8, &[u8]), &'static str> {
        if frame.len() > 522 {
            return Err("oversized");
        }
        if frame.len() < 10 {
            return Err("truncated");
        }
        if frame[0..2] != [0x55, 0x54] {
            return Err("bad magic");
        }
        let n = usize::from(u16::from_le_bytes([frame[4], frame[5]]));
        if n > 512 {
            return Err("oversized");
        }
        if frame.len() != 10 + n {
            return Err("length");
        }
        let crc = u32::from_le_bytes(frame[6 + n..].try_into().unwrap());
        if crc32(&frame[..6 + n]) != crc {
            return Err("bad checksum");
        }
        if frame[2] != 2 && frame[3] != 0x01 {
            return Err("unsupported version");
        }
        Ok((frame[3], &frame[6..6 + n]))
    }

    pub struct Reader<'a> {
        bytes: &'a [u8],
    }

    impl<'a> Reader<'a> {
        pub fn new(bytes: &'a [u8]) -> Self {
            Reader { bytes }
        }

        pub fn u8(&mut self) -> u8 {
            let (first, rest) = self.bytes.split_first().expect("payload long enough");
            self.bytes = rest;
            *first
        }

        pub fn varint(&mut self, max_bytes: usize) -> u64 {
            let mut value = 0u64;
            for i in 0..max_bytes {
                let byte = self.u8();
                value |= u64::from(byte & 0x7F) << (7 * i);
                if byte & 0x80 == 0 {
                    return value;
                }
            }
            panic!("varint longer than {max_bytes} bytes");
        }

        pub fn f32(&mut self) -> f32 {
            let (head, rest) = self.bytes.split_at(4);
            self.bytes = rest;
            f32::from_le_bytes(head.try_into().unwrap())
        }

        pub fn f32s<const N: usize>(&mut self) -> [f32; N] {
            std::array::from_fn(|_| self.f32())
        }

        pub fn done(&self) -> bool {
            self.bytes.is_empty()
        }
    }
}

#[test]
fn an_independent_decoder_reads_the_documents_vectors() {
    use independent::{Reader, open};
    let doc = doc_vectors();
    let stand = [
        0.0, 0.625, -1.25, 0.0, 0.625, -1.25, 0.0, -0.625, 1.25, 0.0, -0.625, 1.25,
    ];

    let (kind, payload) = open(&doc["hello"]).unwrap();
    assert_eq!(kind, 0x01);
    let mut r = Reader::new(payload);
    assert_eq!((r.u8(), r.varint(5), r.varint(5)), (2, 0, 0x1234_5678));
    assert!(r.done());

    let (kind, payload) = open(&doc["command"]).unwrap();
    assert_eq!(kind, 0x02);
    let mut r = Reader::new(payload);
    assert_eq!((r.varint(5), r.varint(10)), (300, 1_000_000));
    assert_eq!(r.f32s::<12>(), stand);
    for _ in 0..12 {
        assert_eq!((r.f32(), r.f32()), (8.0, 0.25));
    }
    assert!(r.done());

    let (kind, payload) = open(&doc["state"]).unwrap();
    assert_eq!(kind, 0x03);
    let mut r = Reader::new(payload);
    assert_eq!(
        (r.varint(10), r.varint(5), r.varint(5)),
        (5_000_000, 500, 299)
    );
    assert_eq!(r.f32s::<12>(), stand);
    assert_eq!(r.f32s::<4>(), [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(r.f32s::<3>(), [0.0, 0.0, 0.5]);
    assert_eq!(r.f32s::<3>(), [0.0, 0.0, 9.75]);
    assert_eq!(r.f32s::<4>(), [7.5, 7.5, 7.25, 7.25]);
    assert_eq!((r.u8(), r.f32()), (1, 0.375));
    assert_eq!((r.f32(), r.varint(5)), (7.5, 0));
    assert!(r.done());

    let (kind, payload) = open(&doc["mocap"]).unwrap();
    assert_eq!(kind, 0x04);
    let mut r = Reader::new(payload);
    assert_eq!(
        (r.varint(10), r.varint(5), r.varint(3)),
        (2_500_000, 300, 1)
    );
    assert_eq!(r.f32s::<3>(), [1.5, -0.25, 0.125]);
    assert_eq!(r.f32s::<4>(), [0.0, 0.0, 0.0, 1.0]);
    assert!(r.done());

    let (kind, payload) = open(&doc["estop"]).unwrap();
    assert_eq!(kind, 0x05);
    let mut r = Reader::new(payload);
    assert_eq!((r.varint(10), r.varint(5)), (42, 2));
    assert!(r.done());

    let (kind, payload) = open(&doc["release"]).unwrap();
    assert_eq!(kind, 0x06);
    let mut r = Reader::new(payload);
    assert_eq!((r.varint(10), r.varint(5)), (1000, 2));
    assert!(r.done());

    let (kind, payload) = open(&doc["behaviour"]).unwrap();
    assert_eq!(kind, 0x10);
    let mut r = Reader::new(payload);
    // request 7, variant 1 Walk, gait 0 Crawl, speed, steering
    assert_eq!((r.varint(5), r.varint(5), r.varint(5)), (7, 1, 0));
    assert_eq!((r.f32(), r.f32()), (0.0625, 0.25));
    assert!(r.done());

    let (kind, payload) = open(&doc["status-query"]).unwrap();
    assert_eq!(kind, 0x11);
    let mut r = Reader::new(payload);
    assert_eq!(r.varint(5), 8);
    assert!(r.done());

    let (kind, payload) = open(&doc["status"]).unwrap();
    assert_eq!(kind, 0x12);
    let mut r = Reader::new(payload);
    // request 7, outcome 1 Refused, reason 3 OutOfRange, behaviour 1 Stand
    assert_eq!(
        (r.varint(5), r.varint(5), r.varint(5), r.varint(5)),
        (7, 1, 3, 1)
    );
    assert_eq!((r.f32(), r.f32()), (100.0, 250.0));
    assert_eq!(r.varint(5), 2);
    assert_eq!((r.f32(), r.f32()), (0.125, 7.5));
    assert_eq!(r.varint(5), 0x08);
    // pose: Some, time, position, orientation, position_sigma
    assert_eq!((r.u8(), r.varint(10)), (1, 12_000_000));
    assert_eq!(r.f32s::<3>(), [1.5, -0.25, 0.125]);
    assert_eq!(r.f32s::<4>(), [0.5; 4]);
    assert_eq!(r.f32s::<3>(), [0.0078125, 0.0078125, 0.001953125]);
    assert!(r.done());
}

#[test]
fn the_documents_check_values_hold() {
    assert_eq!(independent::crc32(b"123456789"), 0xCBF4_3926);
    assert_eq!(protocol::crc32(b"123456789"), 0xCBF4_3926);
    let mut out = [0u8; 8];
    let n = protocol::cobs::encode(&[0x11, 0x22, 0x00, 0x33], &mut out).unwrap();
    assert_eq!(&out[..n], &[0x03, 0x11, 0x22, 0x02, 0x33]);
    let n = protocol::cobs::encode(&[0x00], &mut out).unwrap();
    assert_eq!(&out[..n], &[0x01, 0x01]);
    // The maximum sizes the document states.
    assert_eq!(protocol::MAX_FRAME, 522);
    assert_eq!(protocol::MAX_STREAM_FRAME, 526);
    // The hello walk-through.
    let hello = &golden::EXAMPLES[0];
    assert!(matches!(hello.message, Message::Hello(_)));
    assert_eq!(&hello.frame[13..], &0x8c13_6467u32.to_le_bytes());
}
