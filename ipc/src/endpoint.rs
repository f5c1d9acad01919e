//! The service's side of the wire: take the newest snapshot a host sent,
//! answer it, and wait for the next one as configured. With
//! [`crate::HostClient`] on the other side, it is all of iceoryx2 that
//! mrldm uses; the service's loop sees only wire types.

use std::time::Duration;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use crate::channels::{self, Channels, WaitMode, Waiter};
use crate::wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader};
use crate::{IpcError, TransportError};

/// How the endpoint is set up.
#[derive(Debug, Clone, Copy)]
pub struct EndpointOptions {
    /// Most commands per response (the service answers at most this many
    /// agents).
    pub capacity: usize,
    /// How [`ServiceEndpoint::wait`] waits for a snapshot.
    pub wait: WaitMode,
    /// In hybrid mode, how long it polls after the last snapshot before
    /// sleeping.
    pub hybrid_spin: Duration,
}

/// A snapshot as received: header and agents, in shared memory until
/// dropped.
pub struct Snapshot {
    sample: Sample<ipc::Service, [AgentState], SnapshotHeader>,
}

impl Snapshot {
    /// The header.
    pub fn header(&self) -> &SnapshotHeader {
        self.sample.user_header()
    }

    /// The agents.
    pub fn agents(&self) -> &[AgentState] {
        self.sample.payload()
    }
}

/// What [`ServiceEndpoint::receive_latest`] found.
pub struct Received {
    /// The newest waiting snapshot, if any.
    pub snapshot: Option<Snapshot>,
    /// Older snapshots passed over (their hosts have given up on them).
    pub skipped: u64,
    /// A transport error that ended the receiving early.
    pub error: Option<TransportError>,
}

/// The service's ports under one prefix. Dropping it drops the ports, the
/// services and the node in that order; [`channels::release_prefix`] then
/// frees the prefix.
pub struct ServiceEndpoint {
    // Field order is drop order: ports before services before the node.
    snapshots: Subscriber<ipc::Service, [AgentState], SnapshotHeader>,
    responses: Publisher<ipc::Service, [AgentCommand], ResponseHeader>,
    notifier: Notifier<ipc::Service>,
    waiter: Waiter,
    _channels: Channels,
    node: Node<ipc::Service>,
}

/// In hybrid mode, the longest sleep once polling has stopped.
const HYBRID_SLEEP: Duration = Duration::from_micros(50);

impl ServiceEndpoint {
    /// Opens the service's ports under `prefix`. Creating the node removes
    /// what crashed processes left under the prefix; the second value says
    /// how many dead nodes that was.
    pub fn open(prefix: &str, options: EndpointOptions) -> Result<(Self, u64), IpcError> {
        let dead = channels::count_dead_nodes(prefix)?;
        let node = channels::node(prefix, "mrldm-serve")?;
        let cleaned = channels::cleanup_dead_nodes(&node) + dead as u64;
        let channels = Channels::open(&node)?;
        let snapshots = channels
            .snapshot
            .subscriber_builder()
            .create()
            .map_err(TransportError::while_("creating the snapshot subscriber"))?;
        let responses = channels
            .response
            .publisher_builder()
            .initial_max_slice_len(options.capacity.max(1))
            .create()
            .map_err(TransportError::while_("creating the response publisher"))?;
        let notifier = channels::notifier(&channels.response_event)?;
        let waiter = Waiter::new(options.wait, &channels.snapshot_event, options.hybrid_spin, HYBRID_SLEEP)?;
        Ok((Self { snapshots, responses, notifier, waiter, _channels: channels, node }, cleaned))
    }

    /// The newest snapshot waiting, passing over older ones.
    pub fn receive_latest(&mut self) -> Received {
        let mut received = Received { snapshot: None, skipped: 0, error: None };
        loop {
            match self.snapshots.receive() {
                Ok(Some(sample)) => {
                    if received.snapshot.replace(Snapshot { sample }).is_some() {
                        received.skipped += 1;
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    received.error = Some(TransportError::new("receiving a snapshot", e));
                    break;
                }
            }
        }
        if received.snapshot.is_some() {
            self.waiter.active();
        }
        received
    }

    /// Sends a response (`header` and `commands`) and notifies the host.
    pub fn respond(&mut self, header: &ResponseHeader, commands: &[AgentCommand]) -> Result<(), TransportError> {
        let mut out =
            self.responses.loan_slice_uninit(commands.len()).map_err(TransportError::while_("loaning a response"))?;
        *out.user_header_mut() = *header;
        out.write_from_slice(commands).send().map_err(TransportError::while_("sending a response"))?;
        let _ = self.notifier.notify();
        Ok(())
    }

    /// Waits once for the next snapshot, at most `max`: a spin hint, a
    /// hybrid sleep or a wait on the snapshot event, as configured.
    pub fn wait(&self, max: Duration) -> Result<(), TransportError> {
        self.waiter.pause(max)
    }

    /// Removes what crashed peers left under the prefix; returns how many
    /// dead nodes that was.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        channels::cleanup_dead_nodes(&self.node)
    }
}
