//! The Rust host client: publish a snapshot, get the response, never wait
//! past the deadline.

use std::time::{Duration, Instant};

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use crate::channels::{self, Channels, WaitMode, Waiter};
use crate::wrap::{unwrap, wrap, Shm};
use crate::IpcError;
use mrldm_wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader, PROTOCOL_VERSION};
use mrldm_wire::{StepError, TransportError};

/// How a [`HostClient`] connects.
#[derive(Debug, Clone, Copy)]
pub struct ClientOptions {
    /// Most agents per snapshot this host sends (the publisher's slice
    /// length; a larger snapshot reallocates once).
    pub max_agents: usize,
    /// How the client waits for a response.
    pub wait: WaitMode,
    /// In [`WaitMode::Hybrid`], how long to poll before sleeping.
    pub hybrid_spin: Duration,
    /// Whether to install [`crate::signals`]' handling of SIGINT and
    /// SIGTERM. A host whose runtime owns those signals (Python's
    /// `KeyboardInterrupt`, a simulator's own handlers) leaves it off.
    pub install_signal_handlers: bool,
}

impl Default for ClientOptions {
    fn default() -> Self {
        Self {
            max_agents: 1024,
            wait: WaitMode::Spin,
            hybrid_spin: Duration::from_micros(200),
            install_signal_handlers: true,
        }
    }
}

/// A response, read in place from shared memory (no copy).
pub struct Response {
    sample: Sample<ipc::Service, [Shm<AgentCommand>], Shm<ResponseHeader>>,
}

impl Response {
    /// The response header.
    pub fn header(&self) -> &ResponseHeader {
        &self.sample.user_header().0
    }

    /// One command per controlled agent, in snapshot order.
    pub fn agents(&self) -> &[AgentCommand] {
        let n = (self.header().agent_count as usize).min(self.sample.payload().len());
        &unwrap(self.sample.payload())[..n]
    }
}

/// Releases the prefix's last iceoryx2 file when the host is the last user
/// of the prefix. It is the last field of [`HostClient`], so it is dropped
/// after every port and the node.
struct PrefixRelease(String);

impl Drop for PrefixRelease {
    fn drop(&mut self) {
        let _ = channels::release_prefix(&self.0);
    }
}

/// A vehicle-dynamics host's connection to `mrldm serve` under one prefix.
///
/// Dropping it closes the connection; when no other process uses the prefix
/// any more (the service stopped first), it also removes the prefix's last
/// shared-memory file, so a host that outlives the service leaves nothing
/// behind.
pub struct HostClient {
    publisher: Publisher<ipc::Service, [Shm<AgentState>], Shm<SnapshotHeader>>,
    subscriber: Subscriber<ipc::Service, [Shm<AgentCommand>], Shm<ResponseHeader>>,
    notifier: Notifier<ipc::Service>,
    waiter: Waiter,
    channels: Channels,
    node: Node<ipc::Service>,
    session: u64,
    /// Must stay the last field (dropped last).
    _release: PrefixRelease,
}

impl HostClient {
    /// Connects to the services of `prefix` (creating them if the service has
    /// not started yet). Does not wait for the service: see
    /// [`HostClient::wait_for_service`]. Unless told otherwise
    /// ([`ClientOptions::install_signal_handlers`]), installs the signal
    /// handling of [`crate::signals`]: poll
    /// [`crate::signals::termination_requested`].
    pub fn connect(prefix: &str, options: ClientOptions) -> Result<Self, IpcError> {
        if options.install_signal_handlers {
            crate::signals::install();
        }
        let node = channels::node(prefix, "mrldm-host")?;
        let channels = Channels::open(&node)?;
        let publisher = channels
            .snapshot
            .publisher_builder()
            .initial_max_slice_len(options.max_agents.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    IpcError::TooManyPeers { prefix: prefix.to_string(), what: "hosts", max: channels::MAX_PORTS }
                }
                e => TransportError::new("creating the snapshot publisher", e).into(),
            })?;
        let subscriber = channels
            .response
            .subscriber_builder()
            .create()
            .map_err(TransportError::while_("creating the response subscriber"))?;
        let notifier = channels::notifier(&channels.snapshot_event)?;
        let waiter = Waiter::new(options.wait, &channels.response_event, options.hybrid_spin, HYBRID_SLEEP)?;
        Ok(Self {
            publisher,
            subscriber,
            notifier,
            waiter,
            channels,
            node,
            session: new_session(),
            _release: PrefixRelease(prefix.to_string()),
        })
    }

    /// This run's session id, sent in every snapshot.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// True while a service subscribes to this prefix's snapshots.
    pub fn service_connected(&self) -> bool {
        self.channels.snapshot.dynamic_config().number_of_subscribers() > 0
    }

    /// Cleans up the resources of crashed peers under this prefix and tells
    /// whether a service is connected. A service killed with `kill -9` stays
    /// registered until someone cleans up after it: call this after steps
    /// time out, off the host's deadline (it lists nodes on disk and can take
    /// a millisecond or more). Afterwards a dead service makes
    /// [`HostClient::step`] return [`StepError::ServiceGone`] at once.
    pub fn check_service(&mut self) -> bool {
        channels::cleanup_dead_nodes(&self.node);
        self.service_connected()
    }

    /// Waits until a service is connected, cleaning up dead nodes meanwhile.
    pub fn wait_for_service(&mut self, timeout: Duration) -> Result<(), StepError> {
        let end = Instant::now() + timeout;
        loop {
            channels::cleanup_dead_nodes(&self.node);
            if self.service_connected() {
                return Ok(());
            }
            if Instant::now() >= end {
                return Err(StepError::ServiceGone);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Publishes one snapshot and waits for its response until `deadline`.
    ///
    /// Fills in `protocol_version` and `session`; the caller sets the rest of
    /// the header, `sequence` included. Returns at the deadline at the latest
    /// (plus the cost of one poll), returns [`StepError::ServiceGone`] at once
    /// when no service is connected, and discards stale responses (an earlier
    /// sequence or another session). Nothing in it blocks: no lock, no file
    /// system, no allocation after the first step of a given size.
    pub fn step(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
        deadline: Instant,
    ) -> Result<Response, StepError> {
        self.send_and_wait(header, agents, deadline, self.session)
    }

    /// [`HostClient::step`] on behalf of another host (a gateway's): the
    /// snapshot keeps the `session` of `header`, and the response is the
    /// one to that session and sequence.
    pub fn forward(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
        deadline: Instant,
    ) -> Result<Response, StepError> {
        self.send_and_wait(header, agents, deadline, header.session)
    }

    fn send_and_wait(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
        deadline: Instant,
        session: u64,
    ) -> Result<Response, StepError> {
        // Drop what earlier, timed-out steps left behind.
        while let Ok(Some(_)) = self.subscriber.receive() {}
        self.waiter.drain();
        if !self.service_connected() {
            return Err(StepError::ServiceGone);
        }

        let mut sample = self
            .publisher
            .loan_slice_uninit(agents.len())
            .map_err(|e| StepError::Transport(TransportError::new("loaning a snapshot", e)))?;
        let h = &mut sample.user_header_mut().0;
        *h = *header;
        h.protocol_version = PROTOCOL_VERSION;
        h.session = session;
        let sequence = header.sequence;
        sample
            .write_from_slice(wrap(agents))
            .send()
            .map_err(|e| StepError::Transport(TransportError::new("sending a snapshot", e)))?;
        let _ = self.notifier.notify();

        self.await_response(session, sequence, deadline)
    }

    fn await_response(&mut self, session: u64, sequence: u64, deadline: Instant) -> Result<Response, StepError> {
        self.waiter.active();
        loop {
            loop {
                match self.subscriber.receive() {
                    Ok(Some(sample)) => {
                        let h = &sample.user_header().0;
                        if h.session == session && h.sequence == sequence {
                            return Ok(Response { sample });
                        }
                    }
                    Ok(None) => break,
                    Err(e) => return Err(StepError::Transport(TransportError::new("receiving a response", e))),
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(StepError::Timeout);
            }
            self.waiter.pause(deadline - now).map_err(StepError::Transport)?;
        }
    }
}

/// In hybrid mode, the longest sleep once polling has stopped: short, so a
/// response is seen soon after it arrives.
const HYBRID_SLEEP: Duration = Duration::from_micros(50);

/// A session id that differs between runs and processes: 64 bits from the
/// operating system's random source (the time and process id as a fallback,
/// should that ever fail, so that a host never refuses to start over it).
/// Every client (of shared memory or of another transport) starts its
/// session with one.
pub fn new_session() -> u64 {
    getrandom::u64().unwrap_or_else(|_| {
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        nanos ^ (u64::from(std::process::id()) << 32)
    })
}

impl mrldm_wire::Answer for Response {
    fn header(&self) -> &ResponseHeader {
        Response::header(self)
    }
    fn agents(&self) -> &[AgentCommand] {
        Response::agents(self)
    }
}

impl mrldm_wire::Transport for HostClient {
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
