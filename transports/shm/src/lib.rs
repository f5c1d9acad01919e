//! mrldm over iceoryx2 shared memory: the transport between `mrldm serve`
//! and a host on the same machine.
//!
//! - [`channels`]: the iceoryx2 configuration of a prefix, the service names
//!   and their settings, shared by both sides;
//! - [`client`]: [`HostClient`], publish a snapshot and get the response
//!   without ever waiting past a deadline;
//! - [`endpoint`]: [`ServiceEndpoint`], the service's side: the newest
//!   snapshot, its answer, and the wait for the next;
//! - [`mapped`]: what the process has mapped, to check a sample's length
//!   against before reading it;
//! - [`signals`]: SIGINT and SIGTERM once iceoryx2 owns them.
//!
//! It is the only crate of mrldm that uses iceoryx2. It carries the types of
//! `mrldm-wire` and knows nothing of the model or the service's logic.

#![warn(missing_docs)]

pub mod channels;
pub mod client;
pub mod endpoint;
pub mod mapped;
pub mod signals;
mod wrap;

pub use channels::WaitMode;
pub use client::{new_session, ClientOptions, HostClient, Response};
pub use endpoint::{EndpointOptions, LengthBeyondMapping, Received, ServiceEndpoint, Snapshot};
pub use mrldm_wire::{StepError, TransportError};

/// An empty latency histogram in nanoseconds, 1 ns to 60 s at three
/// significant digits: the service's compute times, the hosts' round trips
/// and the benchmarks all count in it.
pub fn latency_histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("1 ns to 60 s at 3 digits are valid bounds")
}

/// The iceoryx2 version every process on a prefix must run.
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// Why connecting or configuring failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IpcError {
    /// A prefix must be 1 to 64 characters of `A-Z a-z 0-9 _ -`.
    #[error("invalid prefix {0:?}: use 1 to 64 characters of A-Z a-z 0-9 _ -")]
    InvalidPrefix(String),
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
    }
}
