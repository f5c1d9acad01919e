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
use iceoryx2::service::header::payload_header::PayloadHeader;

use crate::channels::{self, Channels, WaitMode, Waiter};
use crate::mapped::MappedRanges;
use crate::wrap::{wrap, Shm};
use crate::IpcError;
use mrldm_wire::TransportError;
use mrldm_wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader};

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
    /// Open even when another service answers under the prefix (both then
    /// answer every snapshot); without it, that is
    /// [`IpcError::ServiceRunning`].
    pub force: bool,
}

/// A snapshot as received: header and agents, in shared memory until
/// dropped.
pub struct Snapshot {
    sample: Sample<ipc::Service, [Shm<AgentState>], Shm<SnapshotHeader>>,
    agents: Result<usize, LengthBeyondMapping>,
}

/// A snapshot whose element count runs past the shared memory its host
/// mapped for it: a host that overwrote iceoryx2's count in the sample
/// header. Its agents are not read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LengthBeyondMapping {
    /// The number of agents the sample header claims.
    pub claimed: u64,
}

impl core::fmt::Display for LengthBeyondMapping {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "the snapshot claims {} agents, more than its shared memory holds", self.claimed)
    }
}

impl std::error::Error for LengthBeyondMapping {}

impl Snapshot {
    /// The header.
    pub fn header(&self) -> &SnapshotHeader {
        &self.sample.user_header().0
    }

    /// The agents, or why they cannot be read.
    pub fn agents(&self) -> Result<&[AgentState], LengthBeyondMapping> {
        let n = self.agents?;
        // SAFETY: `receive_latest` checked that the `n` agents from
        // `payload_start` lie in the mapping that holds the sample, which
        // stays mapped while the sample is held; the publisher wrote them as
        // `AgentState`s (any bit pattern of which is valid).
        Ok(unsafe { core::slice::from_raw_parts(payload_start(&self.sample).cast(), n) })
    }
}

/// Where a snapshot sample's agents start: after iceoryx2's header and the
/// user header, at the agents' alignment (iceoryx2's chunk layout).
fn payload_start(sample: &Sample<ipc::Service, [Shm<AgentState>], Shm<SnapshotHeader>>) -> *const u8 {
    let user_header_end = sample.user_header() as *const Shm<SnapshotHeader> as usize + size_of::<SnapshotHeader>();
    user_header_end.next_multiple_of(align_of::<AgentState>()) as *const u8
}

/// What [`ServiceEndpoint::receive_latest`] found.
pub struct Received {
    /// The newest waiting snapshot, if any.
    pub snapshot: Option<Snapshot>,
    /// Older snapshots passed over (their hosts have given up on them).
    pub skipped: u64,
    /// A transport error that ended the receiving early.
    pub error: Option<TransportError>,
    /// Samples dropped unread because even their headers lie outside the
    /// memory mapped for them (a host that tampered with iceoryx2's queue).
    pub unreadable: u64,
}

/// The service's ports under one prefix. Dropping it drops the ports, the
/// services and the node in that order; [`channels::release_prefix`] then
/// frees the prefix.
pub struct ServiceEndpoint {
    // Field order is drop order: ports before services before the node.
    snapshots: Subscriber<ipc::Service, [Shm<AgentState>], Shm<SnapshotHeader>>,
    responses: Publisher<ipc::Service, [Shm<AgentCommand>], Shm<ResponseHeader>>,
    notifier: Notifier<ipc::Service>,
    waiter: Waiter,
    mapped: MappedRanges,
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
        // Only services publish responses; crashed ones were removed above.
        let running = channels.response.dynamic_config().number_of_publishers();
        if running > 0 && !options.force {
            return Err(IpcError::ServiceRunning { prefix: prefix.to_string(), running });
        }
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
        let mapped = MappedRanges::default();
        Ok((Self { snapshots, responses, notifier, waiter, mapped, _channels: channels, node }, cleaned))
    }

    /// The newest snapshot waiting, passing over older ones. Its element
    /// count is checked against the memory mapped for it before anything
    /// past its header is read ([`Snapshot::agents`]).
    pub fn receive_latest(&mut self) -> Received {
        let mut received = Received { snapshot: None, skipped: 0, error: None, unreadable: 0 };
        let mut newest = None;
        loop {
            match self.snapshots.receive() {
                Ok(Some(sample)) => {
                    if newest.replace(sample).is_some() {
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
        if let Some(sample) = newest {
            self.waiter.active();
            match self.check(&sample) {
                Some(agents) => received.snapshot = Some(Snapshot { sample, agents }),
                None => received.unreadable += 1,
            }
        }
        received
    }

    /// The number of agents a sample holds, checked against the mapping
    /// its header lies in; `None` when the headers themselves lie outside it.
    fn check(
        &mut self,
        sample: &Sample<ipc::Service, [Shm<AgentState>], Shm<SnapshotHeader>>,
    ) -> Option<Result<usize, LengthBeyondMapping>> {
        let origin = sample.origin().value();
        let start = sample.header() as *const _ as usize;
        let payload = payload_start(sample) as usize;
        let claimed = sample.header().number_of_elements();
        if !self.mapped.contains(origin, start, payload) {
            return None;
        }
        let end = usize::try_from(claimed)
            .ok()
            .and_then(|n| n.checked_mul(size_of::<AgentState>()))
            .and_then(|bytes| payload.checked_add(bytes));
        Some(match end {
            Some(end) if self.mapped.contains(origin, start, end) => Ok(claimed as usize),
            _ => Err(LengthBeyondMapping { claimed }),
        })
    }

    /// Sends a response (`header` and `commands`) and notifies the host.
    pub fn respond(&mut self, header: &ResponseHeader, commands: &[AgentCommand]) -> Result<(), TransportError> {
        let mut out =
            self.responses.loan_slice_uninit(commands.len()).map_err(TransportError::while_("loaning a response"))?;
        *out.user_header_mut() = Shm(*header);
        out.write_from_slice(wrap(commands)).send().map_err(TransportError::while_("sending a response"))?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::identifiers::{UniqueNodeId, UniquePublisherId};
    use iceoryx2::service::header::publish_subscribe::Header;
    use mrldm_wire::PROTOCOL_VERSION;

    /// A host's publisher under `prefix` for samples of at most `max` agents.
    fn publisher(channels: &Channels, max: usize) -> Publisher<ipc::Service, [Shm<AgentState>], Shm<SnapshotHeader>> {
        channels.snapshot.publisher_builder().initial_max_slice_len(max).create().unwrap()
    }

    /// Sends one agent, with iceoryx2's element count overwritten by `claim`
    /// (what a hostile host can do to its own sample before sending it).
    fn send_claiming(publisher: &Publisher<ipc::Service, [Shm<AgentState>], Shm<SnapshotHeader>>, claim: Option<u64>) {
        let mut sample = publisher.loan_slice_uninit(1).unwrap();
        *sample.user_header_mut() = Shm(SnapshotHeader { protocol_version: PROTOCOL_VERSION, ..Default::default() });
        let sample = sample.write_from_fn(|_| Shm(AgentState::default()));
        if let Some(claim) = claim {
            // iceoryx2 0.10's header (repr(C)): node id, publisher id, count.
            let at = size_of::<UniqueNodeId>() + size_of::<UniquePublisherId>();
            let count = (sample.header() as *const Header as *mut u8).wrapping_add(at).cast::<u64>();
            // SAFETY: the count lies in the sample's header, in memory this
            // test's publisher owns; the read checks the layout first.
            unsafe {
                assert_eq!(count.read_volatile(), 1, "iceoryx2's sample header changed its layout");
                count.write_volatile(claim);
            }
        }
        sample.send().unwrap();
    }

    /// Releases the prefix when dropped, on every path out of a test.
    struct Released(String);

    impl Drop for Released {
        fn drop(&mut self) {
            let _ = channels::release_prefix(&self.0);
        }
    }

    #[test]
    fn a_count_past_the_hosts_memory_is_refused_unread() {
        for capacity in [1024usize, 4096, 65536] {
            let guard = Released(format!("mrldmtest_len{capacity}_{}", std::process::id()));
            let prefix = guard.0.clone();
            let options = EndpointOptions { capacity, wait: WaitMode::Spin, hybrid_spin: Duration::ZERO, force: false };
            let (mut endpoint, _) = ServiceEndpoint::open(&prefix, options).unwrap();
            let node = channels::node(&prefix, "lying-host").unwrap();
            let channels = Channels::open(&node).unwrap();
            let host = publisher(&channels, 1);

            send_claiming(&host, None);
            let honest = endpoint.receive_latest().snapshot.expect("a snapshot");
            assert_eq!(honest.agents().map(<[_]>::len), Ok(1));
            let expected = honest.sample.payload().as_ptr().cast::<AgentState>();
            assert_eq!(honest.agents().unwrap().as_ptr(), expected, "the chunk layout is iceoryx2's");
            drop(honest);

            for claim in [capacity as u64, 1 << 40, u64::MAX] {
                send_claiming(&host, Some(claim));
                let received = endpoint.receive_latest();
                let snapshot = received.snapshot.expect("answered, not dropped");
                assert_eq!(
                    snapshot.agents().err(),
                    Some(LengthBeyondMapping { claimed: claim }),
                    "capacity {capacity}"
                );
                assert_eq!(snapshot.header().protocol_version, PROTOCOL_VERSION, "the header is still read");
            }
            // Claims of every size, small ones included: either refused, or
            // read as claimed from the host's own segment; never past it.
            let mut x = 0x9e37_79b9_7f4a_7c15u64 ^ capacity as u64;
            for _ in 0..200 {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let claim = x >> (x % 64);
                send_claiming(&host, Some(claim));
                match endpoint.receive_latest().snapshot.expect("answered").agents() {
                    Ok(agents) => {
                        assert_eq!(agents.len() as u64, claim);
                        // Every byte of it is readable.
                        std::hint::black_box(agents.iter().fold(0u64, |s, a| s.wrapping_add(a.id)));
                    }
                    Err(e) => assert_eq!(e.claimed, claim),
                }
            }
            // The host keeps working afterwards.
            send_claiming(&host, None);
            assert_eq!(endpoint.receive_latest().snapshot.unwrap().agents().map(<[_]>::len), Ok(1));
            drop((host, channels, node, endpoint));
            assert_eq!(channels::release_prefix(&prefix).map_err(|e| e.to_string()), Ok(true));
            drop(guard);
        }
    }
}
