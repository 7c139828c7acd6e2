//! Reading a recording back: each message with its topic and log time, decoded as
//! its channel's type.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::Channel;

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a readable MCAP file.
    #[error("{path}: not a readable MCAP recording: {why}")]
    Mcap {
        /// The file.
        path: String,
        /// What the reader said.
        why: String,
    },
    /// A message did not decode as its channel's type.
    #[error("{path}: a {topic} message does not decode: {why}")]
    Decode {
        /// The file.
        path: String,
        /// Its channel.
        topic: String,
        /// What serde said.
        why: String,
    },
}

/// A recording read into memory.
pub struct Recording {
    path: PathBuf,
    bytes: Vec<u8>,
}

/// One recorded message.
pub struct Recorded<'a> {
    message: mcap::Message<'a>,
    path: &'a Path,
}

impl Recording {
    /// Reads the file at `path`.
    pub fn open(path: &Path) -> Result<Recording, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Ok(Recording {
            path: path.to_path_buf(),
            bytes,
        })
    }

    /// The file it was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn mcap_error(&self, e: mcap::McapError) -> ReadError {
        ReadError::Mcap {
            path: self.path.display().to_string(),
            why: e.to_string(),
        }
    }

    /// Every message, in file order.
    pub fn messages(
        &self,
    ) -> Result<impl Iterator<Item = Result<Recorded<'_>, ReadError>>, ReadError> {
        let stream = mcap::MessageStream::new(&self.bytes).map_err(|e| self.mcap_error(e))?;
        Ok(stream.map(move |m| {
            m.map(|message| Recorded {
                message,
                path: &self.path,
            })
            .map_err(|e| self.mcap_error(e))
        }))
    }

    /// Each channel's schema name and JSON Schema, by topic, from the file's summary
    /// (channels without messages included); an error if the file was not finished.
    pub fn schemas(&self) -> Result<BTreeMap<String, (String, Value)>, ReadError> {
        let summary = mcap::Summary::read(&self.bytes)
            .map_err(|e| self.mcap_error(e))?
            .ok_or_else(|| ReadError::Mcap {
                path: self.path.display().to_string(),
                why: "no summary: the file was not finished".into(),
            })?;
        let mut schemas = BTreeMap::new();
        for channel in summary.channels.values() {
            let Some(schema) = &channel.schema else {
                continue;
            };
            let value = serde_json::from_slice(&schema.data).map_err(|e| ReadError::Decode {
                path: self.path.display().to_string(),
                topic: format!("{} schema", channel.topic),
                why: e.to_string(),
            })?;
            schemas.insert(channel.topic.clone(), (schema.name.clone(), value));
        }
        Ok(schemas)
    }
}

impl Recorded<'_> {
    /// Its topic.
    pub fn topic(&self) -> &str {
        &self.message.channel.topic
    }

    /// Its channel's schema name.
    pub fn schema_name(&self) -> &str {
        self.message
            .channel
            .schema
            .as_ref()
            .map_or("", |s| s.name.as_str())
    }

    /// Its log time: the wall clock when it was handed to the recorder, ns since
    /// the Unix epoch.
    pub fn log_time(&self) -> u64 {
        self.message.log_time
    }

    /// The message as `channel`'s type; `None` if it is on another topic.
    pub fn decode<T: DeserializeOwned>(
        &self,
        channel: &Channel<T>,
    ) -> Option<Result<T, ReadError>> {
        (self.topic() == channel.topic)
            .then(|| serde_json::from_slice(&self.message.data).map_err(|e| self.decode_error(e)))
    }

    /// The message as JSON, whatever its channel.
    pub fn value(&self) -> Result<Value, ReadError> {
        serde_json::from_slice(&self.message.data).map_err(|e| self.decode_error(e))
    }

    fn decode_error(&self, e: serde_json::Error) -> ReadError {
        ReadError::Decode {
            path: self.path.display().to_string(),
            topic: self.topic().to_string(),
            why: e.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::McapWriter;
    use crate::channels::{HIL, MOCAP, MOCAP_TRANSFORM, STATE};
    use crate::foxglove::FrameTransform;
    use untether_core::protocol::{Message, golden};

    #[test]
    fn what_is_written_reads_back_as_its_type() {
        let path = std::env::temp_dir().join(format!("untether-rec-{}.mcap", std::process::id()));
        let Message::State(state) = golden::EXAMPLES[2].message else {
            unreachable!()
        };
        let Message::Mocap(frame) = golden::EXAMPLES[3].message else {
            unreachable!()
        };
        let mut file = McapWriter::create(&path, "test", &HIL).unwrap();
        file.write(&STATE, 5, &state).unwrap();
        file.write(&MOCAP, 6, &frame).unwrap();
        file.write(&MOCAP_TRANSFORM, 6, &FrameTransform::from_mocap(&frame))
            .unwrap();
        assert_eq!(file.finish().unwrap(), 3);

        let recording = Recording::open(&path).unwrap();
        let messages: Vec<_> = recording.messages().unwrap().map(Result::unwrap).collect();
        assert_eq!(messages.len(), 3);
        assert_eq!(messages[0].decode(&STATE).unwrap().unwrap(), state);
        assert_eq!(messages[0].log_time(), 5);
        assert!(messages[0].decode(&MOCAP).is_none());
        assert_eq!(messages[1].decode(&MOCAP).unwrap().unwrap(), frame);
        assert_eq!(messages[2].schema_name(), "foxglove.FrameTransform");
        let schemas = recording.schemas().unwrap();
        assert_eq!(schemas.len(), HIL.len(), "channels without messages too");
        assert_eq!(schemas["/robot/state"].0, "untether.State");
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn a_file_that_is_not_mcap_is_named_in_the_error() {
        let path = std::env::temp_dir().join(format!("untether-bad-{}.mcap", std::process::id()));
        std::fs::write(&path, b"not an mcap file").unwrap();
        let recording = Recording::open(&path).unwrap();
        let error = match recording.messages() {
            Err(e) => e,
            Ok(mut messages) => messages.find_map(Result::err).expect("an error"),
        }
        .to_string();
        assert!(error.contains("untether-bad-"), "{error}");
        let _ = std::fs::remove_file(path);
        let missing = Recording::open(Path::new("/nonexistent/run.mcap"));
        assert!(matches!(missing, Err(ReadError::Io { .. })));
    }
}
