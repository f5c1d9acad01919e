//! The wire contract between `mrldm serve` and vehicle-dynamics hosts, and a
//! Rust host client.
//!
//! - [`wire`]: the `#[repr(C)]` types that cross shared memory, their codes
//!   and layout checks (documented field by field in `ipc/README.md`);
//! - [`channels`]: the iceoryx2 configuration of a prefix, the service names
//!   and their settings, shared by both sides;
//! - [`client`]: [`HostClient`], publish a snapshot and get the response
//!   without ever waiting past a deadline;
//! - [`signals`]: SIGINT and SIGTERM once iceoryx2 owns them.
//!
//! It is not for model code: nothing here knows about MR-LDM or IDM.
//!
//! ```
//! // A host refuses a service that speaks another protocol.
//! assert!(mrldm_ipc::compatible(mrldm_ipc::PROTOCOL_VERSION));
//! assert!(!mrldm_ipc::compatible(mrldm_ipc::PROTOCOL_VERSION + 1));
//! ```

#![warn(missing_docs)]

pub mod channels;
pub mod client;
pub mod signals;
pub mod wire;

pub use channels::WaitMode;
pub use client::{ClientOptions, HostClient, Response, StepError};
pub use wire::*;

/// The iceoryx2 version every process on a prefix must run.
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// True when a peer announcing `version` speaks this crate's protocol.
pub fn compatible(version: u32) -> bool {
    version == PROTOCOL_VERSION
}

/// Why connecting or configuring failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IpcError {
    /// A prefix must be 1 to 64 characters of `A-Z a-z 0-9 _ -`.
    #[error("invalid prefix {0:?}: use 1 to 64 characters of A-Z a-z 0-9 _ -")]
    InvalidPrefix(String),
    /// Not `spin`, `hybrid` or `event`.
    #[error("invalid wait mode {0:?}: use spin, hybrid or event")]
    InvalidWaitMode(String),
    /// The prefix already has as many hosts (or services) as its services
    /// admit: live ones, or crashed ones not cleaned up yet.
    #[error(
        "prefix {prefix:?} already has {max} {what} connected (live, or crashed and not cleaned up yet): run one \
         host per prefix, and clean up after crashed ones with `mrldm clean --prefix {prefix}`"
    )]
    TooManyPeers {
        /// The prefix.
        prefix: String,
        /// "hosts" or "services".
        what: &'static str,
        /// How many a service admits.
        max: usize,
    },
    /// iceoryx2 refused.
    #[error("iceoryx2: {0}")]
    Transport(String),
}
