//! The contract of the wire layer, tested.

use super::*;
use proptest::prelude::*;

/// Re-frames `frame` after `edit` changed its header or payload, with a valid CRC, so
/// a test reaches the checks behind the CRC.
fn refit_crc(mut frame: Vec<u8>) -> Vec<u8> {
    let crc_at = frame.len() - TRAILER_LEN;
    let crc = crc32(&frame[..crc_at]);
    frame[crc_at..].copy_from_slice(&crc.to_le_bytes());
    frame
}

fn golden(name: &str) -> Vec<u8> {
    golden::EXAMPLES
        .iter()
        .find(|e| e.name == name)
        .unwrap()
        .frame
        .to_vec()
}

#[test]
fn every_truncation_of_every_example_is_an_error() {
    for e in golden::EXAMPLES {
        for len in 0..e.frame.len() {
            let result = decode(&e.frame[..len]);
            assert!(
                matches!(result, Err(Error::Truncated | Error::BadChecksum)),
                "{} cut at {len}: {result:?}",
                e.name
            );
        }
    }
}

#[test]
fn every_single_bit_flip_is_detected() {
    for e in golden::EXAMPLES {
        for bit in 0..e.frame.len() * 8 {
            let mut corrupt = e.frame.to_vec();
            corrupt[bit / 8] ^= 1 << (bit % 8);
            assert!(decode(&corrupt).is_err(), "{} bit {bit}", e.name);
        }
    }
}

#[test]
fn trailing_and_oversized_input_is_refused() {
    let mut long = golden("estop");
    long.push(0);
    assert_eq!(decode(&long), Err(Error::TrailingBytes));
    assert_eq!(decode(&[0x55; MAX_FRAME + 1]), Err(Error::Oversized));
    // A length field beyond MAX_PAYLOAD, in a datagram that is long enough.
    let mut big = vec![0u8; MAX_FRAME];
    big[..6].copy_from_slice(&[0x55, 0x54, VERSION, 0x02, 0x01, 0x02]);
    assert_eq!(decode(&big), Err(Error::Oversized));
}

#[test]
fn header_errors_are_named() {
    let mut magic = golden("estop");
    magic[0] = b'X';
    assert_eq!(decode(&refit_crc(magic)), Err(Error::BadMagic));

    let mut version = golden("command");
    version[2] = VERSION + 1;
    assert_eq!(decode(&refit_crc(version)), Err(Error::UnsupportedVersion));

    let mut kind = golden("estop");
    kind[3] = 0x7e;
    assert_eq!(decode(&refit_crc(kind)), Err(Error::UnknownKind));

    let mut signed = golden("estop");
    signed[3] |= AUTHENTICATED_KIND_BIT;
    assert_eq!(decode(&refit_crc(signed)), Err(Error::Unauthenticated));
}

#[test]
fn a_hello_of_another_version_is_still_read() {
    let mut hello = golden("hello");
    hello[2] = 9; // header version
    hello[6] = 9; // Hello::protocol_version
    match decode(&refit_crc(hello)) {
        Ok(Message::Hello(h)) => assert_eq!(h.protocol_version, 9),
        other => panic!("{other:?}"),
    }
}

#[test]
fn payload_errors_are_named() {
    // An estop whose Peer discriminant (last payload byte) is out of range.
    let mut peer = golden("estop");
    peer[7] = 0x09;
    assert_eq!(decode(&refit_crc(peer)), Err(Error::BadPayload));

    // A status query with a byte too many in its payload.
    let mut extra = golden("status-query");
    extra.insert(7, 0x00);
    extra[4] += 1;
    assert_eq!(decode(&refit_crc(extra)), Err(Error::PayloadTrailingBytes));

    // A NaN joint target, written by hand past the encoder (which refuses it too).
    let mut nan = golden("command");
    let first_target = 6 + 2 + 3; // header, varint 300, varint 1_000_000
    nan[first_target..first_target + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_eq!(decode(&refit_crc(nan)), Err(Error::NonFinite));
}

#[test]
fn an_orientation_that_is_not_a_unit_quaternion_is_refused_both_ways() {
    let Message::State(mut state) = golden::EXAMPLES[2].message else {
        unreachable!()
    };
    for q in [[0.0; 4], [0.5, 0.0, 0.0, 0.0], [1.02, 0.0, 0.0, 0.0]] {
        state.orientation = q;
        let mut buffer = [0u8; MAX_FRAME];
        assert_eq!(
            encode(&Message::State(state), &mut buffer),
            Err(Error::NonUnitOrientation)
        );
        // Written by hand past the encoder: the receiver refuses it too.
        let mut frame = golden("state");
        // After the orientation: rate and acceleration (24 bytes), foot forces (16),
        // ir_range Some (5), battery (4), faults 0 (1).
        let at = frame.len() - TRAILER_LEN - 50 - 16;
        for (i, v) in q.iter().enumerate() {
            frame[at + 4 * i..at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
        }
        assert_eq!(decode(&refit_crc(frame)), Err(Error::NonUnitOrientation));
    }
    // Float rounding of a normalised quaternion passes.
    state.orientation = [0.999_9, 0.0, 0.0, 0.0];
    let mut buffer = [0u8; MAX_FRAME];
    assert!(encode(&Message::State(state), &mut buffer).is_ok());
}

#[test]
fn refusals_are_counted_by_the_documents_names() {
    let mut refused = Refused::default();
    assert_eq!(refused.to_string(), "none");
    refused.count(Error::BadChecksum);
    refused.count(Error::BadChecksum);
    refused.count(Error::NonFinite);
    refused.count(Error::BufferTooSmall);
    assert_eq!(refused.total(), 3);
    assert_eq!(refused.get(Error::BadChecksum), 2);
    assert_eq!(refused.to_string(), "bad checksum 2, non-finite 1");
}

#[test]
fn emit_refuses_small_buffers_and_non_finite_values() {
    for e in golden::EXAMPLES {
        let len = e.message.buffer_len();
        for short in [0, 1, HEADER_LEN, len - 1] {
            let mut buffer = vec![0u8; short];
            assert_eq!(
                e.message.emit(&mut buffer),
                Err(Error::BufferTooSmall),
                "{}",
                e.name
            );
        }
    }
    let Message::Command(mut command) = golden::EXAMPLES[1].message else {
        panic!()
    };
    command.gains[3].kd = f32::INFINITY;
    assert_eq!(
        Message::Command(command).emit(&mut [0; MAX_FRAME]),
        Err(Error::NonFinite)
    );
}

#[test]
fn stream_encoding_round_trips_through_the_accumulator() {
    let mut stream = Vec::new();
    for e in golden::EXAMPLES {
        let mut buffer = [0u8; MAX_STREAM_FRAME];
        stream.extend_from_slice(encode_stream(&e.message, &mut buffer).unwrap());
    }
    assert_eq!(
        stream.iter().filter(|&&b| b == 0).count(),
        golden::EXAMPLES.len()
    );
    let mut acc = cobs::CobsAccumulator::<MAX_STREAM_FRAME>::new();
    let mut window = &stream[..];
    let mut decoded = Vec::new();
    loop {
        match acc.feed(window) {
            cobs::Feed::Consumed => break,
            cobs::Feed::Frame { frame, rest } => {
                decoded.push(decode(frame).unwrap());
                window = rest;
            }
            cobs::Feed::Dropped { error, .. } => panic!("{error:?}"),
        }
    }
    assert_eq!(decoded, golden::EXAMPLES.map(|e| e.message).to_vec());
}

/// A frame around arbitrary payload bytes, with a valid CRC.
fn frame_around(kind: u8, payload: &[u8]) -> Vec<u8> {
    let mut frame = vec![0x55, 0x54, VERSION, kind];
    frame.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    frame.extend_from_slice(payload);
    frame.extend_from_slice(&[0; 4]);
    refit_crc(frame)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10_000))]

    #[test]
    fn random_datagrams_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = decode(&bytes);
    }

    #[test]
    fn random_payloads_behind_a_valid_header_never_panic(
        kind in prop::sample::select(Kind::ALL.map(|k| k as u8).to_vec()),
        payload in proptest::collection::vec(any::<u8>(), 0..200),
    ) {
        match decode(&frame_around(kind, &payload)) {
            Ok(message) => {
                prop_assert!(message.is_finite() && message.has_unit_orientations());
                // Whatever decodes re-encodes to a frame that decodes to the same.
                let mut buffer = [0u8; MAX_FRAME];
                let again = encode(&message, &mut buffer).unwrap();
                prop_assert_eq!(decode(again), Ok(message));
            }
            Err(e) => prop_assert!(matches!(
                e,
                Error::BadPayload
                    | Error::PayloadTrailingBytes
                    | Error::NonFinite
                    | Error::NonUnitOrientation
            )),
        }
    }

    #[test]
    fn mutated_golden_frames_never_panic(
        which in 0usize..golden::EXAMPLES.len(),
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        refit in any::<bool>(),
    ) {
        let mut frame = golden::EXAMPLES[which].frame.to_vec();
        for (at, value) in edits {
            let i = at.index(frame.len());
            frame[i] = value;
        }
        if refit && frame.len() >= HEADER_LEN + TRAILER_LEN {
            frame = refit_crc(frame);
        }
        let _ = decode(&frame);
    }
}
