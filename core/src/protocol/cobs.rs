//! COBS framing for byte streams (serial links), and an accumulator that rebuilds
//! frames from chunks of any size.
//!
//! Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999) rewrites a frame so it
//! contains no zero byte; a zero then marks the end of each frame on the stream. A
//! frame of `n` bytes takes at most `n + n/254 + 1` bytes, plus the delimiter. A
//! receiver that starts mid-stream, or loses bytes, resynchronises at the next zero.
//!
//! On a stream every datagram-layer frame (see [`super`]) is sent as
//! `cobs(frame) ++ [0x00]`.

use super::Error;

/// The longest COBS encoding of `len` bytes, without the delimiter.
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Encodes `src` into `dst` without a delimiter; returns the encoded length.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Result<usize, Error> {
    let mut code_at = 0; // where the current block's code byte goes
    let mut out = 1;
    let mut code: u8 = 1;
    for &byte in src {
        if byte == 0 {
            *dst.get_mut(code_at).ok_or(Error::BufferTooSmall)? = code;
            code_at = out;
            out += 1;
            code = 1;
        } else {
            *dst.get_mut(out).ok_or(Error::BufferTooSmall)? = byte;
            out += 1;
            code += 1;
            if code == 0xFF {
                *dst.get_mut(code_at).ok_or(Error::BufferTooSmall)? = code;
                code_at = out;
                out += 1;
                code = 1;
            }
        }
    }
    *dst.get_mut(code_at).ok_or(Error::BufferTooSmall)? = code;
    Ok(out)
}

/// Decodes a COBS block (without its delimiter) in place; returns the decoded length.
/// The decoded bytes are `buf[..len]`.
pub fn decode_in_place(buf: &mut [u8]) -> Result<usize, Error> {
    let mut read = 0;
    let mut write = 0;
    while read < buf.len() {
        let code = buf[read];
        if code == 0 {
            return Err(Error::BadCobs);
        }
        let block_end = read + usize::from(code);
        if block_end > buf.len() {
            return Err(Error::BadCobs);
        }
        read += 1;
        while read < block_end {
            let byte = buf[read];
            if byte == 0 {
                return Err(Error::BadCobs);
            }
            buf[write] = byte;
            write += 1;
            read += 1;
        }
        // A block shorter than 254 data bytes stood for a zero, unless it ends the frame.
        if code != 0xFF && read < buf.len() {
            buf[write] = 0;
            write += 1;
        }
    }
    Ok(write)
}

/// Decodes a COBS block from `src` into `dst`; returns the decoded length.
pub fn decode(src: &[u8], dst: &mut [u8]) -> Result<usize, Error> {
    let out = dst.get_mut(..src.len()).ok_or(Error::BufferTooSmall)?;
    out.copy_from_slice(src);
    decode_in_place(out)
}

/// What one call of [`CobsAccumulator::feed`] found.
#[derive(Debug, PartialEq, Eq)]
pub enum Feed<'input, 'frame> {
    /// All input was taken; no frame is complete yet.
    Consumed,
    /// A frame is complete: its decoded bytes, and the input not yet fed.
    Frame {
        /// The decoded frame (the datagram-layer frame, ready for [`super::decode`]).
        frame: &'frame [u8],
        /// Input after the frame's delimiter: feed it next.
        rest: &'input [u8],
    },
    /// A frame was dropped: it overflowed the buffer or was not valid COBS.
    Dropped {
        /// [`Error::Oversized`] or [`Error::BadCobs`].
        error: Error,
        /// Input after the dropped frame's delimiter: feed it next.
        rest: &'input [u8],
    },
}

/// Rebuilds zero-delimited COBS frames from a byte stream read in chunks of any size.
///
/// `N` bounds the encoded size of one frame; a longer one is dropped whole and
/// reported once, and the accumulator resynchronises at the next delimiter.
#[derive(Debug)]
pub struct CobsAccumulator<const N: usize> {
    buffer: [u8; N],
    len: usize,
    overflowed: bool,
}

impl<const N: usize> Default for CobsAccumulator<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> CobsAccumulator<N> {
    /// An empty accumulator.
    pub const fn new() -> Self {
        CobsAccumulator {
            buffer: [0; N],
            len: 0,
            overflowed: false,
        }
    }

    /// Takes bytes from `input` up to and including the next delimiter. Call again
    /// with `rest` until it returns [`Feed::Consumed`].
    pub fn feed<'input>(&mut self, input: &'input [u8]) -> Feed<'input, '_> {
        let Some(end) = input.iter().position(|&b| b == 0) else {
            self.push(input);
            return Feed::Consumed;
        };
        self.push(&input[..end]);
        let rest = &input[end + 1..];
        let (len, overflowed) = (self.len, self.overflowed);
        self.len = 0;
        self.overflowed = false;
        if overflowed {
            return Feed::Dropped {
                error: Error::Oversized,
                rest,
            };
        }
        if len == 0 {
            // Two delimiters in a row: senders may send one to flush a receiver.
            return self.feed(rest);
        }
        match decode_in_place(&mut self.buffer[..len]) {
            Ok(decoded) => Feed::Frame {
                frame: &self.buffer[..decoded],
                rest,
            },
            Err(error) => Feed::Dropped { error, rest },
        }
    }

    fn push(&mut self, bytes: &[u8]) {
        if self.overflowed {
            return;
        }
        match self.buffer.get_mut(self.len..self.len + bytes.len()) {
            Some(slot) => {
                slot.copy_from_slice(bytes);
                self.len += bytes.len();
            }
            None => self.overflowed = true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn round_trip(data: &[u8]) -> Vec<u8> {
        let mut encoded = vec![0xa5; max_encoded_len(data.len())];
        let n = encode(data, &mut encoded).unwrap();
        assert!(!encoded[..n].contains(&0));
        let mut decoded = vec![0xa5; n];
        let m = decode(&encoded[..n], &mut decoded).unwrap();
        decoded.truncate(m);
        decoded
    }

    #[test]
    fn known_encodings() {
        // The examples of the COBS paper and its common test suites.
        let cases: &[(&[u8], &[u8])] = &[
            (&[], &[0x01]),
            (&[0x00], &[0x01, 0x01]),
            (&[0x00, 0x00], &[0x01, 0x01, 0x01]),
            (&[0x11, 0x22, 0x00, 0x33], &[0x03, 0x11, 0x22, 0x02, 0x33]),
            (&[0x11, 0x22, 0x33, 0x44], &[0x05, 0x11, 0x22, 0x33, 0x44]),
            (&[0x11, 0x00, 0x00, 0x00], &[0x02, 0x11, 0x01, 0x01, 0x01]),
        ];
        for (plain, coded) in cases {
            let mut out = [0xa5; 16];
            let n = encode(plain, &mut out).unwrap();
            assert_eq!(&out[..n], *coded, "{plain:02x?}");
            assert_eq!(round_trip(plain), *plain);
        }
        let long: Vec<u8> = (1..=254).collect();
        let mut out = vec![0; 300];
        let n = encode(&long, &mut out).unwrap();
        assert_eq!(n, 256);
        assert_eq!((out[0], out[255]), (0xFF, 0x01));
        assert_eq!(round_trip(&long), long);
    }

    #[test]
    fn bad_cobs_is_an_error() {
        assert_eq!(decode_in_place(&mut [0x05, 0x11]), Err(Error::BadCobs));
        assert_eq!(
            decode_in_place(&mut [0x03, 0x11, 0x00]),
            Err(Error::BadCobs)
        );
        assert_eq!(encode(&[1, 2, 3], &mut [0; 3]), Err(Error::BufferTooSmall));
    }

    #[test]
    fn accumulator_drops_an_oversized_frame_and_resynchronises() {
        let mut acc = CobsAccumulator::<8>::new();
        let stream = [&[0x0A; 12][..], &[0x00, 0x02, 0x07, 0x00]].concat();
        let Feed::Dropped { error, rest } = acc.feed(&stream) else {
            panic!()
        };
        assert_eq!(error, Error::Oversized);
        let Feed::Frame { frame, rest } = acc.feed(rest) else {
            panic!()
        };
        assert_eq!(frame, &[0x07]);
        assert_eq!(acc.feed(rest), Feed::Consumed);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2_000))]

        #[test]
        fn round_trips_any_bytes(data in proptest::collection::vec(any::<u8>(), 0..700)) {
            prop_assert_eq!(round_trip(&data), data);
        }

        #[test]
        fn decoding_any_bytes_never_panics(mut data in proptest::collection::vec(any::<u8>(), 0..300)) {
            if let Ok(n) = decode_in_place(&mut data) {
                prop_assert!(n <= data.len());
            }
        }

        #[test]
        fn accumulator_rebuilds_frames_from_random_chunks(
            frames in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 1..200), 1..8),
            chunk_sizes in proptest::collection::vec(1usize..40, 1..64),
        ) {
            let mut stream = Vec::new();
            for frame in &frames {
                let mut coded = vec![0; max_encoded_len(frame.len())];
                let n = encode(frame, &mut coded).unwrap();
                stream.extend_from_slice(&coded[..n]);
                stream.push(0);
            }
            let mut acc = CobsAccumulator::<256>::new();
            let mut rebuilt: Vec<Vec<u8>> = Vec::new();
            let mut offset = 0;
            let mut sizes = chunk_sizes.iter().cycle();
            while offset < stream.len() {
                let size = (*sizes.next().unwrap()).min(stream.len() - offset);
                let mut window = &stream[offset..offset + size];
                offset += size;
                loop {
                    match acc.feed(window) {
                        Feed::Consumed => break,
                        Feed::Frame { frame, rest } => { rebuilt.push(frame.to_vec()); window = rest; }
                        Feed::Dropped { error, .. } => prop_assert!(false, "dropped: {:?}", error),
                    }
                }
            }
            prop_assert_eq!(rebuilt, frames);
        }
    }
}
