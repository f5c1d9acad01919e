//! The wire contract between `mrldm serve` and vehicle-dynamics hosts, and a
//! Rust host client.
//!
//! - [`wire`]: the `#[repr(C)]` types that cross shared memory, their codes
//!   and layout checks (documented field by field in `ipc/README.md`);
//! - [`channels`]: the iceoryx2 configuration of a prefix, the service names
//!   and their settings, shared by both sides;
//! - [`client`]: [`HostClient`], publish a snapshot and get the response
//!   without ever waiting past a deadline;
//! - [`endpoint`]: [`ServiceEndpoint`], the service's side: the newest
//!   snapshot, its answer, and the wait for the next;
//! - [`signals`]: SIGINT and SIGTERM once iceoryx2 owns them;
//! - [`transport`]: [`Transport`], what a host needs of either client;
//!
//! The same contract over a network (zenoh) is the crate `mrldm-remote`.
//!
//! It is the only crate of mrldm that uses iceoryx2; it may depend on it,
//! serde and small crates, and is not for model code: nothing here knows
//! about MR-LDM or IDM.
//!
//! ```
//! // A host refuses a service that speaks another protocol.
//! assert!(mrldm_ipc::compatible(mrldm_ipc::PROTOCOL_VERSION));
//! assert!(!mrldm_ipc::compatible(mrldm_ipc::PROTOCOL_VERSION + 1));
//! ```

#![warn(missing_docs)]

pub mod channels;
pub mod client;
pub mod endpoint;
pub mod mapped;
pub mod signals;
pub mod transport;
pub mod wire;

pub use channels::WaitMode;
pub use client::{ClientOptions, HostClient, Response, StepError};
pub use endpoint::{EndpointOptions, LengthBeyondMapping, Received, ServiceEndpoint, Snapshot};
pub use transport::{Answer, Transport};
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
    /// A service already answers under the prefix: a second one would answer
    /// every snapshot too, with its own seed and capacity.
    #[error(
        "prefix {prefix:?} already has a service answering ({running} live): stop it or serve under another \
         prefix; a crashed one is removed on start, or by `mrldm clean --prefix {prefix}`; `mrldm serve --force` \
         starts a second one anyway"
    )]
    ServiceRunning {
        /// The prefix.
        prefix: String,
        /// How many live services answer under it.
        running: usize,
    },
    /// iceoryx2 (or the operating system under it) refused.
    #[error(transparent)]
    Transport(#[from] TransportError),
}

/// A transport failure: what mrldm was doing, and the error it got (kept
/// as it is, for `source()` and downcasting; shared, so the error stays
/// `Clone`). Two are equal when they failed at the same operation.
#[derive(Debug, Clone)]
pub struct TransportError {
    /// What failed, in mrldm's words ("creating the snapshot publisher").
    pub what: String,
    /// The error iceoryx2 or the system returned.
    pub source: std::sync::Arc<dyn std::error::Error + Send + Sync>,
}

impl core::fmt::Display for TransportError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.what, self.source)
    }
}

impl std::error::Error for TransportError {
    /// The error itself (not the `Arc` around it), so that it downcasts.
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&*self.source)
    }
}

impl TransportError {
    /// `source` while doing `what`.
    pub fn new(what: impl Into<String>, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self { what: what.into(), source: std::sync::Arc::new(source) }
    }

    /// A `map_err` adapter: `.map_err(TransportError::while_("loaning a sample"))`.
    /// `what` becomes a `String` only when there is an error: with a
    /// `&'static str`, the path that does not fail allocates nothing.
    pub fn while_<E: std::error::Error + Send + Sync + 'static>(what: impl Into<String>) -> impl FnOnce(E) -> Self {
        move |e| Self::new(what, e)
    }
}

impl PartialEq for TransportError {
    fn eq(&self, other: &Self) -> bool {
        self.what == other.what
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error;

    #[test]
    fn a_transport_error_keeps_its_source() {
        let io = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "no access to /dev/shm");
        let e: IpcError = TransportError::new("creating the node", io).into();
        assert_eq!(e.to_string(), "creating the node: no access to /dev/shm");
        let source = e.source().and_then(|s| s.downcast_ref::<std::io::Error>()).expect("the io error itself");
        assert_eq!(source.kind(), std::io::ErrorKind::PermissionDenied);
        let step = StepError::Transport(TransportError::new("sending a snapshot", std::fmt::Error));
        assert!(step.source().is_some_and(|s| s.is::<TransportError>()));
        assert_eq!(step.clone(), step);
    }
}
