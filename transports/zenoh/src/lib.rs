//! mrldm over zenoh, for hosts on another machine. This crate has one job:
//! carry the wire contract of `mrldm-wire` over a network. It depends on
//! the wire, the shared-memory transport (the gateway is a host of the
//! service on its own machine) and zenoh (pinned: the Python kit's
//! `eclipse-zenoh` is the same version), and knows nothing of the model or
//! the service's logic. It is a crate of its own so that zenoh is built only
//! by those who use it.
//!
//! The key
//! expressions of a prefix, the payloads (the same bytes as in shared
//! memory), the zenoh configuration both sides start from, and
//! [`RemoteClient`], a host client with [`mrldm_shm::HostClient`]'s contract
//! (never waits past its deadline; a stale or duplicated response is
//! dropped by session and sequence).
//!
//! The gateway on the service's machine is [`gateway`] (the `mrldm-gateway`
//! program).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The zenoh crate this module is built on (the pinned version), for
/// gateways and tools of one's own.
pub use zenoh;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Config, Session, Wait};

use mrldm_wire::{
    AgentCommand, AgentState, Answer, ResponseHeader, SnapshotHeader, StepError, Transport, TransportError,
    PROTOCOL_VERSION,
};

pub mod gateway;

/// The endpoint a gateway listens on, and a remote host connects to, by
/// default: loopback only, so nothing is reachable from another machine
/// until it is configured to be.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// The zenoh link lease both sides use by default, ms: a peer that died or
/// lost its link is noticed within about this long.
pub const LEASE_MS: u64 = 1000;

/// The key expressions of `prefix`: snapshots (host -> gateway), responses
/// (gateway -> host), and the gateway's liveliness token.
pub fn keys(prefix: &str) -> (String, String, String) {
    (format!("mrldm/{prefix}/snapshot"), format!("mrldm/{prefix}/response"), format!("mrldm/{prefix}/gateway"))
}

/// The zenoh configuration mrldm starts from: peer mode, no multicast
/// scouting, the short lease above, zenoh's shared memory off; `listen` or `connect` endpoints as
/// given. A configuration file (`--zenoh-config`) replaces all of it.
pub fn config(listen: &[String], connect: &[String]) -> Result<Config, TransportError> {
    let mut c = Config::default();
    let set = |c: &mut Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| TransportError::new(format!("zenoh configuration {key}"), ZenohError(e.to_string())))
    };
    set(&mut c, "mode", "\"peer\"".into())?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "transport/link/tx/lease", LEASE_MS.to_string())?;
    set(&mut c, "transport/link/tx/keep_alive", "4".into())?;
    // zenoh's own shared-memory transport: off, the host is remote (and a
    // Python peer with it on leaves a file in /dev/shm behind).
    set(&mut c, "transport/shared_memory/enabled", "false".into())?;
    let list = |v: &[String]| format!("[{}]", v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(","));
    set(&mut c, "listen/endpoints", list(listen))?;
    set(&mut c, "connect/endpoints", list(connect))?;
    // Keep trying a configured peer that is not there (yet, or any more), in
    // the background: opening never waits for it, and a lost link is
    // retried every 250 ms to 1 s.
    set(&mut c, "connect/timeout_ms", "-1".into())?;
    set(&mut c, "connect/exit_on_failure", "false".into())?;
    set(&mut c, "connect/retry", "{period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2}".into())?;
    Ok(c)
}

/// A zenoh configuration from a JSON5 file.
pub fn config_file(path: &std::path::Path) -> Result<Config, TransportError> {
    Config::from_file(path)
        .map_err(|e| TransportError::new(format!("zenoh configuration {}", path.display()), ZenohError(e.to_string())))
}

/// A zenoh error, as text (zenoh's own error type is not `Sync`).
#[derive(Debug, Clone)]
pub struct ZenohError(pub String);

impl std::fmt::Display for ZenohError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ZenohError {}

pub(crate) fn zenoh_error(what: &str) -> impl FnOnce(zenoh::Error) -> TransportError + '_ {
    move |e| TransportError::new(what, ZenohError(e.to_string()))
}

pub use mrldm_wire::bytes::{decode, encode, Plain};

/// A response that arrived over the network (a copy).
#[derive(Debug, Clone, Default)]
pub struct RemoteResponse {
    header: ResponseHeader,
    agents: Vec<AgentCommand>,
}

impl Answer for RemoteResponse {
    fn header(&self) -> &ResponseHeader {
        &self.header
    }
    fn agents(&self) -> &[AgentCommand] {
        let n = (self.header.agent_count as usize).min(self.agents.len());
        &self.agents[..n]
    }
}

/// A host's connection to a gateway over zenoh.
pub struct RemoteClient {
    publisher: Publisher<'static>,
    responses: Subscriber<FifoChannelHandler<Sample>>,
    _liveliness: Subscriber<()>,
    gateway_alive: Arc<AtomicBool>,
    session: u64,
    buffer: Vec<u8>,
    response: RemoteResponse,
    zenoh: Session,
}

impl RemoteClient {
    /// Opens a zenoh session with `config` (see [`config`]) and declares the
    /// keys of `prefix`. Does not wait for the gateway: see
    /// [`Transport::wait_for_service`].
    pub fn connect(prefix: &str, config: Config) -> Result<Self, mrldm_shm::IpcError> {
        mrldm_shm::channels::config_for_prefix(prefix)?;
        let (snapshot_key, response_key, gateway_key) = keys(prefix);
        let zenoh = zenoh::open(config).wait().map_err(zenoh_error("opening the zenoh session"))?;
        let publisher = zenoh
            .declare_publisher(snapshot_key)
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .express(true)
            .wait()
            .map_err(zenoh_error("declaring the snapshot publisher"))?;
        let responses = zenoh
            .declare_subscriber(response_key)
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(zenoh_error("declaring the response subscriber"))?;
        let gateway_alive = Arc::new(AtomicBool::new(false));
        let alive = Arc::clone(&gateway_alive);
        let liveliness = zenoh
            .liveliness()
            .declare_subscriber(gateway_key)
            .history(true)
            .callback(move |s: Sample| alive.store(s.kind() == SampleKind::Put, Ordering::Relaxed))
            .wait()
            .map_err(zenoh_error("watching the gateway's liveliness"))?;
        Ok(Self {
            publisher,
            responses,
            _liveliness: liveliness,
            gateway_alive,
            session: mrldm_shm::client::new_session(),
            buffer: Vec::new(),
            response: RemoteResponse::default(),
            zenoh,
        })
    }

    /// Whether a gateway for the prefix is reachable (its liveliness token
    /// is seen; a gateway that died or lost its link disappears after the
    /// zenoh lease, about [`LEASE_MS`]).
    pub fn gateway_connected(&self) -> bool {
        self.gateway_alive.load(Ordering::Relaxed)
    }

    /// The zenoh session (for its id, or to close it early).
    pub fn zenoh(&self) -> &Session {
        &self.zenoh
    }
}

impl Transport for RemoteClient {
    type Answer<'a> = &'a RemoteResponse;

    fn session(&self) -> u64 {
        self.session
    }

    fn wait_for_service(&mut self, timeout: Duration) -> Result<(), StepError> {
        let end = Instant::now() + timeout;
        while !self.gateway_connected() {
            if Instant::now() >= end {
                return Err(StepError::ServiceGone);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }

    fn check_service(&mut self) -> bool {
        self.gateway_connected()
    }

    /// Publishes the snapshot and waits for the response to this session
    /// and sequence until `deadline`; [`StepError::ServiceGone`] at once when
    /// no gateway is reachable.
    fn step(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
        deadline: Instant,
    ) -> Result<&RemoteResponse, StepError> {
        // Drop what earlier, timed-out steps left behind.
        while let Ok(Some(_)) = self.responses.try_recv() {}
        if !self.gateway_connected() {
            return Err(StepError::ServiceGone);
        }
        let mut h = *header;
        h.protocol_version = PROTOCOL_VERSION;
        h.session = self.session;
        self.buffer.clear();
        encode(&mut self.buffer, std::slice::from_ref(&h));
        encode(&mut self.buffer, agents);
        self.publisher
            .put(self.buffer.as_slice())
            .wait()
            .map_err(|e| StepError::Transport(zenoh_error("publishing a snapshot")(e)))?;
        loop {
            match self.responses.recv_deadline(deadline) {
                Ok(Some(sample)) => {
                    let bytes = sample.payload().to_bytes();
                    if let Some(rh) = decode::<ResponseHeader, AgentCommand>(&bytes, &mut self.response.agents) {
                        if rh.session == self.session && rh.sequence == header.sequence {
                            self.response.header = rh;
                            return Ok(&self.response);
                        }
                    }
                }
                Ok(None) => return Err(StepError::Timeout),
                Err(e) => return Err(StepError::Transport(zenoh_error("receiving a response")(e))),
            }
        }
    }
}
