//! What a host needs of its connection to the service, whatever carries it:
//! shared memory ([`crate::HostClient`]) or the network
//! (`RemoteClient`, in `mrldm-remote`). Hosts written against [`Transport`]
//! run over either.

use std::time::{Duration, Instant};

use crate::client::{HostClient, Response, StepError};
use crate::wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader};

/// A response, however it arrived.
pub trait Answer {
    /// The response header.
    fn header(&self) -> &ResponseHeader;
    /// One command per controlled agent, in snapshot order.
    fn agents(&self) -> &[AgentCommand];
}

impl Answer for Response {
    fn header(&self) -> &ResponseHeader {
        Response::header(self)
    }
    fn agents(&self) -> &[AgentCommand] {
        Response::agents(self)
    }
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

impl Transport for HostClient {
    type Answer<'a> = Response;

    fn session(&self) -> u64 {
        HostClient::session(self)
    }
    fn wait_for_service(&mut self, timeout: Duration) -> Result<(), StepError> {
        HostClient::wait_for_service(self, timeout)
    }
    fn check_service(&mut self) -> bool {
        HostClient::check_service(self)
    }
    fn step(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
        deadline: Instant,
    ) -> Result<Response, StepError> {
        HostClient::step(self, header, agents, deadline)
    }
}
