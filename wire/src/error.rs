//! Why a step returned without an answer, and a transport's failure.

/// Why a step returned without a response.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// No response by the deadline. The host should apply its own fallback
    /// and carry on; a late response is discarded by the next step.
    #[error("no response by the deadline")]
    Timeout,
    /// No service is connected under this prefix (it exited, crashed and was
    /// cleaned up, or has not started).
    #[error("no mrldm service is connected")]
    ServiceGone,
    /// The transport failed.
    #[error("transport: {0}")]
    Transport(#[source] TransportError),
}

/// A transport failure: what mrldm was doing, and the error it got (kept
/// as it is, for `source()` and downcasting; shared, so the error stays
/// `Clone`). Two are equal when they failed at the same operation.
#[derive(Debug, Clone)]
pub struct TransportError {
    /// What failed, in mrldm's words ("creating the snapshot publisher").
    pub what: String,
    /// The error the transport or the system returned.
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
        let e = TransportError::new("creating the node", io);
        assert_eq!(e.to_string(), "creating the node: no access to /dev/shm");
        let source = e.source().and_then(|s| s.downcast_ref::<std::io::Error>()).expect("the io error itself");
        assert_eq!(source.kind(), std::io::ErrorKind::PermissionDenied);
        let step = StepError::Transport(e);
        assert!(step.source().is_some_and(|s| s.is::<TransportError>()));
        assert_eq!(step.clone(), step);
    }
}
