//! What a host needs of its connection to the service, whatever carries it:
//! shared memory (`HostClient`, in `mrldm-shm`), the network
//! (`RemoteClient`, in `mrldm-zenoh`) or the host's own process
//! (`InProcess`, in `mrldm-engine`). Hosts written against [`Transport`]
//! run over either.

use std::time::{Duration, Instant};

use crate::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader, StepError};

/// A response, however it arrived.
pub trait Answer {
    /// The response header.
    fn header(&self) -> &ResponseHeader;
    /// One command per controlled agent, in snapshot order.
    fn agents(&self) -> &[AgentCommand];
}

impl<T: Answer> Answer for &T {
    fn header(&self) -> &ResponseHeader {
        (**self).header()
    }
    fn agents(&self) -> &[AgentCommand] {
        (**self).agents()
    }
}

/// A host's connection to `mrldm serve`.
pub trait Transport {
    /// A response; it may borrow the transport until the next step.
    type Answer<'a>: Answer
    where
        Self: 'a;

    /// This run's session id, sent in every snapshot.
    fn session(&self) -> u64;

    /// Waits until the service (or the gateway to it) is reachable.
    fn wait_for_service(&mut self, timeout: Duration) -> Result<(), StepError>;

    /// Whether the service is reachable now; may clean up after dead peers,
    /// so call it off the host's deadline.
    fn check_service(&mut self) -> bool;

    /// Sends a snapshot and waits for its response until `deadline`, never
    /// longer.
    fn step(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
        deadline: Instant,
    ) -> Result<Self::Answer<'_>, StepError>;
}
