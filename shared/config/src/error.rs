//! Configuration errors: each names the file, the dotted key and what was expected.

use std::fmt;

/// One problem with one key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issue {
    /// Dotted path of the key, `processes.control.priority`.
    pub key: String,
    /// What is wrong and what is expected.
    pub message: String,
}

impl Issue {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

/// Why a configuration could not be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {message}")]
    Io { path: String, message: String },
    #[error("{origin}{}: {}{message}", location(*line, *column), key_prefix(key))]
    Parse {
        origin: String,
        key: String,
        line: Option<usize>,
        column: Option<usize>,
        message: String,
    },
    #[error("{origin}: {} invalid value(s):\n{}", issues.len(), list(issues))]
    Invalid { origin: String, issues: Vec<Issue> },
}

fn location(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(":{l}:{c}"),
        (Some(l), None) => format!(":{l}"),
        _ => String::new(),
    }
}

fn key_prefix(key: &str) -> String {
    if key.is_empty() || key == "." {
        String::new()
    } else {
        format!("key `{key}`: ")
    }
}

fn list(issues: &[Issue]) -> String {
    issues
        .iter()
        .map(|i| format!("  {i}"))
        .collect::<Vec<_>>()
        .join("\n")
}

impl ConfigError {
    pub(crate) fn parse(origin: &str, key: &str, e: &toml::de::Error, text: &str) -> Self {
        let (line, column) = match e.span() {
            Some(span) => {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
                (Some(line), Some(column))
            }
            None => (None, None),
        };
        // toml's message repeats the source line with carets; keep its first line only.
        let message = e.message().lines().next().unwrap_or("").trim().to_string();
        ConfigError::Parse {
            origin: origin.into(),
            key: key.into(),
            line,
            column,
            message,
        }
    }

    /// The keys this error names (empty for I/O errors).
    pub fn keys(&self) -> Vec<String> {
        match self {
            ConfigError::Io { .. } => Vec::new(),
            ConfigError::Parse { key, .. } => vec![key.clone()],
            ConfigError::Invalid { issues, .. } => issues.iter().map(|i| i.key.clone()).collect(),
        }
    }
}
