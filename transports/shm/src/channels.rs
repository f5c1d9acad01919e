//! Where hosts and the service meet: the iceoryx2 configuration of a prefix,
//! the four service names, and their quality of service. Both sides open the
//! services through [`Channels::open`], so their settings always match.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::wrap::Shm;
use crate::IpcError;
use mrldm_wire::TransportError;
use mrldm_wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader};
pub use mrldm_wire::{WaitMode, MAX_PREFIX_LEN};

/// Snapshots, host -> service: a slice of [`AgentState`] with a [`SnapshotHeader`].
pub const SNAPSHOT_SERVICE: &str = "mrldm/snapshot";
/// Responses, service -> host: a slice of [`AgentCommand`] with a [`ResponseHeader`].
pub const RESPONSE_SERVICE: &str = "mrldm/response";
/// Event the host notifies after sending a snapshot.
pub const SNAPSHOT_EVENT: &str = "mrldm/snapshot/ready";
/// Event the service notifies after sending a response.
pub const RESPONSE_EVENT: &str = "mrldm/response/ready";

/// Publishers or subscribers per service: one live peer on each side, and
/// room for crashed ones whose ports are not cleaned up yet.
pub const MAX_PORTS: usize = 4;
/// Snapshots or responses queued per subscriber; the oldest is dropped on
/// overflow, so a stalled reader never blocks a writer.
pub const BUFFER_SIZE: usize = 4;
/// Nodes per service: the service, the hosts, and crashed ones.
pub const MAX_NODES: usize = 16;

/// The iceoryx2 configuration of a prefix: its shared-memory files are named
/// `<prefix>_...`, so services under different prefixes never meet.
pub fn config_for_prefix(prefix: &str) -> Result<Config, IpcError> {
    mrldm_wire::check_prefix(prefix).map_err(|_| IpcError::InvalidPrefix(prefix.to_string()))?;
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(format!("{prefix}_").as_bytes()).map_err(|_| IpcError::InvalidPrefix(prefix.to_string()))?;
    Ok(config)
}

/// Lets iceoryx2 log errors only (its warnings and infos are for
/// iceoryx2's own developers; mrldm reports what matters in its own words).
pub fn quiet_transport_logs() {
    set_log_level(LogLevel::Error);
}

/// A node under a prefix. Signal handling is left to the caller: hosts have
/// their own, and `mrldm serve` installs its own for SIGINT and SIGTERM.
pub fn node(prefix: &str, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let config = config_for_prefix(prefix)?;
    let name = NodeName::new(name).map_err(TransportError::while_(format!("node name {name}")))?;
    NodeBuilder::new()
        .config(&config)
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| TransportError::new("creating the node", e).into())
}

/// The four services of a prefix, opened (or created) with matching settings.
pub struct Channels {
    /// Snapshots, host -> service.
    pub snapshot: publish_subscribe::PortFactory<ipc::Service, [Shm<AgentState>], Shm<SnapshotHeader>>,
    /// Responses, service -> host.
    pub response: publish_subscribe::PortFactory<ipc::Service, [Shm<AgentCommand>], Shm<ResponseHeader>>,
    /// "A snapshot was sent."
    pub snapshot_event: event::PortFactory<ipc::Service>,
    /// "A response was sent."
    pub response_event: event::PortFactory<ipc::Service>,
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| TransportError::new(format!("service name {name}"), e).into())
}

impl Channels {
    /// Opens the four services, creating those that do not exist yet.
    pub fn open(node: &Node<ipc::Service>) -> Result<Self, IpcError> {
        // Both publish-subscribe services with the same settings.
        macro_rules! pubsub {
            ($name:expr, $payload:ty, $header:ty) => {
                node.service_builder(&service_name($name)?)
                    .publish_subscribe::<[$payload]>()
                    .user_header::<$header>()
                    .max_publishers(MAX_PORTS)
                    .max_subscribers(MAX_PORTS)
                    .subscriber_max_buffer_size(BUFFER_SIZE)
                    .history_size(0)
                    .max_nodes(MAX_NODES)
                    .open_or_create()
                    .map_err(TransportError::while_(format!("opening {}", $name)))?
            };
        }
        let snapshot = pubsub!(SNAPSHOT_SERVICE, Shm<AgentState>, Shm<SnapshotHeader>);
        let response = pubsub!(RESPONSE_SERVICE, Shm<AgentCommand>, Shm<ResponseHeader>);
        let event = |name: &str| {
            node.service_builder(&service_name(name)?)
                .event()
                .max_notifiers(MAX_PORTS)
                .max_listeners(MAX_PORTS)
                .max_nodes(MAX_NODES)
                .open_or_create()
                .map_err(|e| IpcError::from(TransportError::new(format!("opening {name}"), e)))
        };
        Ok(Self { snapshot, response, snapshot_event: event(SNAPSHOT_EVENT)?, response_event: event(RESPONSE_EVENT)? })
    }
}

/// A notifier for `factory`.
pub fn notifier(factory: &event::PortFactory<ipc::Service>) -> Result<Notifier<ipc::Service>, IpcError> {
    factory.notifier_builder().create().map_err(|e| TransportError::new("creating a notifier", e).into())
}

/// A listener for `factory`.
pub fn listener(factory: &event::PortFactory<ipc::Service>) -> Result<Listener<ipc::Service>, IpcError> {
    factory.listener_builder().create().map_err(|e| TransportError::new("creating a listener", e).into())
}

/// How one side waits for the other, in one place for both: a spin hint
/// (spin), polling for `hybrid_spin` after the last activity and then short
/// sleeps (hybrid), or a sleep on the other side's event (event).
pub(crate) struct Waiter {
    mode: WaitMode,
    listener: Option<Listener<ipc::Service>>,
    hybrid_spin: Duration,
    hybrid_sleep: Duration,
    active_since: Instant,
}

impl Waiter {
    /// A waiter in `mode`; in event mode it listens on `event`. Hybrid mode
    /// sleeps `hybrid_sleep` at a time once `hybrid_spin` has passed.
    pub(crate) fn new(
        mode: WaitMode,
        event: &event::PortFactory<ipc::Service>,
        hybrid_spin: Duration,
        hybrid_sleep: Duration,
    ) -> Result<Self, IpcError> {
        let listener = match mode {
            WaitMode::Event => Some(listener(event)?),
            _ => None,
        };
        Ok(Self { mode, listener, hybrid_spin, hybrid_sleep, active_since: Instant::now() })
    }

    /// Something arrived or was sent: hybrid mode polls again for a while.
    pub(crate) fn active(&mut self) {
        self.active_since = Instant::now();
    }

    /// Forgets notifications that arrived before now.
    pub(crate) fn drain(&self) {
        if let Some(l) = &self.listener {
            let _ = l.try_wait(|_| {});
        }
    }

    /// Waits once, at most `left`. A notification, a signal or the timeout
    /// all return `Ok`: the caller looks at its samples and its flags either
    /// way.
    pub(crate) fn pause(&self, left: Duration) -> Result<(), TransportError> {
        match (self.mode, &self.listener) {
            (WaitMode::Event, Some(l)) => match l.timed_wait(|_| {}, left) {
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
                Err(e) => Err(TransportError::new("waiting on an event", e)),
            },
            (WaitMode::Hybrid, _) if self.active_since.elapsed() >= self.hybrid_spin => {
                std::thread::sleep(left.min(self.hybrid_sleep));
                Ok(())
            }
            _ => {
                core::hint::spin_loop();
                Ok(())
            }
        }
    }
}

/// Removes the resources of dead nodes (crashed hosts or services) under the
/// node's prefix; returns how many were cleaned.
pub fn cleanup_dead_nodes(node: &Node<ipc::Service>) -> u64 {
    node.try_cleanup_dead_nodes().cleanups
}

/// How many dead nodes (of crashed processes) the prefix holds now. iceoryx2
/// removes them when a node is created or a service opened; count first to
/// report it.
pub fn count_dead_nodes(prefix: &str) -> Result<usize, IpcError> {
    let config = config_for_prefix(prefix)?;
    let mut dead = 0usize;
    Node::<ipc::Service>::list(&config, |state| {
        if matches!(state, NodeState::Dead(_)) {
            dead += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(TransportError::while_("listing nodes"))?;
    Ok(dead)
}

/// Removes the prefix's persistent management segment, iceoryx2's last file
/// of a prefix, if no node (alive or dead) uses the prefix any more. Call it
/// after every port and node of this process is dropped. Returns whether the
/// prefix is now free of iceoryx2 files.
pub fn release_prefix(prefix: &str) -> Result<bool, IpcError> {
    let config = config_for_prefix(prefix)?;
    let mut nodes = 0usize;
    let listed = Node::<ipc::Service>::list(&config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    });
    if listed.is_err() || nodes > 0 {
        return Ok(false);
    }
    // SAFETY: no node uses the prefix (listed above), so no process uses the
    // segment; a process that starts under the same prefix right now would
    // simply create it again. iceoryx2 0.10 offers this removal only in its
    // `testing` module (public, compiled in every build); no other call
    // removes the segment.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
        .map_err(TransportError::while_("removing the management segment"))?;
    Ok(true)
}
