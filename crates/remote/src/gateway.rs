//! The gateway: on the service's machine, carries a prefix's snapshots
//! from zenoh into the local iceoryx2 services and the responses back, the
//! bytes unchanged ([`crate`] has the keys and payloads). To the
//! service it is one more host, stepping on behalf of the remote host's
//! session ([`HostClient::forward`]).

use std::time::{Duration, Instant};

use zenoh::handlers::FifoChannel;
use zenoh::{Config, Wait};

use crate::{decode, encode, keys, zenoh_error};
use mrldm_ipc::{AgentState, ClientOptions, HostClient, IpcError, SnapshotHeader, StepError, TransportError};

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
    /// Responses sent back.
    pub answered: u64,
    /// Snapshots the service did not answer in time, or with no service.
    pub unanswered: u64,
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
    mrldm_ipc::channels::cleanup_dead_nodes(&mrldm_ipc::channels::node(&options.prefix, "mrldm-gateway-cleanup")?);
    let mut client = HostClient::connect(&options.prefix, ClientOptions::default())?;
    let zenoh = zenoh::open(options.zenoh).wait().map_err(zenoh_error("opening the zenoh session"))?;
    let snapshots = zenoh
        .declare_subscriber(snapshot_key)
        .with(FifoChannel::new(64))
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
    let mut stats = GatewayStats::default();
    let mut agents: Vec<AgentState> = Vec::new();
    let mut out = Vec::new();
    let mut last_tick = Instant::now();
    let mut last_check = Instant::now();
    while !stop() {
        if last_tick.elapsed() >= Duration::from_secs(1) {
            tick(&stats);
            last_tick = Instant::now();
        }
        let Some(mut sample) = snapshots.recv_timeout(Duration::from_millis(100)).map_err(|e| {
            IpcError::Transport(TransportError::new("receiving a snapshot", crate::ZenohError(e.to_string())))
        })?
        else {
            continue;
        };
        stats.received += 1;
        // Only the newest snapshot is worth answering.
        while let Ok(Some(newer)) = snapshots.try_recv() {
            sample = newer;
            stats.received += 1;
            stats.superseded += 1;
        }
        let bytes = sample.payload().to_bytes();
        let Some(header) = decode::<SnapshotHeader, AgentState>(&bytes, &mut agents) else {
            stats.malformed += 1;
            continue;
        };
        match client.forward(&header, &agents, Instant::now() + options.deadline) {
            Ok(response) => {
                out.clear();
                encode(&mut out, std::slice::from_ref(response.header()));
                encode(&mut out, response.agents());
                responses.put(out.as_slice()).wait().map_err(zenoh_error("sending a response"))?;
                stats.answered += 1;
            }
            Err(StepError::Timeout | StepError::ServiceGone) => {
                stats.unanswered += 1;
                if last_check.elapsed() >= Duration::from_millis(500) {
                    client.check_service();
                    last_check = Instant::now();
                }
            }
            Err(StepError::Transport(e)) => return Err(e.into()),
        }
    }
    Ok(stats)
}
