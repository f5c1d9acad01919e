//! Round trip of one step over the two ways iceoryx2 offers, in one run:
//! today's pair of publish-subscribe services (the host client and the
//! service endpoint of this crate) and iceoryx2's own request-response
//! pattern, both with the wire types of ipc/README.md and an echo server
//! (zeroed commands of the snapshot's size, no model), both sides spinning.
//!
//! ```text
//! cargo run --release -p mrldm-ipc --example transport_compare [-- STEPS]
//! ```
//!
//! The server runs on a thread of this process; both patterns cross the
//! same shared memory as two processes would.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use mrldm_ipc::{
    channels, AgentCommand, AgentState, ClientOptions, EndpointOptions, HostClient, ResponseHeader, ServiceEndpoint,
    SnapshotHeader, WaitMode,
};

/// Percentiles of round trips, µs.
fn percentiles(mut ns: Vec<u64>) -> (f64, f64, f64) {
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p) as usize] as f64 / 1e3;
    (q(0.5), q(0.99), q(0.999))
}

fn agents(n: usize) -> Vec<AgentState> {
    (0..n).map(|i| AgentState::new(i as u64 + 1, 0, 10.0 * i as f64, 25.0)).collect()
}

/// Today's transport: HostClient against a ServiceEndpoint echo.
fn pubsub(prefix: &str, n: usize, steps: usize) -> Vec<u64> {
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let (stop, prefix) = (Arc::clone(&stop), prefix.to_string());
        std::thread::spawn(move || {
            let options =
                EndpointOptions { capacity: n, wait: WaitMode::Spin, hybrid_spin: Duration::ZERO, force: false };
            let (mut endpoint, _) = ServiceEndpoint::open(&prefix, options).expect("endpoint");
            let mut commands = vec![AgentCommand::default(); n];
            while !stop.load(Ordering::Relaxed) {
                if let Some(snapshot) = endpoint.receive_latest().snapshot {
                    let (h, n) = (snapshot.header(), snapshot.agents().map_or(0, <[_]>::len));
                    let header = ResponseHeader {
                        sequence: h.sequence,
                        session: h.session,
                        agent_count: n as u32,
                        ..Default::default()
                    };
                    commands.resize(n, AgentCommand::default());
                    endpoint.respond(&header, &commands).expect("respond");
                }
            }
        })
    };
    let mut client =
        HostClient::connect(prefix, ClientOptions { max_agents: n, ..Default::default() }).expect("client");
    client.wait_for_service(Duration::from_secs(10)).expect("service");
    let agents = agents(n);
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps + steps / 10 {
        let header = SnapshotHeader { sequence: k as u64 + 1, dt_s: 0.1, ..Default::default() };
        let start = Instant::now();
        let r = client.step(&header, &agents, start + Duration::from_millis(100)).expect("response");
        let elapsed = start.elapsed().as_nanos() as u64;
        assert_eq!(r.agents().len(), n);
        if k >= steps / 10 {
            out.push(elapsed);
        }
    }
    stop.store(true, Ordering::Relaxed);
    server.join().expect("server thread");
    drop(client);
    out
}

/// iceoryx2's request-response with the same payloads and headers.
fn request_response(prefix: &str, n: usize, steps: usize) -> Vec<u64> {
    let open = |name: &str| {
        let node = channels::node(prefix, name).expect("node");
        let service = node
            .service_builder(&"mrldm/step".try_into().expect("name"))
            .request_response::<[AgentState], [AgentCommand]>()
            .request_user_header::<SnapshotHeader>()
            .response_user_header::<ResponseHeader>()
            .max_active_requests_per_client(2)
            .max_clients(2)
            .max_servers(2)
            .open_or_create()
            .expect("service");
        (node, service)
    };
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let server = {
        let stop = Arc::clone(&stop);
        let (node, service) = open("rr-server");
        std::thread::spawn(move || {
            let server = service
                .server_builder()
                .initial_max_slice_len(n)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
                .expect("server");
            ready_tx.send(()).expect("ready");
            let commands = vec![AgentCommand::default(); n];
            while !stop.load(Ordering::Relaxed) {
                while let Ok(Some(request)) = server.receive() {
                    let h = request.user_header();
                    let header = ResponseHeader {
                        sequence: h.sequence,
                        session: h.session,
                        agent_count: request.payload().len() as u32,
                        ..Default::default()
                    };
                    let mut response = request.loan_slice_uninit(request.payload().len()).expect("loan");
                    *response.user_header_mut() = header;
                    response.write_from_slice(&commands[..request.payload().len()]).send().expect("send");
                }
                core::hint::spin_loop();
            }
            drop(server);
            drop(service);
            drop(node);
        })
    };
    ready_rx.recv().expect("server ready");
    let (node, service) = open("rr-client");
    let client = service
        .client_builder()
        .initial_max_slice_len(n)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .expect("client");
    let agents = agents(n);
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps + steps / 10 {
        let start = Instant::now();
        let mut request = client.loan_slice_uninit(n).expect("loan");
        *request.user_header_mut() = SnapshotHeader { sequence: k as u64 + 1, dt_s: 0.1, ..Default::default() };
        let pending = request.write_from_slice(&agents).send().expect("send");
        let response = loop {
            if let Some(r) = pending.receive().expect("receive") {
                break r;
            }
            core::hint::spin_loop();
        };
        let elapsed = start.elapsed().as_nanos() as u64;
        assert_eq!(response.payload().len(), n);
        if k >= steps / 10 {
            out.push(elapsed);
        }
    }
    stop.store(true, Ordering::Relaxed);
    server.join().expect("server thread");
    drop((client, service, node));
    out
}

fn main() {
    channels::quiet_transport_logs();
    let steps: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let pid = std::process::id();
    println!("{steps} steps per row after {} warm-up; both sides spinning; round trip, µs", steps / 10);
    println!(
        "{:>6} | {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8}",
        "agents", "ps p50", "p99", "p99.9", "rr p50", "p99", "p99.9"
    );
    for (k, n) in [1usize, 20, 1000].into_iter().enumerate() {
        let a = format!("mrldm-tc-ps-{pid}-{k}");
        let b = format!("mrldm-tc-rr-{pid}-{k}");
        let ps = percentiles(pubsub(&a, n, steps));
        let rr = percentiles(request_response(&b, n, steps));
        for p in [a, b] {
            let _ = channels::release_prefix(&p);
        }
        println!("{n:>6} | {:>8.2} {:>8.2} {:>8.2} | {:>8.2} {:>8.2} {:>8.2}", ps.0, ps.1, ps.2, rr.0, rr.1, rr.2);
    }
}
