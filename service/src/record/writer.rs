//! The recorder: a thread of its own that writes each answered step, with
//! backpressure or drops past its memory budget.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::{unbounded, Receiver, RecvTimeoutError, Sender};
use tracing::warn;

use mrldm_wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader};

use super::*;
use crate::RateLimit;

/// Memory the buffers of steps waiting for the disk may take before the
/// service waits for the writer (or, lossy, drops steps), bytes.
pub const DEFAULT_BUDGET_BYTES: usize = 256 << 20;
/// Buffers allocated up front, for `capacity` agents each, within a quarter
/// of the budget (more are added as needed, each sized to its step).
const INITIAL_BUFFERS: usize = 64;
/// How long one wait for the writer lasts before the recorder looks at the
/// stop request again.
const WAIT_SLICE: Duration = Duration::from_millis(50);
/// How long stopping waits for the writer to write what is queued.
pub const FINISH_TIMEOUT: Duration = Duration::from_secs(5);
/// How often the recorder says that the writer holds the service back.
const BEHIND_LOG_INTERVAL: Duration = Duration::from_secs(5);

/// Starts a recording file: magic, version, the framed header.
fn write_start(path: &Path, header: &RecordHeader, scratch: &mut Vec<u8>) -> Result<BufWriter<File>, RecordError> {
    let mut out = BufWriter::new(File::create(path).map_err(io_error(path))?);
    out.write_all(&MAGIC).and_then(|()| out.write_all(&FORMAT_VERSION.to_le_bytes())).map_err(io_error(path))?;
    write_frame(&mut out, header, scratch, path)?;
    Ok(out)
}

/// What a recorder did, reported when it finishes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordStats {
    /// Steps written.
    pub written: u64,
    /// Steps dropped (lossy mode only).
    pub dropped: u64,
    /// Times the service waited for the writer (lossless mode).
    pub waits: u64,
    /// Their total, and the longest.
    pub waited: Duration,
    /// The longest single wait.
    pub longest_wait: Duration,
    /// Buffers allocated at the peak.
    pub buffers: usize,
    /// The bytes those buffers hold room for, at the peak (the budget's
    /// measure).
    pub buffer_bytes: usize,
    /// Steps handed to the writer that it had not written when stopping
    /// gave up on it after [`FINISH_TIMEOUT`]; the file then also lacks its
    /// end marker. 0 when the writer finished.
    pub unwritten: u64,
}

/// The service side: hands records to the writer thread.
pub struct Recorder {
    filled: Option<Sender<Entry>>,
    free: Receiver<Box<Record>>,
    mode: RecordMode,
    budget_bytes: usize,
    stats: RecordStats,
    next_step: u64,
    /// Steps the writer has written, as it goes.
    written: Arc<AtomicU64>,
    /// Waits since the last back-pressure message: how many, how long in all.
    behind: (u64, Duration),
    /// Paces the back-pressure message.
    behind_log: RateLimit,
    thread: Option<std::thread::JoinHandle<Result<u64, RecordError>>>,
}

fn buffer(agents: usize, commands: usize) -> Box<Record> {
    Box::new(Record { agents: Vec::with_capacity(agents), commands: Vec::with_capacity(commands), ..Record::default() })
}

/// The bytes a buffer holds room for.
fn room(r: &Record) -> usize {
    r.agents.capacity() * size_of::<AgentState>() + r.commands.capacity() * size_of::<AgentCommand>()
}

impl Recorder {
    /// Creates `path`, writes the header, and starts the writer thread.
    /// Buffers for `capacity` agents are allocated up front and recycled;
    /// more are added, within the mode's budget, when the writer falls behind.
    pub fn start(
        path: &Path,
        mut header: RecordHeader,
        capacity: usize,
        mode: RecordMode,
    ) -> Result<Self, RecordError> {
        header.lossy = matches!(mode, RecordMode::Lossy { .. });
        let mut scratch = Vec::new();
        let mut out = write_start(path, &header, &mut scratch)?;
        let (filled_tx, filled_rx) = unbounded::<Entry>();
        let (free_tx, free_rx) = unbounded::<Box<Record>>();
        let (RecordMode::Lossless { budget_bytes } | RecordMode::Lossy { budget_bytes }) = mode;
        let per_buffer = capacity.max(1) * (size_of::<AgentState>() + size_of::<AgentCommand>());
        // Full-capacity buffers up front when a few fit in a quarter of the
        // budget; else two empty ones, which grow to their steps' size.
        let initial = INITIAL_BUFFERS.min(budget_bytes / 4 / per_buffer).max(2);
        let size = if initial * per_buffer <= budget_bytes / 4 { capacity } else { 0 };
        let mut buffer_bytes = 0;
        for _ in 0..initial {
            let b = buffer(size, size);
            buffer_bytes += room(&b);
            let _ = free_tx.send(b);
        }
        let name = path.to_path_buf();
        let written = Arc::new(AtomicU64::new(0));
        let written_by_thread = Arc::clone(&written);
        let thread = std::thread::Builder::new()
            .name("mrldm-recorder".into())
            .spawn(move || {
                for entry in filled_rx {
                    write_frame(&mut out, &entry, &mut scratch, &name)?;
                    if let Entry::Step(r) = entry {
                        written_by_thread.fetch_add(1, Ordering::Relaxed);
                        let _ = free_tx.send(r);
                    }
                }
                out.flush().map_err(io_error(&name))?;
                Ok(written_by_thread.load(Ordering::Relaxed))
            })
            .map_err(io_error(path))?;
        Ok(Self {
            filled: Some(filled_tx),
            free: free_rx,
            mode,
            budget_bytes,
            stats: RecordStats { buffers: initial, buffer_bytes, ..RecordStats::default() },
            next_step: 0,
            written,
            behind: (0, Duration::ZERO),
            behind_log: RateLimit::every(BEHIND_LOG_INTERVAL),
            thread: Some(thread),
        })
    }

    /// Queues one answered step. Allocation-free while buffers recycle; when
    /// none is free it allocates one for this step's size within the budget,
    /// and past the budget it waits for the writer (lossless) or drops the
    /// step (lossy). A wait ends when a buffer comes back, or with the step
    /// dropped when `stop` is set or termination is requested (SIGINT,
    /// SIGTERM).
    pub fn record(
        &mut self,
        snapshot: &SnapshotHeader,
        agents: &[AgentState],
        response: &ResponseHeader,
        commands: &[AgentCommand],
        stop: &AtomicBool,
    ) {
        let step = self.next_step;
        self.next_step += 1;
        let need = size_of_val(agents) + size_of_val(commands);
        let r = match self.free.try_recv() {
            Ok(r) => Some(r),
            Err(_) if self.stats.buffer_bytes + need <= self.budget_bytes || self.stats.buffers < 2 => {
                let b = buffer(agents.len(), commands.len());
                self.stats.buffers += 1;
                self.stats.buffer_bytes += room(&b);
                Some(b)
            }
            Err(_) => match self.mode {
                RecordMode::Lossy { .. } => None,
                RecordMode::Lossless { .. } => self.wait_for_writer(stop),
            },
        };
        let (Some(mut r), Some(filled)) = (r, self.filled.as_ref()) else {
            self.stats.dropped += 1;
            return;
        };
        let before = room(&r);
        r.step = step;
        r.snapshot = *snapshot;
        r.agents.clear();
        r.agents.extend_from_slice(agents);
        r.response = *response;
        r.commands.clear();
        r.commands.extend_from_slice(commands);
        // A recycled buffer grows to a larger step once.
        self.stats.buffer_bytes += room(&r) - before;
        if filled.send(Entry::Step(r)).is_err() {
            self.stats.dropped += 1;
        }
    }

    /// Waits for the writer to hand a buffer back (lossless, budget used
    /// up), saying so every [`BEHIND_LOG_INTERVAL`] at most; `None` when a
    /// stop came first or the writer is gone.
    fn wait_for_writer(&mut self, stop: &AtomicBool) -> Option<Box<Record>> {
        let started = Instant::now();
        let r = loop {
            match self.free.recv_timeout(WAIT_SLICE) {
                Ok(r) => break Some(r),
                Err(RecvTimeoutError::Disconnected) => break None,
                Err(RecvTimeoutError::Timeout) => {
                    if stop.load(Ordering::Relaxed) || mrldm_shm::signals::termination_requested() {
                        break None;
                    }
                }
            }
        };
        let waited = started.elapsed();
        self.stats.waits += 1;
        self.stats.waited += waited;
        self.stats.longest_wait = self.stats.longest_wait.max(waited);
        let (waits, total) = &mut self.behind;
        *waits += 1;
        *total += waited;
        if self.behind_log.ready() {
            warn!(
                waits = *waits,
                waited_ms = total.as_secs_f64() * 1e3,
                buffer_mib = self.stats.buffer_bytes as f64 / (1 << 20) as f64,
                "recording: the writer is behind (a slow disk or pipe) and the buffer is full, so the service \
                 waits for it between steps; record to a faster disk, raise --record-buffer-mib, or use \
                 --record-lossy"
            );
            self.behind = (0, Duration::ZERO);
        }
        r
    }

    /// What the recorder has done so far.
    pub fn stats(&self) -> RecordStats {
        RecordStats { written: self.written.load(Ordering::Relaxed), ..self.stats }
    }

    /// Writes the end marker and finishes the file; returns what happened.
    /// Waits at most [`FINISH_TIMEOUT`] for the writer: a writer stuck on a
    /// stalled disk or pipe is left behind (the process's exit ends it), and
    /// [`RecordStats::unwritten`] counts the steps it had not written.
    pub fn finish(mut self) -> Result<RecordStats, RecordError> {
        if let Some(filled) = self.filled.take() {
            let _ = filled.send(Entry::End { steps: self.next_step, dropped: self.stats.dropped });
        }
        let handed = self.next_step - self.stats.dropped;
        let Some(thread) = self.thread.take() else { return Ok(self.stats()) };
        let deadline = Instant::now() + FINISH_TIMEOUT;
        while !thread.is_finished() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        if !thread.is_finished() {
            let written = self.written.load(Ordering::Relaxed);
            return Ok(RecordStats { written, unwritten: handed.saturating_sub(written), ..self.stats });
        }
        let written = thread.join().unwrap_or(Ok(0))?;
        Ok(RecordStats { written, ..self.stats })
    }
}

/// Writes a whole recording at once, with its end marker (for tools and
/// tests; the service streams through [`Recorder`]).
pub fn write(path: &Path, header: &RecordHeader, records: &[Record]) -> Result<(), RecordError> {
    let mut scratch = Vec::new();
    let mut out = write_start(path, header, &mut scratch)?;
    for r in records {
        write_frame(&mut out, &Entry::Step(Box::new(r.clone())), &mut scratch, path)?;
    }
    let end = Entry::End { steps: records.last().map_or(0, |r| r.step + 1), dropped: 0 };
    write_frame(&mut out, &end, &mut scratch, path)?;
    out.flush().map_err(io_error(path))
}
