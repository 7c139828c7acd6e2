//! Reading MCAP recordings back as JSON, and checking every message against its
//! channel's JSON Schema with a real validator (`jsonschema`, draft 2020-12).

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
        let file = untether_recording::Recording::open(path).unwrap_or_else(|e| panic!("{e}"));
        let mut schemas = BTreeMap::new();
        for (topic, (name, schema)) in file.schemas().unwrap_or_else(|e| panic!("{e}")) {
            assert_eq!(schema["title"], name.as_str(), "{topic}");
            schemas.insert(topic, schema);
        }
        let messages = file
            .messages()
            .unwrap_or_else(|e| panic!("{e}"))
            .map(|m| {
                let m = m.unwrap_or_else(|e| panic!("{e}"));
                Recorded {
                    topic: m.topic().to_string(),
                    schema_name: m.schema_name().to_string(),
                    log_time: m.log_time(),
                    value: m.value().unwrap_or_else(|e| panic!("{e}")),
                }
            })
            .collect();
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
        let mut validators = BTreeMap::new();
        for (topic, schema) in &self.schemas {
            let validator = jsonschema::validator_for(schema)
                .map_err(|e| format!("{topic}: the schema does not compile: {e}"))?;
            validators.insert(topic.as_str(), validator);
        }
        for m in &self.messages {
            let validator = validators
                .get(m.topic.as_str())
                .ok_or_else(|| format!("{}: no schema", m.topic))?;
            if let Some(e) = validator.iter_errors(&m.value).next() {
                return Err(format!("{}: {e} at {}", m.topic, e.instance_path()));
            }
        }
        Ok(())
    }
}

/// Checks `value` against `schema`; returns what is wrong.
pub fn check(schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    let validator =
        jsonschema::validator_for(schema).map_err(|e| format!("{at}: bad schema: {e}"))?;
    match validator.iter_errors(value).next() {
        Some(e) => Err(format!("{at}: {e} at {}", e.instance_path())),
        None => Ok(()),
    }
}

/// Foxglove's own JSON Schemas, by name (`foxglove.PoseInFrame`, ...), as
/// `scripts/setup.sh` fetched them (`@foxglove/schemas`) into the cache folder:
/// `$UNTETHER_CACHE`, else `$XDG_CACHE_HOME/untether`, else `~/.cache/untether`.
pub fn foxglove_schemas() -> BTreeMap<String, Value> {
    let cache = std::env::var_os("UNTETHER_CACHE")
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var_os("XDG_CACHE_HOME").map(|d| Path::new(&d).join("untether")))
        .or_else(|| std::env::var_os("HOME").map(|d| Path::new(&d).join(".cache/untether")))
        .expect("a cache folder (HOME is not set)");
    let path = cache.join("foxglove-schemas.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}: Foxglove's schemas are fetched by scripts/setup.sh (make ci runs it)",
            path.display()
        )
    });
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Checks every `foxglove.*` message of `recording` against Foxglove's own schema of
/// its name; returns the first problem, and how many were checked.
pub fn check_foxglove(recording: &Recording) -> Result<usize, String> {
    let official = foxglove_schemas();
    let mut validators = BTreeMap::new();
    let mut checked = 0;
    for m in recording
        .messages
        .iter()
        .filter(|m| m.schema_name.starts_with("foxglove."))
    {
        if !validators.contains_key(&m.schema_name) {
            let schema = official
                .get(&m.schema_name)
                .ok_or_else(|| format!("{}: Foxglove has no schema {}", m.topic, m.schema_name))?;
            let validator = jsonschema::validator_for(schema).map_err(|e| {
                format!("{}: Foxglove's schema does not compile: {e}", m.schema_name)
            })?;
            validators.insert(m.schema_name.clone(), validator);
        }
        if let Some(e) = validators[&m.schema_name].iter_errors(&m.value).next() {
            return Err(format!(
                "{}: {e} at {} (Foxglove's schema)",
                m.topic,
                e.instance_path()
            ));
        }
        checked += 1;
    }
    Ok(checked)
}
