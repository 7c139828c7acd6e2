//! Reading MCAP recordings back, and checking every message against its schema.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

/// One recorded message.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// Its topic.
    pub topic: String,
    /// Its schema's name.
    pub schema_name: String,
    /// Its log time, ns.
    pub log_time: u64,
    /// The message.
    pub value: Value,
}

/// A recording's messages in file order, and each channel's JSON Schema by topic.
pub struct Recording {
    /// The messages.
    pub messages: Vec<Recorded>,
    /// The schema of each channel, by topic (also channels without messages).
    pub schemas: BTreeMap<String, Value>,
}

impl Recording {
    /// Reads a finished MCAP file of JSON channels; panics on anything malformed.
    pub fn read(path: &Path) -> Recording {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let summary = mcap::Summary::read(&bytes)
            .expect("a readable summary")
            .expect("the file was finished: it has a summary");
        let mut schemas = BTreeMap::new();
        for channel in summary.channels.values() {
            assert_eq!(channel.message_encoding, "json", "{}", channel.topic);
            let schema = channel.schema.as_ref().expect("every channel has a schema");
            assert_eq!(schema.encoding, "jsonschema", "{}", channel.topic);
            let value: Value = serde_json::from_slice(&schema.data).expect("the schema is JSON");
            assert_eq!(value["title"], schema.name.as_str(), "{}", channel.topic);
            schemas.insert(channel.topic.clone(), value);
        }
        let mut messages = Vec::new();
        for message in mcap::MessageStream::new(&bytes).expect("a readable file") {
            let message = message.expect("every message reads");
            let value = serde_json::from_slice(&message.data).unwrap_or_else(|e| {
                panic!("{}: not JSON: {e}", message.channel.topic);
            });
            messages.push(Recorded {
                topic: message.channel.topic.clone(),
                schema_name: message
                    .channel
                    .schema
                    .as_ref()
                    .map_or(String::new(), |s| s.name.clone()),
                log_time: message.log_time,
                value,
            });
        }
        Recording { messages, schemas }
    }

    /// Messages on `topic`.
    pub fn on<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a Value> + 'a {
        self.messages
            .iter()
            .filter(move |m| m.topic == topic)
            .map(|m| &m.value)
    }

    /// Messages per topic.
    pub fn counts(&self) -> BTreeMap<&str, usize> {
        let mut counts = BTreeMap::new();
        for m in &self.messages {
            *counts.entry(m.topic.as_str()).or_insert(0) += 1;
        }
        counts
    }

    /// Checks every message against its channel's schema; returns the first problem.
    pub fn check_schemas(&self) -> Result<(), String> {
        for m in &self.messages {
            let schema = &self.schemas[&m.topic];
            check(schema, &m.value, &m.topic)?;
        }
        Ok(())
    }
}

/// Checks `value` against the subset of JSON Schema the recordings use: `type` (one
/// or a list), `properties`, `required`, `items`, `minItems`, `maxItems`, `minimum`,
/// `maximum`, `enum`, `oneOf`. A property the schema does not name is refused, so a
/// field added to a message without its schema fails. Returns what is wrong.
pub fn check(schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    if let Some(options) = schema.get("oneOf").and_then(Value::as_array) {
        let passing = options
            .iter()
            .filter(|s| check(s, value, at).is_ok())
            .count();
        if passing != 1 {
            return Err(format!("{at}: {passing} of oneOf match {value}"));
        }
    }
    if let Some(allowed) = schema.get("enum").and_then(Value::as_array)
        && !allowed.contains(value)
    {
        return Err(format!("{at}: {value} not in {allowed:?}"));
    }
    if let Some(t) = schema.get("type") {
        let types: Vec<&str> = match t {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
            _ => return Err(format!("{at}: bad type in the schema")),
        };
        let fits = |t: &str| match t {
            "object" => value.is_object(),
            "array" => value.is_array(),
            "string" => value.is_string(),
            "integer" => value.is_u64() || value.is_i64(),
            "number" => value.is_number(),
            "boolean" => value.is_boolean(),
            "null" => value.is_null(),
            _ => false,
        };
        if !types.iter().any(|t| fits(t)) {
            return Err(format!("{at}: {value} is not {types:?}"));
        }
    }
    if let Some(v) = value.as_f64() {
        if let Some(min) = schema.get("minimum").and_then(Value::as_f64)
            && v < min
        {
            return Err(format!("{at}: {v} below {min}"));
        }
        if let Some(max) = schema.get("maximum").and_then(Value::as_f64)
            && v > max
        {
            return Err(format!("{at}: {v} above {max}"));
        }
    }
    if let Some(object) = value.as_object() {
        let properties = schema.get("properties").and_then(Value::as_object);
        for key in schema
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let key = key.as_str().unwrap_or_default();
            if !object.contains_key(key) {
                return Err(format!("{at}: {key} missing"));
            }
        }
        if let Some(properties) = properties {
            for (key, v) in object {
                match properties.get(key) {
                    Some(s) => check(s, v, &format!("{at}.{key}"))?,
                    None => return Err(format!("{at}: {key} is not in the schema")),
                }
            }
        }
    }
    if let Some(items) = value.as_array() {
        let n = items.len() as u64;
        let below = schema
            .get("minItems")
            .and_then(Value::as_u64)
            .is_some_and(|m| n < m);
        let above = schema
            .get("maxItems")
            .and_then(Value::as_u64)
            .is_some_and(|m| n > m);
        if below || above {
            return Err(format!("{at}: {n} items"));
        }
        if let Some(s) = schema.get("items") {
            for (i, v) in items.iter().enumerate() {
                check(s, v, &format!("{at}[{i}]"))?;
            }
        }
    }
    Ok(())
}
