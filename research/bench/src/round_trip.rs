//! `mrldm bench`: the round trip a host sees, host publish to response
//! received, for several agent counts, beside a raw iceoryx2 ping-pong with
//! the same payloads (a service that runs no model), in the same run.

use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use serde::Serialize;

use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{StepError, WaitMode};

use crate::synthetic::SyntheticScene;

/// Percentiles of a latency distribution, ns, and deadline misses.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Percentiles {
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// 99.99th percentile.
    pub p9999_ns: u64,
    /// Largest.
    pub max_ns: u64,
    /// Steps whose round trip exceeded the deadline, or that timed out.
    pub deadline_misses: u64,
}

impl Percentiles {
    fn of(h: &Histogram<u64>, misses: u64) -> Self {
        let q = |x| h.value_at_quantile(x);
        Self {
            p50_ns: q(0.5),
            p90_ns: q(0.9),
            p99_ns: q(0.99),
            p999_ns: q(0.999),
            p9999_ns: q(0.9999),
            max_ns: h.max(),
            deadline_misses: misses,
        }
    }
}

/// One agent count in one mode.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRun {
    /// Agents per snapshot.
    pub agents: usize,
    /// Controlled agents (commands per response).
    pub controlled: usize,
    /// The wait mode of both sides.
    pub mode: String,
    /// Measured steps (after the warm-up).
    pub steps: u64,
    /// Round trip through `mrldm serve`.
    pub service: Percentiles,
    /// Round trip through the raw ping-pong (`serve --echo`).
    pub raw: Percentiles,
    /// The service's own compute time, median, ns.
    pub compute_p50_ns: u64,
    /// The service's own compute time, 99th percentile, ns.
    pub compute_p99_ns: u64,
    /// Lags that took a decision, per step, mean.
    pub lags_per_step: f64,
}

/// The machine a benchmark ran on.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// CPU model, from /proc/cpuinfo.
    pub cpu: String,
    /// Logical cores available to this process.
    pub cores: usize,
    /// Kernel release.
    pub kernel: String,
    /// mrldm version.
    pub mrldm: String,
    /// iceoryx2 version.
    pub iceoryx2: String,
}

impl Machine {
    /// Reads the machine's description.
    pub fn detect() -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let kernel =
            std::fs::read_to_string("/proc/sys/kernel/osrelease").map(|s| s.trim().to_string()).unwrap_or_default();
        Self {
            cpu,
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            kernel,
            mrldm: env!("CARGO_PKG_VERSION").into(),
            iceoryx2: mrldm_shm::ICEORYX2_VERSION.into(),
        }
    }
}

/// What one measurement loop saw.
#[derive(Debug)]
pub struct Measured {
    /// Round trips, ns.
    pub round_trip: Histogram<u64>,
    /// The service's compute times, ns.
    pub compute: Histogram<u64>,
    /// Deadline misses.
    pub misses: u64,
    /// Lags per step, mean.
    pub lags_per_step: f64,
}

/// Why a benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Connecting failed.
    #[error(transparent)]
    Ipc(#[from] mrldm_shm::IpcError),
    /// The service disappeared.
    #[error("the service under {0:?} is gone")]
    ServiceGone(String),
    /// The transport failed.
    #[error("{0}")]
    Step(StepError),
}

pub use mrldm_shm::latency_histogram;

/// Drives `warmup + steps` steps of an `agents` scene against the service
/// under `prefix`; `tick` is called every 1000 steps (outside the timing).
pub fn measure(
    prefix: &str,
    agents: usize,
    warmup: u64,
    steps: u64,
    wait: WaitMode,
    deadline: Duration,
    mut tick: impl FnMut(u64),
) -> Result<Measured, BenchError> {
    let mut scene = SyntheticScene::new(agents);
    let options = ClientOptions { max_agents: agents, wait, ..ClientOptions::default() };
    let mut client = HostClient::connect(prefix, options)?;
    client.wait_for_service(Duration::from_secs(20)).map_err(|_| BenchError::ServiceGone(prefix.into()))?;
    let mut round_trip = latency_histogram();
    let mut compute = latency_histogram();
    let mut lags = 0u64;
    let mut answered = 0u64;
    let mut misses = 0;
    for k in 0..warmup + steps {
        scene.advance();
        let start = Instant::now();
        let result = client.step(&scene.header, &scene.agents, start + deadline);
        let elapsed = start.elapsed();
        let measuring = k >= warmup;
        match result {
            Ok(r) => {
                if measuring {
                    let _ = round_trip.record(elapsed.as_nanos().max(1) as u64);
                    let _ = compute.record(r.header().compute_ns.max(1));
                    lags += r
                        .agents()
                        .iter()
                        .filter(|c| c.decision_kind().is_some_and(|d| d != mrldm_wire::Decision::None))
                        .count() as u64;
                    answered += 1;
                    if elapsed > deadline {
                        misses += 1;
                    }
                }
            }
            Err(StepError::Timeout) => {
                if measuring {
                    misses += 1;
                    let _ = round_trip.record(elapsed.as_nanos().max(1) as u64);
                }
            }
            Err(StepError::ServiceGone) => return Err(BenchError::ServiceGone(prefix.into())),
            Err(e) => return Err(BenchError::Step(e)),
        }
        if k % 1000 == 999 {
            tick(1000);
        }
    }
    Ok(Measured { round_trip, compute, misses, lags_per_step: lags as f64 / answered.max(1) as f64 })
}

impl BenchRun {
    /// Combines a service and a raw measurement.
    pub fn new(agents: usize, mode: WaitMode, steps: u64, service: &Measured, raw: &Measured) -> Self {
        let scene = SyntheticScene::new(agents);
        Self {
            agents,
            controlled: scene
                .agents
                .iter()
                .filter(|a| a.flags & mrldm_wire::AgentFlags::CONTROLLED.bits() != 0)
                .count(),
            mode: mode.name().into(),
            steps,
            service: Percentiles::of(&service.round_trip, service.misses),
            raw: Percentiles::of(&raw.round_trip, raw.misses),
            compute_p50_ns: service.compute.value_at_quantile(0.5),
            compute_p99_ns: service.compute.value_at_quantile(0.99),
            lags_per_step: service.lags_per_step,
        }
    }
}
