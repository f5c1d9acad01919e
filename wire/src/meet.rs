//! Where a service and its hosts meet: the prefix, and how each side waits
//! for the other. Both transports use the same names.

use core::fmt;
use core::str::FromStr;

/// Longest accepted prefix, in bytes.
pub const MAX_PREFIX_LEN: usize = 64;

/// A prefix that is not 1 to 64 characters of `A-Z a-z 0-9 _ -`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid prefix {0:?}: use 1 to 64 characters of A-Z a-z 0-9 _ -")]
pub struct InvalidPrefix(pub String);

/// Checks `prefix`: 1 to [`MAX_PREFIX_LEN`] characters of `A-Z a-z 0-9 _ -`.
pub fn check_prefix(prefix: &str) -> Result<(), InvalidPrefix> {
    let valid = !prefix.is_empty()
        && prefix.len() <= MAX_PREFIX_LEN
        && prefix.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if valid {
        Ok(())
    } else {
        Err(InvalidPrefix(prefix.to_string()))
    }
}

/// Not `spin`, `hybrid` or `event`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid wait mode {0:?}: use spin, hybrid or event")]
pub struct InvalidWaitMode(pub String);

/// How a side waits for the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum WaitMode {
    /// Busy polling: lowest latency, one core at 100 %.
    #[default]
    Spin,
    /// Busy polling for a while, then short sleeps.
    Hybrid,
    /// Sleep on an event until the other side notifies.
    Event,
}

impl WaitMode {
    /// The name used in configuration files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            WaitMode::Spin => "spin",
            WaitMode::Hybrid => "hybrid",
            WaitMode::Event => "event",
        }
    }
}

impl fmt::Display for WaitMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for WaitMode {
    type Err = InvalidWaitMode;
    fn from_str(s: &str) -> Result<Self, InvalidWaitMode> {
        match s {
            "spin" => Ok(WaitMode::Spin),
            "hybrid" => Ok(WaitMode::Hybrid),
            "event" => Ok(WaitMode::Event),
            other => Err(InvalidWaitMode(other.to_string())),
        }
    }
}
