//! The info an env step reports beside its observation, as named values: built in the core
//! (the env layer's `info` module defines the task's keys), converted generically by the binding
//! for the single env (a dict), the vector env (one array per key) and the datasets.

/// One info value.
#[derive(Clone, Debug, PartialEq)]
pub enum InfoValue {
    /// A number.
    Float(f64),
    /// A flag.
    Bool(bool),
    /// A short vector (a position, a per-track pair).
    Floats(Vec<f64>),
    /// A name.
    Text(String),
}

/// Named info values in a fixed order: the same keys, in the same order, for every step of
/// a scene.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Info {
    entries: Vec<(&'static str, InfoValue)>,
}

impl Info {
    /// An empty info with room for `n` keys.
    pub fn with_capacity(n: usize) -> Self {
        Self { entries: Vec::with_capacity(n) }
    }

    /// Adds a number.
    pub fn float(&mut self, key: &'static str, v: f64) {
        self.entries.push((key, InfoValue::Float(v)));
    }

    /// Adds a flag.
    pub fn flag(&mut self, key: &'static str, v: bool) {
        self.entries.push((key, InfoValue::Bool(v)));
    }

    /// Adds a short vector.
    pub fn floats(&mut self, key: &'static str, v: &[f64]) {
        self.entries.push((key, InfoValue::Floats(v.to_vec())));
    }

    /// Adds a name.
    pub fn text(&mut self, key: &'static str, v: &str) {
        self.entries.push((key, InfoValue::Text(v.to_owned())));
    }

    /// The entries, in order.
    pub fn entries(&self) -> &[(&'static str, InfoValue)] {
        &self.entries
    }

    /// The value of `key`, if present.
    pub fn get(&self, key: &str) -> Option<&InfoValue> {
        self.entries.iter().find(|(k, _)| *k == key).map(|(_, v)| v)
    }
}
