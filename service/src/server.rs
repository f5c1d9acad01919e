//! The service loop over iceoryx2: wait for a snapshot, step, respond; clean
//! up after crashed peers; log; stop cleanly on request.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use mrldm_shm::channels;
use mrldm_shm::{EndpointOptions, LengthBeyondMapping, ServiceEndpoint};
use mrldm_wire::{
    AgentCommand, AgentState, AgentStatus, ResponseHeader, SnapshotHeader, SnapshotStatus, TransportError,
};
use tracing::{info, warn};

use crate::{RateLimit, ServiceConfig, Stepper};
use mrldm_engine::StepFaults;
use mrldm_wire::AGENT_STATUS_COUNT;

/// How often the housekeeping thread looks for dead nodes (crashed peers).
const CLEANUP_INTERVAL: Duration = Duration::from_millis(250);
/// How often, at most, an idle loop looks for SIGINT / SIGTERM.
const SIGNAL_CHECK_INTERVAL: Duration = Duration::from_millis(1);
/// How long an event-mode wait sleeps before looking at the stop flag.
const EVENT_WAIT: Duration = Duration::from_millis(50);
/// At most one fault log line per kind per this interval.
pub(crate) const FAULT_LOG_INTERVAL: Duration = Duration::from_secs(1);

/// Why the service stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Connecting to or using iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] mrldm_shm::IpcError),
    /// A port or the housekeeping thread could not be created.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A profile was refused.
    #[error(transparent)]
    Profile(#[from] mrldm_model::profile::ProfileError),
    /// The recording could not be started.
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    /// The configuration could not be written into the recording.
    #[error(transparent)]
    Config(#[from] crate::ConfigError),
    /// The worker threads could not be started.
    #[error("starting {threads} worker threads: {source}")]
    Threads {
        /// How many were asked for.
        threads: usize,
        /// The system's refusal.
        source: std::io::Error,
    },
}

/// What a service run did, reported when it stops.
#[derive(Debug, Clone, Default)]
pub struct ServeSummary {
    /// Snapshots answered.
    pub steps: u64,
    /// Snapshots skipped because a newer one was already waiting.
    pub skipped: u64,
    /// Dead nodes (crashed peers) cleaned up.
    pub dead_nodes_cleaned: u64,
    /// Whether the prefix was left without any iceoryx2 file.
    pub prefix_released: bool,
}

/// Notices several hosts on one prefix: sessions that alternate (A, B, A)
/// rather than one replacing the other.
#[derive(Default)]
struct SessionWatch {
    current: Option<u64>,
    previous: Option<u64>,
    warning: RateLimit,
}

impl SessionWatch {
    /// Sees a snapshot of `session`; true (at most once per interval) when
    /// an earlier session came back.
    fn several(&mut self, session: u64) -> bool {
        if self.current == Some(session) {
            return false;
        }
        let came_back = self.previous == Some(session);
        self.previous = self.current.replace(session);
        came_back && self.warning.ready()
    }

    /// [`Self::several`], warning when it is true.
    fn check(&mut self, session: u64, prefix: &str) {
        if self.several(session) {
            warn!(
                prefix,
                "several hosts are using this prefix: their sessions alternate, and each one resets the other's \
                 agents; give each host its own prefix"
            );
        }
    }
}

/// Fault counters and their rate-limited logging.
#[derive(Default)]
struct FaultLog {
    total: StepFaults,
    pending: StepFaults,
    last_logged: Option<Instant>,
}

impl FaultLog {
    fn add(&mut self, f: &StepFaults) {
        for (t, p, x) in zip3(&mut self.total.agents, &mut self.pending.agents, &f.agents) {
            *t += x;
            *p += x;
        }
        self.total.snapshot |= f.snapshot;
        self.pending.snapshot |= f.snapshot;
        if f.road.is_some() {
            self.pending.road = f.road;
        }
        if f.snapshot != 0 {
            self.flush(false);
        }
    }

    /// Logs what accumulated, unless a line was logged within the interval.
    fn flush(&mut self, force: bool) {
        let any = self.pending.snapshot != 0 || self.pending.agents[1..].iter().any(|&x| x > 0);
        if !any || (!force && self.last_logged.is_some_and(|t| t.elapsed() < FAULT_LOG_INTERVAL)) {
            return;
        }
        let snapshot: Vec<&str> = SnapshotStatus::from_bits_retain(self.pending.snapshot).names().collect();
        let agents: Vec<String> = (1..AGENT_STATUS_COUNT)
            .filter(|&i| self.pending.agents[i] > 0)
            .filter_map(|i| {
                Some(format!("{}={}", AgentStatus::try_from(i as u32).ok()?.name(), self.pending.agents[i]))
            })
            .collect();
        match self.pending.road {
            Some(road) => warn!(
                snapshot = %snapshot.join(","),
                agents = %agents.join(","),
                road = %road,
                "bad input answered with fallbacks"
            ),
            None => {
                warn!(snapshot = %snapshot.join(","), agents = %agents.join(","), "bad input answered with fallbacks")
            }
        }
        self.pending = StepFaults::default();
        self.last_logged = Some(Instant::now());
    }
}

fn zip3<'a>(
    a: &'a mut [u32; AGENT_STATUS_COUNT],
    b: &'a mut [u32; AGENT_STATUS_COUNT],
    c: &'a [u32; AGENT_STATUS_COUNT],
) -> impl Iterator<Item = (&'a mut u32, &'a mut u32, u32)> {
    a.iter_mut().zip(b.iter_mut()).zip(c.iter()).map(|((a, b), c)| (a, b, *c))
}

/// Cleans up after crashed peers on its own thread and node, so that
/// listing nodes on disk never delays a response.
struct Housekeeping {
    done: std::sync::Arc<AtomicBool>,
    thread: std::thread::JoinHandle<u64>,
}

impl Housekeeping {
    fn start(prefix: &str) -> Result<Self, ServeError> {
        let done = std::sync::Arc::new(AtomicBool::new(false));
        let prefix = prefix.to_string();
        let flag = std::sync::Arc::clone(&done);
        // The node is created on the thread that uses it.
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("mrldm-housekeeping".into())
            .spawn(move || {
                let node = match channels::node(&prefix, "mrldm-serve-housekeeping") {
                    Ok(n) => {
                        let _ = ready_tx.send(Ok(()));
                        n
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return 0;
                    }
                };
                let mut cleaned_total = 0;
                while !flag.load(Ordering::Relaxed) {
                    let cleaned = channels::cleanup_dead_nodes(&node);
                    if cleaned > 0 {
                        cleaned_total += cleaned;
                        info!(cleaned, "a peer died: removed its stale resources; ready for the next host");
                    }
                    std::thread::sleep(CLEANUP_INTERVAL);
                }
                cleaned_total
            })
            .map_err(TransportError::while_("starting the housekeeping thread"))?;
        ready_rx.recv().map_err(TransportError::while_("waiting for the housekeeping thread to start"))??;
        Ok(Self { done, thread })
    }

    /// Stops the thread; returns how many dead nodes it cleaned.
    fn stop(self) -> u64 {
        self.done.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or(0)
    }
}

/// How one run of the service is started, beside its configuration: the
/// command line's switches, none of them a configuration-file field.
#[derive(Debug, Clone, Default)]
pub struct ServeOptions {
    /// Benchmark baseline: answer with zeroed commands, run no model
    /// (`mrldm serve --echo`).
    pub echo: bool,
    /// Start even when another service answers under the prefix
    /// (`mrldm serve --force`).
    pub force: bool,
    /// Record every answered step to this file (`mrldm serve --record`).
    pub record: Option<std::path::PathBuf>,
    /// What the recorder does when its writer falls behind.
    pub record_mode: crate::record::RecordMode,
    /// Threads that decide a large snapshot's agents, the service's own
    /// included (`mrldm serve --threads`; 1: the service's thread alone).
    pub threads: usize,
}

/// Runs the service until `stop` is set or SIGINT / SIGTERM arrives. Cleans
/// up stale resources of an earlier crashed service under the same prefix
/// first, and releases the prefix's shared memory when it stops.
pub fn serve(config: &ServiceConfig, options: &ServeOptions, stop: &AtomicBool) -> Result<ServeSummary, ServeError> {
    let run = options;
    let mut summary = ServeSummary::default();
    {
        let (mut endpoint, mut stepper) = open(config, run, &mut summary)?;

        let housekeeping = Housekeeping::start(&config.prefix)?;
        let mut recorder = start_recording(config, run)?;
        let mut stats = Statistics::new();

        let mut last_signal_check = Instant::now();
        let mut transport_warning = RateLimit::default();
        let mut length_warning = RateLimit::default();
        let mut hosts = SessionWatch::default();
        while !stop.load(Ordering::Relaxed) {
            if last_signal_check.elapsed() >= SIGNAL_CHECK_INTERVAL {
                last_signal_check = Instant::now();
                if mrldm_shm::signals::termination_requested() {
                    info!("termination requested");
                    break;
                }
            }
            // The newest waiting snapshot; older ones were given up by their host.
            let received = endpoint.receive_latest();
            summary.skipped += received.skipped;
            if let Some(e) = received.error {
                if transport_warning.ready() {
                    warn!(error = %e, "receiving a snapshot failed");
                }
            }
            if received.unreadable > 0 && length_warning.ready() {
                warn!("a snapshot sample lies outside its host's shared memory: dropped unanswered");
            }
            if let Some(snapshot) = received.snapshot {
                let started = Instant::now();
                let input = snapshot.header();
                hosts.check(input.session, &config.prefix);
                let (mut header, commands, step_faults) =
                    answer(&mut stepper, run.echo, input, snapshot.agents(), &mut length_warning);
                header.compute_ns = started.elapsed().as_nanos() as u64;
                if let Err(e) = endpoint.respond(&header, commands) {
                    if transport_warning.ready() {
                        warn!(error = %e, "sending a response failed");
                    }
                }
                // After the answer: a writer that is behind delays the next
                // step, not this one.
                if let (Some(r), Ok(agents)) = (recorder.as_mut(), snapshot.agents()) {
                    r.record(input, agents, &header, commands, stop);
                }
                drop(snapshot);
                summary.steps += 1;
                stats.answered(header.compute_ns, &step_faults);
                continue;
            }

            // Idle: housekeeping, then wait as configured.
            let recorded = || recorder.as_ref().map(|r| r.stats()).unwrap_or_default();
            stats.idle(config.log_interval, summary.steps, stepper.tracked_agents(), recorded);
            // A notification, a signal or the timeout: the loop looks at the
            // stop flags and the snapshots either way.
            if let Err(e) = endpoint.wait(EVENT_WAIT) {
                if transport_warning.ready() {
                    warn!(error = %e, "waiting for a snapshot failed");
                }
                std::thread::sleep(EVENT_WAIT);
            }
        }
        stats.stopping(&summary);
        summary.dead_nodes_cleaned += housekeeping.stop();
        if let Some(r) = recorder.take() {
            finish_recording(r);
        }
        endpoint.cleanup_dead_nodes();
        // Ports, services and the node are dropped here, in that order.
        drop(endpoint);
    }
    summary.prefix_released = channels::release_prefix(&config.prefix)?;
    if summary.prefix_released {
        info!(prefix = %config.prefix, "released the prefix's shared memory");
    } else {
        info!(prefix = %config.prefix, "other processes still use the prefix; left its shared memory to them");
    }
    Ok(summary)
}

/// The endpoint, opened (which removes what crashed processes, an earlier
/// service or a host, left under the prefix), and the stepper.
fn open(
    config: &ServiceConfig,
    run: &ServeOptions,
    summary: &mut ServeSummary,
) -> Result<(ServiceEndpoint, Stepper), ServeError> {
    let options = EndpointOptions {
        capacity: config.capacity,
        wait: config.wait_mode,
        hybrid_spin: config.hybrid_spin,
        force: run.force,
    };
    let (endpoint, cleaned) = ServiceEndpoint::open(&config.prefix, options)?;
    if cleaned > 0 {
        info!(cleaned, "removed stale resources of crashed processes under this prefix");
    }
    summary.dead_nodes_cleaned += cleaned;
    let mut stepper = Stepper::new(config.capacity, &config.profiles, config.seed)?;
    stepper.set_threads(run.threads).map_err(|source| ServeError::Threads { threads: run.threads, source })?;
    let names: Vec<&str> = config.profiles.iter().map(|s| s.name.as_str()).collect();
    info!(
        prefix = %config.prefix,
        capacity = config.capacity,
        wait_mode = %config.wait_mode,
        profiles = %names.join(","),
        seed = config.seed,
        threads = stepper.threads(),
        echo = run.echo,
        "mrldm serve ready"
    );
    Ok((endpoint, stepper))
}

/// The stepper's answer to one snapshot: echoed, stepped, or refused
/// unread when its agent count lies past the host's shared memory (and then
/// not recorded: there are no agents to record).
fn answer<'s>(
    stepper: &'s mut Stepper,
    echo: bool,
    input: &SnapshotHeader,
    agents: Result<&[AgentState], LengthBeyondMapping>,
    length_warning: &mut RateLimit,
) -> (ResponseHeader, &'s [AgentCommand], StepFaults) {
    match agents {
        Ok(agents) if echo => stepper.echo(input, agents),
        Ok(agents) => stepper.step(input, agents),
        Err(lie) => {
            if length_warning.ready() {
                warn!(session = input.session, sequence = input.sequence, "{lie}: refused (INVALID_LENGTH)");
            }
            stepper.refuse(input, SnapshotStatus::INVALID_LENGTH)
        }
    }
}

/// The recorder `options` ask for, started.
fn start_recording(
    config: &ServiceConfig,
    options: &ServeOptions,
) -> Result<Option<crate::record::Recorder>, ServeError> {
    let Some(path) = &options.record else { return Ok(None) };
    let header = crate::record::RecordHeader {
        magic: crate::record::MAGIC,
        format_version: crate::record::FORMAT_VERSION,
        mrldm_version: env!("CARGO_PKG_VERSION").into(),
        iceoryx2_version: mrldm_shm::ICEORYX2_VERSION.into(),
        config_toml: config.to_toml()?,
        seed: config.seed,
        echo: options.echo,
        lossy: false,
    };
    info!(file = %path.display(), mode = ?options.record_mode, "recording every answered step");
    Ok(Some(crate::record::Recorder::start(path, header, config.capacity, options.record_mode)?))
}

/// Stops the recorder and logs what it wrote.
fn finish_recording(recorder: crate::record::Recorder) {
    match recorder.finish() {
        Ok(st) if st.unwritten > 0 => warn!(
            written = st.written,
            unwritten = st.unwritten,
            dropped = st.dropped,
            "recording stopped: the writer did not finish within {} s (a stalled disk or pipe); the \
             unwritten steps and the end marker are not in the file, replay reads what is there",
            crate::record::FINISH_TIMEOUT.as_secs()
        ),
        Ok(st) => info!(
            written = st.written,
            dropped = st.dropped,
            waits = st.waits,
            waited_ms = st.waited.as_secs_f64() * 1e3,
            longest_wait_us = st.longest_wait.as_secs_f64() * 1e6,
            buffers = st.buffers,
            buffer_mib = st.buffer_bytes as f64 / (1 << 20) as f64,
            "recording finished"
        ),
        Err(e) => warn!(error = %e, "recording failed"),
    }
}

/// What the server loop counts between its log lines: compute times and
/// faults.
struct Statistics {
    compute: hdrhistogram::Histogram<u64>,
    faults: FaultLog,
    last_flush: Instant,
    last_stats: Instant,
    steps_since_stats: u64,
}

impl Statistics {
    fn new() -> Self {
        let now = Instant::now();
        Self {
            compute: crate::latency_histogram(),
            faults: FaultLog::default(),
            last_flush: now,
            last_stats: now,
            steps_since_stats: 0,
        }
    }

    /// One answered step.
    fn answered(&mut self, compute_ns: u64, faults: &StepFaults) {
        let _ = self.compute.record(compute_ns.max(1));
        self.steps_since_stats += 1;
        self.faults.add(faults);
    }

    /// Between snapshots: the faults flushed and the statistics logged when
    /// their intervals have passed (`recorded` asked only then).
    fn idle(
        &mut self,
        log_interval: Duration,
        steps: u64,
        tracked_agents: usize,
        recorded: impl FnOnce() -> crate::record::RecordStats,
    ) {
        let now = Instant::now();
        if now - self.last_flush >= FAULT_LOG_INTERVAL {
            self.last_flush = now;
            self.faults.flush(false);
        }
        if now - self.last_stats >= log_interval {
            let recorded = recorded();
            let compute = &self.compute;
            info!(
                steps,
                steps_in_interval = self.steps_since_stats,
                compute_p50_us = compute.value_at_quantile(0.5) as f64 / 1e3,
                compute_p99_us = compute.value_at_quantile(0.99) as f64 / 1e3,
                compute_max_us = compute.max() as f64 / 1e3,
                tracked_agents,
                faults = self.faults.total.agents[1..].iter().sum::<u32>(),
                snapshot_faults = self.faults.total.snapshot,
                record_waits = recorded.waits,
                record_waited_ms = recorded.waited.as_secs_f64() * 1e3,
                record_dropped = recorded.dropped,
                "statistics"
            );
            self.last_stats = now;
            self.steps_since_stats = 0;
        }
    }

    /// The last fault line and the summary, as the service stops.
    fn stopping(&mut self, summary: &ServeSummary) {
        self.faults.flush(true);
        let total = &self.faults.total;
        info!(
            steps = summary.steps,
            skipped = summary.skipped,
            compute_p99_us = self.compute.value_at_quantile(0.99) as f64 / 1e3,
            non_ok_agents = total.agents[1..].iter().sum::<u32>(),
            fallbacks = total.agents[AgentStatus::Fallback.code() as usize],
            over_capacity = total.snapshot & SnapshotStatus::OVER_CAPACITY.bits() != 0,
            "stopping"
        );
    }
}
