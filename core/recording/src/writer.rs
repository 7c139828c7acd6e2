//! The one MCAP writer of both programs.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Seek, Write};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;

use crate::{AnyChannel, Channel, MESSAGE_ENCODING, SCHEMA_ENCODING};

/// Target size of an MCAP chunk. Chunks are uncompressed: the board has no cycles to
/// spare for zstd.
const CHUNK_BYTES: u64 = 256 * 1024;

/// Nanoseconds since the Unix epoch: the log time of every message.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos().min(u128::from(u64::MAX)) as u64)
}

/// An MCAP file of JSON channels, being written.
pub struct McapWriter<W: Write + Seek> {
    writer: mcap::Writer<W>,
    /// Each registered topic's channel id and the sequence of its last message.
    channels: BTreeMap<&'static str, (u16, u32)>,
    buffer: Vec<u8>,
    written: u64,
}

fn mcap_error(e: mcap::McapError) -> io::Error {
    match e {
        mcap::McapError::Io(e) => e,
        other => io::Error::other(other),
    }
}

impl McapWriter<BufWriter<File>> {
    /// Creates the file at `path` (and its folder); errors name the path.
    pub fn create(path: &Path, library: &str, channels: &[AnyChannel]) -> io::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| {
                io::Error::new(e.kind(), format!("cannot create {}: {e}", dir.display()))
            })?;
        }
        let file = File::create(path).map_err(|e| {
            io::Error::new(e.kind(), format!("cannot create {}: {e}", path.display()))
        })?;
        McapWriter::new(BufWriter::new(file), library, channels)
    }
}

impl<W: Write + Seek> McapWriter<W> {
    /// Starts a file on `out` with these channels; `library` names the program in
    /// the file's header.
    pub fn new(out: W, library: &str, channels: &[AnyChannel]) -> io::Result<Self> {
        let options = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(CHUNK_BYTES))
            .emit_message_indexes(false)
            .profile("")
            .library(library);
        let mut writer = mcap::Writer::with_options(out, options).map_err(mcap_error)?;
        let mut ids = BTreeMap::new();
        for c in channels {
            let schema = serde_json::to_vec(&c.schema()).map_err(io::Error::other)?;
            let schema = writer
                .add_schema(c.schema_name, SCHEMA_ENCODING, &schema)
                .map_err(mcap_error)?;
            let id = writer
                .add_channel(schema, c.topic, MESSAGE_ENCODING, &BTreeMap::new())
                .map_err(mcap_error)?;
            ids.insert(c.topic, (id, 0));
        }
        Ok(McapWriter {
            writer,
            channels: ids,
            buffer: Vec::with_capacity(2048),
            written: 0,
        })
    }

    /// Writes `message` as JSON on `channel` at log time `at_ns`.
    pub fn write<T: Serialize>(
        &mut self,
        channel: &Channel<T>,
        at_ns: u64,
        message: &T,
    ) -> io::Result<()> {
        let Some((id, sequence)) = self.channels.get_mut(channel.topic) else {
            return Err(io::Error::other(format!(
                "{} is not a channel of this file",
                channel.topic
            )));
        };
        *sequence = sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: *id,
            sequence: *sequence,
            log_time: at_ns,
            publish_time: at_ns,
        };
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, message).map_err(io::Error::other)?;
        self.writer
            .write_to_known_channel(&header, &self.buffer)
            .map_err(mcap_error)?;
        self.written += 1;
        Ok(())
    }

    /// Messages written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Closes the current chunk and flushes it to the file: a program killed after
    /// this keeps what was written (`mcap recover` rebuilds the index).
    pub fn flush(&mut self) -> io::Result<()> {
        self.writer.flush().map_err(mcap_error)
    }

    /// Writes the summary and footer; returns the messages written.
    pub fn finish(&mut self) -> io::Result<u64> {
        self.writer.finish().map_err(mcap_error)?;
        Ok(self.written)
    }
}
