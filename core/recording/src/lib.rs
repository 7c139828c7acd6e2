//! The recordings of untether and its HIL, defined once.
//!
//! Both `untether` and `untether-hil` record their runs as MCAP files of JSON
//! messages (docs/recording.md). This crate is what they share, and they share
//! nothing else: the shell and the HIL never import each other.
//! - [`Channel`]: a recorded stream, typed by its message; the message's JSON Schema
//!   is derived from that type ([`schemars`]), so a schema cannot drift from what is
//!   written;
//! - [`channels`]: every channel of both programs, and the lists each one records;
//! - [`foxglove`]: Foxglove's well-known messages (poses, transforms, logs) that its
//!   panels draw; [`messages`]: untether's own recorded messages;
//! - [`McapWriter`] and [`Recording`]: the one writer and the one reader;
//! - [`truth_log`]: the HIL's CSV ground truth, read back;
//! - [`file_stamp`] and [`default_path`]: how a run's file is named.
//!
//! It is std code for the onboard computer and the desktop; what a microcontroller
//! needs (the wire messages themselves) stays in `untether-core`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod channels;
mod files;
pub mod foxglove;
pub mod messages;
mod reader;
pub mod truth_log;
mod writer;

use std::marker::PhantomData;

use schemars::JsonSchema;
use serde_json::Value;

pub use files::{default_path, file_stamp};
pub use reader::{ReadError, Recorded, Recording};
pub use writer::{McapWriter, now_ns};

/// MCAP message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// MCAP schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// One recorded stream: its topic, its schema's name, and the type of its messages.
pub struct Channel<T> {
    /// The MCAP topic.
    pub topic: &'static str,
    /// The schema's name (Foxglove recognises its own `foxglove.*` names).
    pub schema_name: &'static str,
    message: PhantomData<fn() -> T>,
}

impl<T> Clone for Channel<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Channel<T> {}

impl<T> std::fmt::Debug for Channel<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Channel({} as {})", self.topic, self.schema_name)
    }
}

impl<T: JsonSchema> Channel<T> {
    /// A channel on `topic` whose schema is named `schema_name`.
    pub const fn new(topic: &'static str, schema_name: &'static str) -> Self {
        Channel {
            topic,
            schema_name,
            message: PhantomData,
        }
    }

    /// The channel without its message type, for a file's list of channels.
    pub const fn any(&self) -> AnyChannel {
        AnyChannel {
            topic: self.topic,
            schema_name: self.schema_name,
            schema: schema_of::<T>,
        }
    }

    /// The JSON Schema of its messages.
    pub fn schema(&self) -> Value {
        self.any().schema()
    }
}

/// A channel whose message type has been left behind: what a file registers.
#[derive(Clone, Copy)]
pub struct AnyChannel {
    /// The MCAP topic.
    pub topic: &'static str,
    /// The schema's name.
    pub schema_name: &'static str,
    schema: fn(&'static str) -> Value,
}

impl std::fmt::Debug for AnyChannel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "AnyChannel({} as {})", self.topic, self.schema_name)
    }
}

impl AnyChannel {
    /// The JSON Schema of its messages.
    pub fn schema(&self) -> Value {
        (self.schema)(self.schema_name)
    }
}

/// The JSON Schema (draft 2020-12) of `T`, titled `title`: every subschema inline
/// (Foxglove and simple readers follow no `$ref`), and every object closed to
/// properties the type does not have.
fn schema_of<T: JsonSchema>(title: &'static str) -> Value {
    let settings = schemars::generate::SchemaSettings::draft2020_12().with(|s| {
        s.inline_subschemas = true;
    });
    let mut schema = settings
        .into_generator()
        .into_root_schema_for::<T>()
        .to_value();
    close_objects(&mut schema);
    if let Some(object) = schema.as_object_mut() {
        object.insert("title".into(), Value::from(title));
    }
    schema
}

/// Adds `"additionalProperties": false` to every object schema with properties.
fn close_objects(schema: &mut Value) {
    match schema {
        Value::Object(object) => {
            if object.contains_key("properties") && !object.contains_key("additionalProperties") {
                object.insert("additionalProperties".into(), Value::Bool(false));
            }
            object.values_mut().for_each(close_objects);
        }
        Value::Array(items) => items.iter_mut().for_each(close_objects),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_derived_schema_is_titled_inline_and_closed() {
        let schema = channels::MOCAP_TRANSFORM.schema();
        assert_eq!(schema["title"], "foxglove.FrameTransform");
        let text = schema.to_string();
        assert!(!text.contains("$ref"), "{text}");
        assert_eq!(schema["additionalProperties"], false);
        assert_eq!(
            schema["properties"]["translation"]["additionalProperties"],
            false
        );
        assert_eq!(schema["required"].as_array().map(Vec::len), Some(5));
    }
}
