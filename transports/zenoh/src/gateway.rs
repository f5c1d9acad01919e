//! The gateway: on the service's machine, carries a prefix's snapshots
//! from zenoh into the local iceoryx2 services and the responses back, the
//! bytes unchanged ([`crate`] has the keys and payloads). To the
//! service it is one more host, stepping on behalf of the remote host's
//! session ([`HostClient::forward`]).
//!
//! Any zenoh peer that can publish on the prefix's snapshot key reaches the
//! gateway, so a payload is checked in zenoh's receiving thread before it
//! is kept: its size (a header and whole agents, at most
//! [`GatewayOptions::max_agents`]), its protocol version and its session.
//! The check takes no lock and wakes nothing: a refused payload costs a
//! length comparison, a 48-byte read and an atomic count.
//! The gateway keeps the newest snapshot of each of a few sessions
//! ([`SESSIONS`]) and forwards them in turn, so that neither garbage nor
//! another session's snapshots displace a host's. zenoh itself drops a
//! payload larger than the largest snapshot before assembling it
//! (`transport/link/rx/max_message_size`).

use std::io::Read;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use zenoh::bytes::ZBytes;
use zenoh::pubsub::Publisher;
use zenoh::sample::Sample;
use zenoh::{Config, Wait};

use crate::{decode, encode, keys, zenoh_error};
use mrldm_shm::{ClientOptions, HostClient, IpcError};
use mrldm_wire::{
    AgentState, ResponseHeader, SnapshotHeader, SnapshotStatus, StepError, TransportError, PROTOCOL_VERSION,
};

/// Sessions whose newest snapshot the gateway keeps at once; a snapshot of
/// one more session displaces the session heard from longest ago.
pub const SESSIONS: usize = 8;

/// The most agents a snapshot may carry when [`GatewayOptions::max_agents`]
/// is not set: the service's default capacity.
pub const DEFAULT_MAX_AGENTS: usize = 1024;

/// How a gateway runs.
#[derive(Debug, Clone)]
pub struct GatewayOptions {
    /// The prefix of the local service.
    pub prefix: String,
    /// The zenoh configuration ([`crate::config`] or a file).
    pub zenoh: Config,
    /// How long the gateway waits for the service's answer to one snapshot;
    /// the remote host's own deadline is what bounds its step.
    pub deadline: Duration,
    /// The most agents a snapshot may carry (the service's `--capacity`);
    /// larger payloads are refused, counted in [`GatewayStats::oversized`].
    pub max_agents: usize,
}

/// What a gateway did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GatewayStats {
    /// Snapshots received over zenoh.
    pub received: u64,
    /// Older snapshots dropped for a newer one that had arrived.
    pub superseded: u64,
    /// Payloads that were not a snapshot (dropped).
    pub malformed: u64,
    /// Payloads larger than a snapshot of `max_agents` agents (dropped).
    /// zenoh drops those larger than that before they reach the gateway;
    /// these are the ones it let through.
    pub oversized: u64,
    /// Snapshots of another protocol version (dropped).
    pub wrong_protocol: u64,
    /// Snapshots dropped unforwarded because snapshots of more than
    /// [`SESSIONS`] other sessions arrived after them.
    pub evicted: u64,
    /// Responses sent back.
    pub answered: u64,
    /// Snapshots the service did not answer in time, or with no service.
    pub unanswered: u64,
}

/// Payloads refused in zenoh's thread, counted without the inbox's lock.
#[derive(Default)]
struct Refused {
    received: AtomicU64,
    malformed: AtomicU64,
    oversized: AtomicU64,
    wrong_protocol: AtomicU64,
}

impl Refused {
    fn count(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// The header of a payload that may be a snapshot, or None (counted).
    /// Runs in zenoh's receiving thread without taking any lock, so that a
    /// flood of garbage costs one check each and never wakes the loop.
    fn check(&self, payload: &ZBytes, max_bytes: usize) -> Option<SnapshotHeader> {
        Self::count(&self.received);
        let len = payload.len();
        let (h, a) = (size_of::<SnapshotHeader>(), size_of::<AgentState>());
        if len > max_bytes {
            Self::count(&self.oversized);
            return None;
        }
        // Another protocol's snapshot (of another size): its version,
        // session and sequence lie where every version has them, so that it
        // is answered PROTOCOL_MISMATCH.
        let mut prefix = [0u8; MISMATCH_PREFIX];
        if len >= MISMATCH_PREFIX && payload.reader().read_exact(&mut prefix).is_ok() {
            let version = u32::from_le_bytes(prefix[0..4].try_into().expect("4 bytes"));
            if version != PROTOCOL_VERSION {
                Self::count(&self.wrong_protocol);
                let session = u64::from_le_bytes(prefix[8..16].try_into().expect("8 bytes"));
                let sequence = u64::from_le_bytes(prefix[16..24].try_into().expect("8 bytes"));
                return Some(SnapshotHeader { protocol_version: version, session, sequence, ..Default::default() });
            }
        }
        let mut bytes = [0u8; size_of::<SnapshotHeader>()];
        if len < h || (len - h) % a != 0 || payload.reader().read_exact(&mut bytes).is_err() {
            Self::count(&self.malformed);
            return None;
        }
        // SAFETY: every bit pattern is a valid SnapshotHeader (integers and
        // floats); the read is unaligned, within `bytes`.
        let header = unsafe { std::ptr::read_unaligned(bytes.as_ptr() as *const SnapshotHeader) };
        Some(header)
    }

    /// Its counts in `stats`.
    fn fill(&self, stats: &mut GatewayStats) {
        stats.received = self.received.load(Ordering::Relaxed);
        stats.malformed = self.malformed.load(Ordering::Relaxed);
        stats.oversized = self.oversized.load(Ordering::Relaxed);
        stats.wrong_protocol = self.wrong_protocol.load(Ordering::Relaxed);
    }
}

/// The newest checked snapshot of each session, filled by zenoh's thread
/// and emptied by the gateway's loop.
#[derive(Default)]
struct Inbox {
    slots: [Slot; SESSIONS],
    /// Arrivals so far: a slot's `heard` orders the sessions.
    arrivals: u64,
    /// Where the loop looks first: sessions take turns.
    next: usize,
    stats: GatewayStats,
}

#[derive(Default)]
struct Slot {
    session: u64,
    heard: u64,
    pending: Option<ZBytes>,
}

impl Inbox {
    /// Keeps a checked payload ([`Refused::check`]) as its session's
    /// newest snapshot.
    fn offer(&mut self, payload: &ZBytes, header: &SnapshotHeader) {
        self.arrivals += 1;
        let slot = match self.slots.iter().position(|s| s.heard > 0 && s.session == header.session) {
            Some(i) => i,
            // A new session takes a free slot, else the one heard from longest ago.
            None => (0..SESSIONS).min_by_key(|&i| self.slots[i].heard).expect("SESSIONS > 0"),
        };
        let slot = &mut self.slots[slot];
        if slot.pending.is_some() {
            if slot.session == header.session {
                self.stats.superseded += 1;
            } else {
                self.stats.evicted += 1;
            }
        }
        *slot = Slot { session: header.session, heard: self.arrivals, pending: Some(payload.clone()) };
    }

    /// The next session's pending snapshot, sessions in turn.
    fn take(&mut self) -> Option<ZBytes> {
        (0..SESSIONS).find_map(|k| {
            let i = (self.next + k) % SESSIONS;
            let payload = self.slots[i].pending.take()?;
            self.next = (i + 1) % SESSIONS;
            Some(payload)
        })
    }
}

/// The bytes every protocol's snapshot starts with: version, lane count,
/// session, sequence.
const MISMATCH_PREFIX: usize = 24;

/// The answer to a snapshot of another protocol: this one's version, the
/// status, the snapshot's session and sequence, no commands.
fn mismatch(bytes: &[u8]) -> Option<ResponseHeader> {
    let field = |at: usize| Some(u64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?));
    Some(ResponseHeader {
        protocol_version: PROTOCOL_VERSION,
        status: SnapshotStatus::PROTOCOL_MISMATCH.bits(),
        session: field(8)?,
        sequence: field(16)?,
        ..Default::default()
    })
}

/// Answers a snapshot of another protocol (refused, never forwarded);
/// false when `bytes` are this protocol's.
fn refuse_other_protocol(bytes: &[u8], responses: &Publisher<'_>, out: &mut Vec<u8>) -> Result<bool, IpcError> {
    let version = bytes.get(0..4).map(|v| u32::from_le_bytes(v.try_into().expect("4 bytes")));
    if version.is_none_or(|v| v == PROTOCOL_VERSION) {
        return Ok(false);
    }
    if let Some(answer) = mismatch(bytes) {
        out.clear();
        encode(out, std::slice::from_ref(&answer));
        responses.put(out.as_slice()).wait().map_err(zenoh_error("sending a response"))?;
    }
    Ok(true)
}

/// The largest payload a snapshot of `max_agents` agents takes.
fn max_payload(max_agents: usize) -> usize {
    size_of::<SnapshotHeader>() + max_agents * size_of::<AgentState>()
}

/// Lowers zenoh's limit on an assembled message to `bytes` (a configuration
/// file's own lower limit stays).
fn cap_messages(config: &mut Config, bytes: usize) -> Result<(), IpcError> {
    const KEY: &str = "transport/link/rx/max_message_size";
    let current = config.get_json(KEY).ok().and_then(|v| v.parse::<usize>().ok()).unwrap_or(usize::MAX);
    config.insert_json5(KEY, &current.min(bytes).to_string()).map_err(|e| {
        IpcError::Transport(TransportError::new("limiting zenoh's message size", crate::ZenohError(e.to_string())))
    })
}

/// Runs a gateway until `stop()` returns true (checked at least every
/// 100 ms); `tick` is called about once a second with the counts so far.
pub fn run(
    options: GatewayOptions,
    stop: impl Fn() -> bool,
    mut tick: impl FnMut(&GatewayStats),
) -> Result<GatewayStats, IpcError> {
    let (snapshot_key, response_key, gateway_key) = keys(&options.prefix);
    // A gateway killed with -9 leaves its iceoryx2 node behind: clean up
    // first, so that its successor's ports fit.
    mrldm_shm::channels::cleanup_dead_nodes(&mrldm_shm::channels::node(&options.prefix, "mrldm-gateway-cleanup")?);
    let mut client = HostClient::connect(&options.prefix, ClientOptions::default())?;
    let max_bytes = max_payload(options.max_agents);
    let mut config = options.zenoh;
    cap_messages(&mut config, max_bytes)?;
    let zenoh = zenoh::open(config).wait().map_err(zenoh_error("opening the zenoh session"))?;
    let inbox = Arc::new((Mutex::new(Inbox::default()), Condvar::new()));
    let refused = Arc::new(Refused::default());
    let (filler, checker) = (Arc::clone(&inbox), Arc::clone(&refused));
    let _snapshots = zenoh
        .declare_subscriber(snapshot_key)
        .callback(move |sample: Sample| {
            let Some(header) = checker.check(sample.payload(), max_bytes) else { return };
            let (inbox, arrived) = &*filler;
            inbox.lock().unwrap_or_else(|e| e.into_inner()).offer(sample.payload(), &header);
            arrived.notify_one();
        })
        .wait()
        .map_err(zenoh_error("declaring the snapshot subscriber"))?;
    let responses = zenoh
        .declare_publisher(response_key)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .express(true)
        .wait()
        .map_err(zenoh_error("declaring the response publisher"))?;
    let _token =
        zenoh.liveliness().declare_token(gateway_key).wait().map_err(zenoh_error("declaring the liveliness token"))?;
    let mut agents: Vec<AgentState> = Vec::new();
    let mut out = Vec::new();
    let mut last_tick = Instant::now();
    let mut last_check = Instant::now();
    let (mut answered, mut unanswered) = (0u64, 0u64);
    let stats = |inbox: &Inbox, answered: u64, unanswered: u64| {
        let mut s = GatewayStats { answered, unanswered, ..inbox.stats };
        refused.fill(&mut s);
        s
    };
    while !stop() {
        let payload = {
            let (lock, arrived) = &*inbox;
            let mut inbox = lock.lock().unwrap_or_else(|e| e.into_inner());
            if last_tick.elapsed() >= Duration::from_secs(1) {
                tick(&stats(&inbox, answered, unanswered));
                last_tick = Instant::now();
            }
            match inbox.take() {
                Some(payload) => payload,
                None => {
                    let _ = arrived.wait_timeout(inbox, Duration::from_millis(100));
                    continue;
                }
            }
        };
        let bytes = payload.to_bytes();
        if refuse_other_protocol(&bytes, &responses, &mut out)? {
            continue;
        }
        // Its size was checked when it arrived.
        let Some(header) = decode::<SnapshotHeader, AgentState>(&bytes, &mut agents) else { continue };
        match client.forward(&header, &agents, Instant::now() + options.deadline) {
            Ok(response) => {
                out.clear();
                encode(&mut out, std::slice::from_ref(response.header()));
                encode(&mut out, response.agents());
                responses.put(out.as_slice()).wait().map_err(zenoh_error("sending a response"))?;
                answered += 1;
            }
            Err(StepError::Timeout | StepError::ServiceGone) => {
                unanswered += 1;
                if last_check.elapsed() >= Duration::from_millis(500) {
                    client.check_service();
                    last_check = Instant::now();
                }
            }
            Err(StepError::Transport(e)) => return Err(e.into()),
        }
    }
    let inbox = inbox.0.lock().unwrap_or_else(|e| e.into_inner());
    Ok(stats(&inbox, answered, unanswered))
}
