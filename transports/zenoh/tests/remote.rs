//! Hosts on another machine: `mrldm-gateway` over zenoh on loopback, with
//! a real `mrldm serve` behind it. The same mock-host run over the network
//! and over shared memory, bit for bit; a gateway killed with -9 and
//! restarted; stale and duplicated responses dropped; two network
//! namespaces joined by a veth pair where the test may create them.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use mrldm_mock::{self as host, MockHostOptions};
use mrldm_testkit::{self as common, ChildGuard};
use mrldm_wire::{AgentState, Answer, SnapshotHeader, StepError, Transport};
use mrldm_zenoh::{self as remote, zenoh, RemoteClient};

/// A port of this test process's own (tests run in parallel).
fn port(offset: u16) -> u16 {
    20000 + (std::process::id() % 20000) as u16 + offset
}

/// A `mrldm-gateway` child, stopped when dropped.
struct Gateway(ChildGuard);

impl Gateway {
    fn start(prefix: &str, endpoint: &str) -> Self {
        Self::start_in(None, prefix, endpoint)
    }

    fn start_in(netns: Option<&str>, prefix: &str, endpoint: &str) -> Self {
        let exe = env!("CARGO_BIN_EXE_mrldm-gateway");
        let mut cmd = match netns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns, exe]);
                c
            }
            None => Command::new(exe),
        };
        let child = cmd
            .args(["--prefix", prefix, "--listen", endpoint])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("mrldm-gateway starts");
        Gateway(ChildGuard::new(child))
    }

    fn kill9(&mut self) {
        let _ = self.0.kill();
    }
}

/// The mock host's run over shared memory, or over zenoh through the
/// gateway at `zenoh_connect`.
fn mock_run(prefix: &str, csv: &std::path::Path, zenoh_connect: Vec<String>) -> host::Summary {
    let options = MockHostOptions {
        prefix: prefix.into(),
        steps: 300,
        agents: 30,
        deadline: Duration::from_secs(2),
        csv: Some(csv.to_path_buf()),
        connect_timeout: Duration::from_secs(20),
        ..MockHostOptions::default()
    };
    if zenoh_connect.is_empty() {
        return host::run(&options, |_| {}).expect("the mock host runs");
    }
    let config = remote::config(&[], &zenoh_connect).unwrap();
    let mut client = RemoteClient::connect(prefix, config).unwrap();
    host::run_with(&mut client, &options, |_| {}).expect("the mock host runs over zenoh")
}

#[test]
fn a_mock_host_over_the_gateway_matches_shared_memory_bit_for_bit() {
    let mut service = common::Served::start("remotemock");
    let endpoint = format!("tcp/127.0.0.1:{}", port(0));
    let _gateway = Gateway::start(&service.prefix, &endpoint);
    let dir = tempfile::tempdir().unwrap();
    let (shm_csv, net_csv) = (dir.path().join("shm.csv"), dir.path().join("net.csv"));
    let shm = mock_run(&service.prefix, &shm_csv, Vec::new());
    let net = mock_run(&service.prefix, &net_csv, vec![endpoint]);
    assert_eq!(shm.responses, 300, "shared memory: {shm:?}");
    assert_eq!(net.responses, 300, "every step answered over the network: {net:?}");
    assert_eq!(net.mismatched_responses, 0);
    assert!(net.decisions.values().sum::<u64>() > 0, "the run should make lag decisions");
    assert_eq!(shm.decisions, net.decisions);
    let (a, b) = (std::fs::read(&shm_csv).unwrap(), std::fs::read(&net_csv).unwrap());
    assert!(a == b, "the trajectories differ between shared memory and the network");
    assert!(service.stop().success());
}

fn scene() -> (SnapshotHeader, Vec<AgentState>) {
    let header = SnapshotHeader {
        lane_count: 1,
        lanes: [mrldm_wire::Lane::main(0, 0.0, 3.5); mrldm_wire::MAX_LANES],
        dt_s: 0.05,
        ..Default::default()
    };
    let controlled = |a: AgentState| a.with_flags(mrldm_wire::AgentFlags::CONTROLLED);
    let agents = vec![controlled(AgentState::new(1, 0, 0.0, 20.0)), controlled(AgentState::new(2, 0, 40.0, 18.0))];
    (header, agents)
}

#[test]
fn a_gateway_killed_mid_run_times_steps_out_and_a_new_one_resumes() {
    let mut service = common::Served::start("remotekill");
    let endpoint = format!("tcp/127.0.0.1:{}", port(1));
    let mut gateway = Gateway::start(&service.prefix, &endpoint);
    let mut client =
        RemoteClient::connect(&service.prefix, remote::config(&[], std::slice::from_ref(&endpoint)).unwrap()).unwrap();
    client.wait_for_service(Duration::from_secs(20)).expect("the gateway appears");
    let (mut header, agents) = scene();
    let deadline = Duration::from_millis(200);
    let step = |client: &mut RemoteClient, header: &mut SnapshotHeader| {
        header.sequence += 1;
        header.time_s += 0.05;
        let t0 = Instant::now();
        let r = client.step(header, &agents, t0 + deadline).map(|r| r.agents().len());
        (r, t0.elapsed())
    };
    // Answered through the gateway (a generous deadline: what is under test
    // is the kill below).
    for _ in 0..50 {
        header.sequence += 1;
        header.time_s += 0.05;
        client.step(&header, &agents, Instant::now() + Duration::from_secs(2)).expect("answered through the gateway");
    }
    // kill -9: steps end at their deadline (timeouts), then at once once the
    // gateway's liveliness is gone (its lease).
    let mut kept = common::DeadlineCheck::new(deadline);
    gateway.kill9();
    let killed = Instant::now();
    let mut gone_after = None;
    while killed.elapsed() < Duration::from_secs(10) {
        let (r, took) = step(&mut client, &mut header);
        kept.check("a step to a killed gateway", took, false);
        match r {
            Err(StepError::Timeout) => {}
            Err(StepError::ServiceGone) => {
                gone_after = Some(killed.elapsed());
                break;
            }
            other => panic!("after kill -9: {other:?}"),
        }
    }
    let gone_after = gone_after.expect("the dead gateway is noticed");
    eprintln!("a gateway killed with -9 was noticed after {gone_after:?}");
    assert!(gone_after < Duration::from_secs(5), "noticed after {gone_after:?}");
    // The service is still up; a new gateway resumes without restarting it or the host.
    assert!(Command::new("kill").args(["-0", &service.pid().to_string()]).status().unwrap().success());
    let _gateway = Gateway::start(&service.prefix, &endpoint);
    client.wait_for_service(Duration::from_secs(30)).expect("the new gateway appears");
    let resumed = Instant::now();
    let mut answered = false;
    while resumed.elapsed() < Duration::from_secs(20) {
        if let (Ok(n), _) = step(&mut client, &mut header) {
            assert_eq!(n, 2);
            answered = true;
            break;
        }
    }
    assert!(answered, "no answer after the gateway restarted");
    drop(client);
    assert!(service.stop().success(), "the service ran through it all");
}

/// A host of protocol 1 (a 360-byte header) is answered PROTOCOL_MISMATCH
/// for its own session and sequence, in the response layout every
/// version shares, and never forwarded; the gateway serves on.
#[test]
fn a_host_of_another_protocol_is_answered_protocol_mismatch() {
    use zenoh::Wait;
    let service = common::Served::start("remoteold");
    let endpoint = format!("tcp/127.0.0.1:{}", port(7));
    let _gateway = Gateway::start(&service.prefix, &endpoint);
    let (snapshot_key, response_key, _) = remote::keys(&service.prefix);
    let z = zenoh::open(remote::config(&[], std::slice::from_ref(&endpoint)).unwrap()).wait().unwrap();
    let responses = z.declare_subscriber(response_key).wait().unwrap();
    let publisher = z.declare_publisher(snapshot_key).wait().unwrap();
    // Protocol 1: version, lane count, session, sequence, time, dt, 8 lanes of 40 bytes; one agent.
    let mut old = vec![0u8; 360 + 72];
    old[0..4].copy_from_slice(&1u32.to_le_bytes());
    old[8..16].copy_from_slice(&77u64.to_le_bytes());
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut answered = None;
    let mut sequence = 0u64;
    while answered.is_none() && Instant::now() < deadline {
        sequence += 1;
        old[16..24].copy_from_slice(&sequence.to_le_bytes());
        publisher.put(old.clone()).wait().unwrap();
        if let Ok(Some(sample)) = responses.recv_timeout(Duration::from_millis(200)) {
            answered = Some(sample.payload().to_bytes().to_vec());
        }
    }
    let bytes = answered.expect("an answer to the old host");
    assert_eq!(bytes.len(), 48, "a response header and no commands");
    let mut none: Vec<mrldm_wire::AgentCommand> = Vec::new();
    let h: mrldm_wire::ResponseHeader = remote::decode(&bytes, &mut none).unwrap();
    assert_eq!((h.protocol_version, h.status), (mrldm_wire::PROTOCOL_VERSION, 1 << 4), "{h:?}");
    assert_eq!((h.session, h.agent_count), (77, 0));
    assert!(h.sequence >= 1 && h.sequence <= sequence);
    // A host of this protocol is served as before.
    let mut client = RemoteClient::connect(&service.prefix, remote::config(&[], &[endpoint]).unwrap()).unwrap();
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    let (mut header, agents) = scene();
    header.sequence = 1;
    let r = client.step(&header, &agents, Instant::now() + Duration::from_secs(5)).expect("answered");
    assert_eq!(r.agents().len(), 2);
}

#[test]
fn stale_and_duplicated_responses_over_the_network_are_dropped() {
    use zenoh::Wait;
    let prefix = format!("mrldmtest_remotestale_{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", port(2));
    // A fake gateway: answers each snapshot with a stale response, a
    // response to another session, a duplicate of the previous answer,
    // and only then the right one.
    let (snapshot_key, response_key, gateway_key) = remote::keys(&prefix);
    let z = zenoh::open(remote::config(std::slice::from_ref(&endpoint), &[]).unwrap()).wait().unwrap();
    let _token = z.liveliness().declare_token(gateway_key).wait().unwrap();
    let publisher = z.declare_publisher(response_key).wait().unwrap();
    let _sub = z
        .declare_subscriber(snapshot_key)
        .callback(move |s| {
            let mut agents = Vec::new();
            let h: SnapshotHeader =
                remote::decode::<SnapshotHeader, AgentState>(&s.payload().to_bytes(), &mut agents).unwrap();
            let answer = |session: u64, sequence: u64, accel: f64| {
                let rh = mrldm_wire::ResponseHeader { session, sequence, agent_count: 1, ..Default::default() };
                let cmd = mrldm_wire::AgentCommand { id: 1, accel_mps2: accel, ..Default::default() };
                let mut out = Vec::new();
                remote::encode(&mut out, &[rh]);
                remote::encode(&mut out, &[cmd]);
                out
            };
            for payload in [
                answer(h.session, h.sequence.wrapping_sub(1), -1.0),
                answer(h.session ^ 1, h.sequence, -2.0),
                vec![1, 2, 3],
                answer(h.session, h.sequence, h.sequence as f64),
            ] {
                publisher.put(payload).wait().unwrap();
            }
        })
        .wait()
        .unwrap();
    let mut client = RemoteClient::connect(&prefix, remote::config(&[], &[endpoint]).unwrap()).unwrap();
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    let (mut header, agents) = scene();
    for k in 1..=20u64 {
        header.sequence = k;
        let r = client.step(&header, &agents, Instant::now() + Duration::from_secs(2)).expect("answered");
        assert_eq!(r.header().sequence, k);
        assert_eq!(r.agents()[0].accel_mps2, k as f64, "step {k} took a stale, foreign or malformed response");
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn over_a_veth_pair_between_two_network_namespaces_with_delay() {
    let ns = format!("mrldm{}", std::process::id() % 100000);
    let ok = |args: &[&str]| Command::new("ip").args(args).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
    if !ok(&["netns", "add", &ns]) {
        common::cannot_run("cannot create a network namespace here (needs root and iproute2)");
        return;
    }
    struct Cleanup(String);
    impl Drop for Cleanup {
        fn drop(&mut self) {
            let _ = Command::new("ip").args(["netns", "del", &self.0]).status();
            let _ = Command::new("ip").args(["link", "del", &format!("{}a", self.0)]).stderr(Stdio::null()).status();
        }
    }
    let _cleanup = Cleanup(ns.clone());
    let (a, b) = (format!("{ns}a"), format!("{ns}b"));
    // The service and the gateway stay in this namespace (shared memory is
    // not namespaced); the remote host's end is in the new one.
    let setup = [
        vec!["link", "add", &a, "type", "veth", "peer", "name", &b],
        vec!["link", "set", &b, "netns", &ns],
        vec!["addr", "add", "10.77.0.1/24", "dev", &a],
        vec!["link", "set", &a, "up"],
        vec!["netns", "exec", &ns, "ip", "addr", "add", "10.77.0.2/24", "dev", &b],
        vec!["netns", "exec", &ns, "ip", "link", "set", &b, "up"],
    ];
    for s in &setup {
        if !ok(s) {
            common::cannot_run(&format!("setting up the veth pair failed at `ip {}`", s.join(" ")));
            return;
        }
    }
    let netem = Command::new("tc")
        .args(["qdisc", "add", "dev", &a, "root", "netem", "delay", "2ms"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    let mut service = common::Served::start("remotens");
    let endpoint = format!("tcp/10.77.0.1:{}", port(3));
    let _gateway = Gateway::start(&service.prefix, &endpoint);
    // The remote host runs in the other namespace: a mock-host process.
    let out = Command::new("ip")
        .args([
            "netns",
            "exec",
            &ns,
            common::example("mock_host").to_str().unwrap(),
            "--prefix",
            &service.prefix,
            "--steps",
            "200",
            "--agents",
            "20",
            "--deadline-us",
            "1000000",
            "--connect",
            &endpoint,
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "the remote mock host failed: {}", String::from_utf8_lossy(&out.stderr));
    let json = &text[text.find("\n{").map_or(0, |i| i + 1)..];
    let summary: serde_json::Value = serde_json::from_str(json).unwrap_or_else(|e| panic!("{e}: {text}"));
    let delay =
        if netem { " with 2 ms of netem delay on the service side's egress" } else { " (tc netem unavailable)" };
    eprintln!("across two network namespaces{delay}: round trip {}", summary["round_trip_us"]);
    assert_eq!(summary["responses"], 200, "{text}");
    assert!(service.stop().success());
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn a_python_host_over_the_gateway_gets_the_answers_of_shared_memory() {
    let mut service = common::Served::start("remotepy");
    let endpoint = format!("tcp/127.0.0.1:{}", port(4));
    let _gateway = Gateway::start(&service.prefix, &endpoint);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("remote.json");
    let script = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/remote_host.py");
    // The kit of this checkout, not a copy installed in the venv earlier.
    let kit = common::root().join("kits/python");
    let run = Command::new(common::python())
        .env("PYTHONPATH", kit)
        .arg(script)
        .args([&service.prefix, &endpoint])
        .arg(&out)
        .arg("100")
        .output()
        .unwrap();
    assert!(run.status.success(), "the Python remote host failed:\n{}", String::from_utf8_lossy(&run.stderr));
    let record: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // The same inputs over shared memory (a new session: the service starts afresh).
    let mut client = mrldm_shm::HostClient::connect(&service.prefix, Default::default()).unwrap();
    client.wait_for_service(Duration::from_secs(10)).unwrap();
    let mut lanes = [mrldm_wire::Lane::default(); mrldm_wire::MAX_LANES];
    lanes[0] = mrldm_wire::Lane::main(0, 0.0, 3.5);
    lanes[1] = mrldm_wire::Lane::ramp(1, 0, -3.5, 3.5, 0.0, 260.0);
    let mut decisions = std::collections::BTreeSet::new();
    for (k, step) in record["steps"].as_array().unwrap().iter().enumerate() {
        let agents = common::agents_from_json(&step["agents"]);
        let header = SnapshotHeader {
            lane_count: 2,
            sequence: k as u64 + 1,
            time_s: step["t"].as_f64().unwrap(),
            dt_s: 0.05,
            lanes,
            ..Default::default()
        };
        let response = client.step(&header, &agents, Instant::now() + Duration::from_secs(2)).unwrap();
        let accel: Vec<u64> = response.agents().iter().map(|c| c.accel_mps2.to_bits()).collect();
        let remote: Vec<u64> =
            step["acceleration"].as_array().unwrap().iter().map(|a| a.as_f64().unwrap().to_bits()).collect();
        assert_eq!(accel, remote, "step {k}");
        for c in response.agents() {
            decisions.insert(c.decision);
        }
    }
    assert!(decisions.len() >= 2, "the scene should make lag decisions: {decisions:?}");
    drop(client);
    assert!(service.stop().success());
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with(".zenoh"))
        .collect();
    assert!(left.is_empty(), "zenoh left {left:?} in /dev/shm");
}

#[test]
fn the_security_example_of_the_docs_is_a_zenoh_configuration() {
    let docs = std::fs::read_to_string(common::root().join("docs/REMOTE.md")).unwrap();
    let start = docs.find("```json5\n").expect("a json5 block") + "```json5\n".len();
    let end = start + docs[start..].find("```").unwrap();
    zenoh::Config::from_json5(&docs[start..end]).unwrap_or_else(|e| panic!("docs/REMOTE.md's configuration: {e}"));
}

#[test]
fn a_frozen_gateway_is_noticed_after_the_lease_and_resumes_when_thawed() {
    let mut service = common::Served::start("remotefreeze");
    let endpoint = format!("tcp/127.0.0.1:{}", port(5));
    let gateway = Gateway::start(&service.prefix, &endpoint);
    let mut client = RemoteClient::connect(&service.prefix, remote::config(&[], &[endpoint]).unwrap()).unwrap();
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    let (mut header, agents) = scene();
    let deadline = Duration::from_millis(100);
    let mut kept = common::DeadlineCheck::new(deadline);
    let mut step_within = |client: &mut RemoteClient, deadline: Duration| {
        header.sequence += 1;
        let t0 = Instant::now();
        let r = client.step(&header, &agents, t0 + deadline).map(|_| ());
        (r, t0.elapsed())
    };
    // Answered through the gateway (a generous deadline: what is under test
    // is the freeze below).
    for _ in 0..20 {
        step_within(&mut client, Duration::from_secs(2)).0.expect("answered through the gateway");
    }
    let mut step = |client: &mut RemoteClient| {
        let (r, took) = step_within(client, deadline);
        kept.check("a step through the gateway", took, false);
        r
    };
    // SIGSTOP: the link stays open but goes silent, so only the lease can tell.
    let pid = gateway.0.id().to_string();
    assert!(Command::new("kill").args(["-STOP", &pid]).status().unwrap().success());
    let frozen = Instant::now();
    let noticed = loop {
        match step(&mut client) {
            Err(StepError::ServiceGone) => break frozen.elapsed(),
            Err(StepError::Timeout) => assert!(frozen.elapsed() < Duration::from_secs(10), "never noticed"),
            other => panic!("from a frozen gateway: {other:?}"),
        }
    };
    eprintln!("a frozen gateway was noticed after {noticed:?} (lease {} ms)", remote::LEASE_MS);
    assert!(
        noticed >= Duration::from_millis(remote::LEASE_MS / 2),
        "noticed before the lease could expire: {noticed:?}"
    );
    assert!(noticed < Duration::from_secs(5));
    assert!(Command::new("kill").args(["-CONT", &pid]).status().unwrap().success());
    client.wait_for_service(Duration::from_secs(30)).expect("the thawed gateway reappears");
    let thawed = Instant::now();
    while step(&mut client).is_err() {
        assert!(thawed.elapsed() < Duration::from_secs(20), "no answer after thawing");
    }
    drop(client);
    drop(gateway);
    assert!(service.stop().success());
}

/// CPU ticks of each of a process's threads, by thread name.
fn thread_ticks(pid: u32) -> std::collections::BTreeMap<String, u64> {
    let mut by_name = std::collections::BTreeMap::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten() {
        let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) else { continue };
        let Some((head, rest)) = stat.rsplit_once(") ") else { continue };
        let name = head.split_once(" (").map_or("?", |(_, n)| n).trim_end_matches(|c: char| c.is_ascii_digit());
        let fields: Vec<&str> = rest.split_whitespace().collect();
        let ticks = fields.get(11).and_then(|u| u.parse::<u64>().ok()).unwrap_or(0)
            + fields.get(12).and_then(|s| s.parse::<u64>().ok()).unwrap_or(0);
        *by_name.entry(name.to_string()).or_insert(0) += ticks;
    }
    by_name
}

/// The CPU ticks of `pid`'s threads since `before`: those of the
/// gateway's own loop (the thread `mrldm-gateway`), and every thread's.
fn ticks_since(pid: u32, before: &std::collections::BTreeMap<String, u64>) -> (u64, Vec<String>) {
    let spent: Vec<(String, u64)> = thread_ticks(pid)
        .into_iter()
        .map(|(name, t)| (name.clone(), t - before.get(&name).copied().unwrap_or(0)))
        .filter(|(_, t)| *t > 0)
        .collect();
    let in_loop = spent.iter().filter(|(n, _)| n == "mrldm-gateway").map(|(_, t)| t).sum();
    (in_loop, spent.iter().map(|(name, t)| format!("{name} {t}")).collect())
}

/// The gateway's resident memory, kB.
fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).expect("VmRSS");
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// A thread that puts `payload` on `key` from `peer` as fast as it can
/// until the flag is set; it returns how many it put.
fn flood_from(
    peer: &zenoh::Session,
    key: &str,
    payload: &[u8],
) -> (std::sync::Arc<std::sync::atomic::AtomicBool>, std::thread::JoinHandle<u64>) {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use zenoh::Wait;
    let stop = Arc::new(AtomicBool::new(false));
    let (flag, publisher) = (Arc::clone(&stop), peer.declare_publisher(key.to_string()).wait().unwrap());
    let payload = payload.to_vec();
    let thread = std::thread::spawn(move || {
        let mut sent = 0u64;
        while !flag.load(Ordering::Relaxed) {
            publisher.put(payload.clone()).wait().unwrap();
            sent += 1;
        }
        sent
    });
    (stop, thread)
}

#[test]
fn a_flooding_peer_neither_starves_a_host_nor_swells_the_gateway() {
    use std::sync::atomic::Ordering;
    use zenoh::Wait;
    let mut service = common::Served::start("remoteflood");
    let endpoint = format!("tcp/127.0.0.1:{}", port(6));
    let gateway = Gateway::start(&service.prefix, &endpoint);
    let mut client =
        RemoteClient::connect(&service.prefix, remote::config(&[], std::slice::from_ref(&endpoint)).unwrap()).unwrap();
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    let (mut header, agents) = scene();
    let deadline = Duration::from_millis(20);
    // A peer on the same zenoh network, publishing on the snapshot key.
    let peer = zenoh::open(remote::config(&[], std::slice::from_ref(&endpoint)).unwrap()).wait().unwrap();
    let (snapshot_key, _, _) = remote::keys(&service.prefix);
    let foreign = {
        let mut h = header;
        h.protocol_version = mrldm_wire::PROTOCOL_VERSION;
        h.session = client.session() ^ 0x5555;
        let mut bytes = Vec::new();
        remote::encode(&mut bytes, &[h]);
        remote::encode(&mut bytes, &agents);
        bytes
    };
    // Garbage on an unrelated key is the control: the same flooding peer,
    // the same load on the machine, but on a key the gateway does not read
    // (so zenoh does not even send it). Each flood runs three times,
    // interleaved with the others.
    let unrelated = format!("mrldm-flood-control/{}", service.prefix);
    let floods = [
        ("1-byte garbage, unrelated key", unrelated, vec![0u8]),
        ("1-byte garbage, snapshot key", snapshot_key.clone(), vec![0u8]),
        ("another session's snapshots", snapshot_key.clone(), foreign),
    ];
    let (mut timed_out, mut loop_ticks) = ([0u32; 3], [0u64; 3]);
    for _round in 0..3 {
        for (k, (flood, key, payload)) in floods.iter().enumerate() {
            let (stop, flooder) = flood_from(&peer, key, payload);
            let (mut timeouts, session) = (0, client.session());
            let ticks_before = thread_ticks(gateway.0.id());
            for _ in 0..200 {
                header.sequence += 1;
                header.time_s += 0.05;
                match client.step(&header, &agents, Instant::now() + deadline) {
                    Ok(r) => assert_eq!(r.header().session, session),
                    Err(StepError::Timeout) => timeouts += 1,
                    Err(e) => panic!("{flood}: {e:?}"),
                }
            }
            stop.store(true, Ordering::Relaxed);
            let sent = flooder.join().unwrap();
            // Where the gateway's CPU went meanwhile, by thread: the profile
            // that explains what a flood costs.
            let (in_loop, ticks) = ticks_since(gateway.0.id(), &ticks_before);
            loop_ticks[k] += in_loop;
            eprintln!(
                "{flood}: {sent} sent by the peer, {timeouts} of 200 steps timed out; gateway CPU ticks: {ticks:?}"
            );
            assert!(sent > 1000, "{flood}: the flood was {sent} payloads");
            timed_out[k] += timeouts;
        }
    }
    // Unrelated key, snapshot key, foreign session.
    eprintln!("timeouts of 600 steps: {timed_out:?}; the gateway's own loop, CPU ticks: {loop_ticks:?}");
    // Garbage is refused in zenoh's receiving thread, without a lock or a
    // wake-up: the gateway's own loop works no harder than under the same
    // flood on a key it does not read (the ratio of CPU ticks, one run).
    // What the host still loses to the flood is zenoh's receiving and
    // decoding every put on the key, which the control does not cause
    // (zenoh sends no put nobody subscribes to): docs/REMOTE.md, "A
    // flooding peer", with the numbers.
    assert!(
        loop_ticks[1] <= 2 * loop_ticks[0].max(1),
        "the gateway's loop: {} CPU ticks under garbage on its key, {} under the control",
        loop_ticks[1],
        loop_ticks[0]
    );
    // Another session's snapshots are served in turn with the host's: they
    // cost it some steps, never most.
    assert!(timed_out[2] < 300, "another session's snapshots: {} of 600 timed out", timed_out[2]);
    // A payload far larger than a snapshot of the service's capacity: zenoh
    // drops it before assembling it, and the gateway's memory stays.
    let before = rss_kb(gateway.0.id());
    let publisher = peer.declare_publisher(snapshot_key).wait().unwrap();
    for _ in 0..3 {
        publisher.put(vec![0u8; 64 << 20]).wait().unwrap();
    }
    std::thread::sleep(Duration::from_millis(500));
    header.sequence += 1;
    assert!(client.step(&header, &agents, Instant::now() + Duration::from_secs(2)).is_ok(), "served after it");
    let after = rss_kb(gateway.0.id());
    eprintln!("the gateway's RSS: {before} kB before three 64 MiB payloads, {after} kB after");
    assert!(after < before + 32 * 1024, "RSS {before} -> {after} kB");
    drop((publisher, peer, client, gateway));
    assert!(service.stop().success());
}
