//! Session recording and replay: every answered snapshot and its response,
//! written by a thread of its own, read back to re-run the service logic bit
//! for bit.
//!
//! By default a recording loses nothing: when the writer falls behind, the
//! pool of buffers grows up to a memory budget (counted in the bytes the
//! buffers hold, each sized to its step), and past it the service waits for
//! the writer after answering a step (backpressure: the next step starts
//! late; the waits are logged as they happen, every 5 s at most, counted in
//! the statistics and reported). A stop request ends a wait at once, and
//! stopping waits at most [`FINISH_TIMEOUT`] for the writer, then says what
//! it could not write. A lossy mode drops steps instead of waiting, and
//! counts them. Each step carries its index, so a replay names
//! exactly which steps a lossy recording is missing.
//!
//! File: [`MAGIC`] and [`FORMAT_VERSION`] (a little-endian u32), then
//! frames: the [`RecordHeader`], one [`Entry::Step`] per answered snapshot,
//! and an [`Entry::End`] when the service stopped cleanly. A frame is its
//! payload's length (u32), the length's complement (u32), the payload's
//! CRC-32 (u32), all little-endian, and the bincode payload: damage
//! anywhere in a frame is named as damage, and a last frame cut short (a
//! service killed mid-write) is told apart as a torn tail. [`Reader`] reads
//! a recording one step at a time, so replay runs in constant memory.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::{unbounded, Receiver, RecvTimeoutError, Sender};
use serde::{Deserialize, Serialize};
use tracing::warn;

use mrldm_ipc::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader};

use crate::{RateLimit, ServiceConfig, Stepper};

/// Identifies a recording.
pub const MAGIC: [u8; 8] = *b"MRLDMREC";
/// Version of the recording format (2: step indices and an end marker; 3:
/// framed entries with checksums; 4: the same frames, from a service whose
/// lags draw from a counter-based generator, so a replay of an older
/// recording would not match).
pub const FORMAT_VERSION: u32 = 4;
/// A frame's length, complement and checksum, bytes.
const FRAME_HEADER: usize = 12;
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

/// Largest header or record read back, bytes: a damaged length field fails
/// cleanly instead of allocating without bound.
const LIMIT: u64 = 256 << 20;

fn codec() -> impl bincode::Options {
    use bincode::Options;
    bincode::DefaultOptions::new().with_fixint_encoding().allow_trailing_bytes().with_limit(LIMIT)
}

/// What a recording starts with.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordHeader {
    /// [`MAGIC`].
    pub magic: [u8; 8],
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// The recording service's version.
    pub mrldm_version: String,
    /// Its iceoryx2 version.
    pub iceoryx2_version: String,
    /// Its configuration (TOML, command-line overrides applied).
    pub config_toml: String,
    /// Its seed.
    pub seed: u64,
    /// Whether it ran as the benchmark echo.
    pub echo: bool,
    /// Whether steps may have been dropped (lossy mode).
    pub lossy: bool,
}

/// One answered snapshot.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Index of this step among the service's answered snapshots, from 0.
    pub step: u64,
    /// The snapshot's header.
    pub snapshot: SnapshotHeader,
    /// Its agents.
    pub agents: Vec<AgentState>,
    /// The response header sent.
    pub response: ResponseHeader,
    /// The commands sent.
    pub commands: Vec<AgentCommand>,
}

/// One entry of a recording after its header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Entry {
    /// An answered snapshot (boxed: the pool recycles the boxes).
    Step(Box<Record>),
    /// The service stopped cleanly after answering `steps` snapshots, of
    /// which `dropped` were not recorded (lossy mode only).
    End {
        /// Snapshots answered.
        steps: u64,
        /// Of those, not recorded.
        dropped: u64,
    },
}

/// How the recorder treats a writer that falls behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordMode {
    /// Never drop: grow the buffer pool within the budget, then wait.
    Lossless {
        /// The budget, bytes.
        budget_bytes: usize,
    },
    /// Drop (and count) steps when the budget is used up; never wait.
    Lossy {
        /// The budget, bytes.
        budget_bytes: usize,
    },
}

impl Default for RecordMode {
    fn default() -> Self {
        RecordMode::Lossless { budget_bytes: DEFAULT_BUDGET_BYTES }
    }
}

/// Why recording or replaying failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Encoding a record failed.
    #[error("{}: encoding: {source}", path.display())]
    Encode {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: bincode::Error,
    },
    /// Not a recording, another format version, or a header cut short.
    #[error("{}: {why}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: FormatError,
    },
    /// A frame is damaged: its length and complement disagree, its checksum
    /// does not match, or a payload whose checksum matches does not decode.
    #[error("{}: entry {entry} (byte {byte}) is damaged: {why}", path.display())]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Its index among the frames after the header (0: the first step).
        entry: u64,
        /// Where the frame starts.
        byte: u64,
        /// What is wrong.
        why: Damage,
    },
    /// The recorded configuration cannot be loaded again.
    #[error("{}: the recorded configuration: {source}", path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::ConfigError,
    },
    /// The recorded profiles cannot be prepared.
    #[error("{}: the recorded profiles: {source}", path.display())]
    Profile {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: mrldm_model::profile::ProfileError,
    },
}

/// Why a file is not a recording this mrldm reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FormatError {
    /// It does not start with [`MAGIC`].
    #[error("not an mrldm recording (no magic)")]
    NoMagic,
    /// Another format version.
    #[error("format version {found} (this mrldm reads {FORMAT_VERSION}){}", if *found < FORMAT_VERSION {
        "; it was recorded by an older mrldm, whose decisions this one does not reproduce: replay it with that build"
    } else {
        "; it was recorded by a newer mrldm"
    })]
    Version {
        /// The file's version.
        found: u32,
    },
    /// The file ends inside its header.
    #[error("the header is cut short")]
    HeaderCut,
}

/// What is wrong with a damaged frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Damage {
    /// The length and its complement disagree.
    Length,
    /// The payload's CRC-32 does not match.
    Checksum,
    /// The checksum matches but the payload is not an entry (or the header).
    Decode,
    /// A frame follows the end marker.
    AfterEnd,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Damage::Length => "its length field is corrupt",
            Damage::Checksum => "its checksum does not match",
            Damage::Decode => "its payload does not decode, though its checksum matches",
            Damage::AfterEnd => "it follows the end marker",
        })
    }
}

/// Appends one frame: length, complement, CRC-32, then `entry` encoded.
/// `scratch` is reused: no allocation once it has grown to the largest entry.
fn write_frame(
    out: &mut impl Write,
    entry: &impl Serialize,
    scratch: &mut Vec<u8>,
    path: &Path,
) -> Result<(), RecordError> {
    scratch.clear();
    bincode::Options::serialize_into(codec(), &mut *scratch, entry).map_err(encode_error(path))?;
    let len = u32::try_from(scratch.len()).unwrap_or(u32::MAX);
    let mut frame = [0u8; FRAME_HEADER];
    frame[..4].copy_from_slice(&len.to_le_bytes());
    frame[4..8].copy_from_slice(&(!len).to_le_bytes());
    frame[8..].copy_from_slice(&crc32fast::hash(scratch).to_le_bytes());
    out.write_all(&frame).and_then(|()| out.write_all(scratch)).map_err(io_error(path))
}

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

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io { path: path.to_path_buf(), source }
}

fn encode_error(path: &Path) -> impl Fn(bincode::Error) -> RecordError + '_ {
    move |source| RecordError::Encode { path: path.to_path_buf(), source }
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
                    if stop.load(Ordering::Relaxed) || mrldm_ipc::signals::termination_requested() {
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

/// A recording's last frame, cut short: the service stopped mid-write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TornTail {
    /// The frame's index among those after the header (0: the first step).
    pub entry: u64,
    /// Where it starts.
    pub byte: u64,
    /// The bytes of it that are there.
    pub bytes: u64,
}

/// Reads a recording one step at a time: memory for one step, whatever
/// the file's length.
pub struct Reader {
    input: BufReader<File>,
    path: PathBuf,
    header: RecordHeader,
    /// Where the next frame starts, and its index.
    at: u64,
    entry: u64,
    end: Option<(u64, u64)>,
    torn: Option<TornTail>,
    done: bool,
    payload: Vec<u8>,
}

/// Reads into `buf` until it is full or the input ends; how many bytes came.
fn read_up_to(input: &mut impl std::io::Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match input.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// One frame: its payload, or where the file ends (cleanly or torn).
enum Frame {
    Payload,
    End,
    Torn(u64),
}

impl Reader {
    /// Opens a recording and reads its header.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let file = File::open(path).map_err(io_error(path))?;
        let mut input = BufReader::new(file);
        let bad = |why| RecordError::Format { path: path.to_path_buf(), why };
        let mut start = [0u8; 12];
        let got = read_up_to(&mut input, &mut start).map_err(io_error(path))?;
        if got < 12 || start[..8] != MAGIC {
            return Err(bad(FormatError::NoMagic));
        }
        let version = u32::from_le_bytes(start[8..12].try_into().unwrap_or_default());
        if version != FORMAT_VERSION {
            return Err(bad(FormatError::Version { found: version }));
        }
        let mut reader = Reader {
            input,
            path: path.to_path_buf(),
            header: RecordHeader::default(),
            at: 12,
            entry: 0,
            end: None,
            torn: None,
            done: false,
            payload: Vec::new(),
        };
        let damaged = |why| RecordError::Damaged { path: path.to_path_buf(), entry: 0, byte: 12, why };
        match reader.frame()? {
            Frame::Payload => {}
            Frame::End | Frame::Torn(_) => return Err(bad(FormatError::HeaderCut)),
        }
        reader.header = bincode::Options::deserialize(codec(), &reader.payload).map_err(|_| damaged(Damage::Decode))?;
        reader.at += (FRAME_HEADER + reader.payload.len()) as u64;
        Ok(reader)
    }

    /// The recording's header.
    pub fn header(&self) -> &RecordHeader {
        &self.header
    }

    /// Reads the next frame's payload into `self.payload`, checked.
    fn frame(&mut self) -> Result<Frame, RecordError> {
        let damaged = |why| RecordError::Damaged { path: self.path.clone(), entry: self.entry, byte: self.at, why };
        let mut head = [0u8; FRAME_HEADER];
        let got = read_up_to(&mut self.input, &mut head).map_err(io_error(&self.path))?;
        if got == 0 {
            return Ok(Frame::End);
        }
        if got < FRAME_HEADER {
            return Ok(Frame::Torn(got as u64));
        }
        let word = |k: usize| u32::from_le_bytes(head[k..k + 4].try_into().unwrap_or_default());
        let (len, complement, crc) = (word(0), word(4), word(8));
        if complement != !len || u64::from(len) > LIMIT {
            return Err(damaged(Damage::Length));
        }
        self.payload.resize(len as usize, 0);
        let got = read_up_to(&mut self.input, &mut self.payload).map_err(io_error(&self.path))?;
        if got < len as usize {
            return Ok(Frame::Torn((FRAME_HEADER + got) as u64));
        }
        if crc32fast::hash(&self.payload) != crc {
            return Err(damaged(Damage::Checksum));
        }
        Ok(Frame::Payload)
    }

    /// The next step; `None` at the end of the file. After `None`,
    /// [`Reader::end`] has the end marker, if there was one, and
    /// [`Reader::torn_tail`] a last frame cut short. Damage is an error
    /// ([`RecordError::Damaged`]) naming the entry and byte.
    pub fn next_step(&mut self) -> Result<Option<Record>, RecordError> {
        while !self.done {
            let start = self.at;
            let frame = self.frame()?;
            let damaged = |why| RecordError::Damaged { path: self.path.clone(), entry: self.entry, byte: start, why };
            match frame {
                Frame::End => self.done = true,
                Frame::Torn(bytes) => {
                    self.torn = Some(TornTail { entry: self.entry, byte: start, bytes });
                    self.done = true;
                }
                Frame::Payload if self.end.is_some() => return Err(damaged(Damage::AfterEnd)),
                Frame::Payload => {
                    let entry: Entry =
                        bincode::Options::deserialize(codec(), &self.payload).map_err(|_| damaged(Damage::Decode))?;
                    self.at += (FRAME_HEADER + self.payload.len()) as u64;
                    self.entry += 1;
                    match entry {
                        Entry::Step(r) => return Ok(Some(*r)),
                        Entry::End { steps, dropped } => self.end = Some((steps, dropped)),
                    }
                }
            }
        }
        Ok(None)
    }

    /// The end marker's (steps answered, steps dropped), once read.
    pub fn end(&self) -> Option<(u64, u64)> {
        self.end
    }

    /// The last frame, if it was cut short.
    pub fn torn_tail(&self) -> Option<TornTail> {
        self.torn
    }
}

/// A recording read back whole (for tools and tests: [`replay`] streams).
#[derive(Debug, Clone)]
pub struct Recording {
    /// Its header.
    pub header: RecordHeader,
    /// Its steps, in order.
    pub records: Vec<Record>,
    /// The end marker's (steps answered, steps dropped), if the service
    /// stopped cleanly.
    pub end: Option<(u64, u64)>,
    /// Its last frame, if cut short.
    pub torn: Option<TornTail>,
}

/// Reads a whole recording into memory: its header, its steps and its end
/// marker.
pub fn read(path: &Path) -> Result<Recording, RecordError> {
    let mut reader = Reader::open(path)?;
    let mut records = Vec::new();
    while let Some(r) = reader.next_step()? {
        records.push(r);
    }
    Ok(Recording { header: reader.header.clone(), records, end: reader.end, torn: reader.torn })
}

/// Where a replay stopped, when it did not replay everything identically.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Mismatch {
    /// A response came out differently: the first differing field.
    Divergence {
        /// The step index.
        step: u64,
        /// Its snapshot's sequence.
        sequence: u64,
        /// The agent, when the field is one of a command.
        agent: Option<u64>,
        /// The field.
        field: &'static str,
    },
    /// Steps are missing from the recording (dropped by a lossy recorder):
    /// the service's state after them is unknown, so the replay stops.
    Gap {
        /// The first missing step.
        from: u64,
        /// How many are missing.
        missing: u64,
    },
    /// A frame of the file is damaged (the error names it): the replay
    /// stops there.
    Damaged {
        /// The entry and where it starts.
        entry: u64,
        /// Where it starts.
        byte: u64,
        /// What is wrong.
        why: Damage,
    },
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Mismatch::Divergence { step, sequence, agent: Some(agent), field } => {
                write!(f, "step {step} (sequence {sequence}), agent {agent}: {field} differs")
            }
            Mismatch::Divergence { step, sequence, agent: None, field } => {
                write!(f, "step {step} (sequence {sequence}): the response header differs in {field}")
            }
            Mismatch::Gap { from, missing } => write!(
                f,
                "steps {from} to {} ({missing} steps) are missing from this lossy recording; \
                 the service's state after them is unknown, so the replay stops there",
                from + missing - 1
            ),
            Mismatch::Damaged { entry, byte, why } => {
                write!(f, "entry {entry} (byte {byte}) of the file is damaged: {why}; the replay stops there")
            }
        }
    }
}

/// The outcome of a replay.
#[derive(Debug, Clone)]
pub struct Replay {
    /// The recording's header.
    pub header: RecordHeader,
    /// Steps replayed identically.
    pub identical: u64,
    /// Where the replay stopped, if it did not replay everything identically.
    pub mismatch: Option<Mismatch>,
    /// The end marker's (steps answered, steps dropped), if present.
    pub end: Option<(u64, u64)>,
    /// The last frame, if cut short (the service stopped mid-write): the
    /// steps before it were replayed.
    pub torn: Option<TornTail>,
}

/// The first field where two responses differ (compute time excluded).
fn header_divergence(a: &ResponseHeader, b: &ResponseHeader) -> Option<&'static str> {
    let fields: [(&str, bool); 8] = [
        ("protocol_version", a.protocol_version == b.protocol_version),
        ("status", a.status == b.status),
        ("session", a.session == b.session),
        ("sequence", a.sequence == b.sequence),
        ("capacity", a.capacity == b.capacity),
        ("agent_count", a.agent_count == b.agent_count),
        ("invalid_agents", a.invalid_agents == b.invalid_agents),
        ("dropped_agents", a.dropped_agents == b.dropped_agents),
    ];
    fields.iter().find(|(_, same)| !same).map(|(n, _)| *n)
}

fn command_divergence(a: &AgentCommand, b: &AgentCommand) -> Option<&'static str> {
    let same_probs = a.probabilities.iter().zip(&b.probabilities).all(|(x, y)| x.to_bits() == y.to_bits());
    let fields: [(&str, bool); 6] = [
        ("id", a.id == b.id),
        ("accel_mps2", a.accel_mps2.to_bits() == b.accel_mps2.to_bits()),
        ("probabilities", same_probs),
        ("decision", a.decision == b.decision),
        ("status", a.status == b.status),
        ("merger_id", a.merger_id == b.merger_id),
    ];
    fields.iter().find(|(_, same)| !same).map(|(n, _)| *n)
}

/// Re-runs the service logic on the recording at `path`, read one step at
/// a time (constant memory), and compares every response bit for bit
/// (compute time excluded); `each` sees every replayed step. A gap, a
/// divergence or a damaged frame stops it ([`Replay::mismatch`]); a torn
/// last frame ends it ([`Replay::torn`]).
pub fn replay(path: &Path, mut each: impl FnMut(&Record)) -> Result<Replay, RecordError> {
    let mut reader = Reader::open(path)?;
    let header = reader.header().clone();
    let config = ServiceConfig::from_toml(&header.config_toml)
        .map_err(|source| RecordError::Config { path: path.to_path_buf(), source })?;
    let mut stepper = Stepper::new(config.capacity, &config.profiles, header.seed)
        .map_err(|source| RecordError::Profile { path: path.to_path_buf(), source })?;
    let mut outcome = Replay { header, identical: 0, mismatch: None, end: None, torn: None };
    let mut expected = 0u64;
    loop {
        let r = match reader.next_step() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(RecordError::Damaged { entry, byte, why, .. }) => {
                outcome.mismatch = Some(Mismatch::Damaged { entry, byte, why });
                return Ok(outcome);
            }
            Err(e) => return Err(e),
        };
        if r.step != expected {
            outcome.mismatch = Some(Mismatch::Gap { from: expected, missing: r.step.saturating_sub(expected) });
            return Ok(outcome);
        }
        expected += 1;
        let (h, cmds, _) = if outcome.header.echo {
            stepper.echo(&r.snapshot, &r.agents)
        } else {
            stepper.step(&r.snapshot, &r.agents)
        };
        let diverged =
            |agent, field| Mismatch::Divergence { step: r.step, sequence: r.snapshot.sequence, agent, field };
        if let Some(field) = header_divergence(&h, &r.response) {
            outcome.mismatch = Some(diverged(None, field));
            return Ok(outcome);
        }
        if cmds.len() != r.commands.len() {
            outcome.mismatch = Some(diverged(None, "agent_count"));
            return Ok(outcome);
        }
        if let Some((b, field)) =
            cmds.iter().zip(&r.commands).find_map(|(a, b)| command_divergence(a, b).map(|f| (b, f)))
        {
            outcome.mismatch = Some(diverged(Some(b.id), field));
            return Ok(outcome);
        }
        outcome.identical += 1;
        each(&r);
    }
    outcome.end = reader.end();
    outcome.torn = reader.torn_tail();
    if let Some((steps, dropped)) = outcome.end {
        if steps > expected && dropped > 0 {
            outcome.mismatch = Some(Mismatch::Gap { from: expected, missing: steps - expected });
        }
    }
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrldm_ipc::{AgentFlags, Lane, PROTOCOL_VERSION};

    fn header() -> RecordHeader {
        RecordHeader {
            magic: MAGIC,
            format_version: FORMAT_VERSION,
            mrldm_version: "test".into(),
            iceoryx2_version: mrldm_ipc::ICEORYX2_VERSION.into(),
            config_toml: "capacity = 64".into(),
            seed: 3,
            echo: false,
            lossy: false,
        }
    }

    /// Records `steps` real service steps of a small scene through a
    /// recorder in `mode`; returns its statistics and the file.
    fn record_steps(mode: RecordMode, steps: u64) -> (RecordStats, tempfile::TempPath) {
        let path = tempfile::NamedTempFile::new().unwrap().into_temp_path();
        let config = ServiceConfig::from_toml(&header().config_toml).unwrap();
        let mut stepper = Stepper::new(config.capacity, &config.profiles, 3).unwrap();
        let mut recorder = Recorder::start(&path, header(), 64, mode).unwrap();
        let mut h =
            SnapshotHeader { protocol_version: PROTOCOL_VERSION, lane_count: 1, dt_s: 0.1, ..Default::default() };
        h.lanes[0] = Lane::main(0, 0.0, 3.5);
        let mut agents: Vec<AgentState> = (0..64)
            .map(|k| AgentState {
                id: k,
                flags: AgentFlags::CONTROLLED.bits(),
                s_m: 10.0 * k as f64,
                v_mps: 20.0,
                length_m: 4.5,
                width_m: 1.8,
                ..Default::default()
            })
            .collect();
        for k in 0..steps {
            h.sequence = k;
            h.time_s = k as f64 * 0.1;
            agents.iter_mut().for_each(|a| a.s_m += 2.0);
            let (response, commands, _) = stepper.step(&h, &agents);
            recorder.record(&h, &agents, &response, commands, &AtomicBool::new(false));
        }
        (recorder.finish().unwrap(), path)
    }

    #[test]
    fn lossless_waits_for_a_writer_that_falls_behind_and_loses_nothing() {
        // A budget of two buffers: the writer cannot keep up with a loop that
        // does nothing but step, so the recorder has to wait for it.
        let (stats, path) = record_steps(RecordMode::Lossless { budget_bytes: 0 }, 3000);
        assert_eq!((stats.written, stats.dropped, stats.buffers), (3000, 0, 2));
        let recording = read(&path).unwrap();
        assert_eq!(recording.end, Some((3000, 0)));
        let outcome = replay(&path, |_| {}).unwrap();
        assert_eq!((outcome.identical, outcome.mismatch), (3000, None));
    }

    #[test]
    fn the_budget_counts_the_bytes_of_the_steps_not_the_capacity() {
        // At capacity 65536 a buffer for a full scene is 65536 x 120 bytes,
        // more than the whole budget; the steps have 64 agents.
        let path = tempfile::NamedTempFile::new().unwrap().into_temp_path();
        let budget = 1 << 20;
        let mut recorder =
            Recorder::start(&path, header(), 65536, RecordMode::Lossless { budget_bytes: budget }).unwrap();
        let agents = vec![AgentState::default(); 64];
        let commands = vec![AgentCommand::default(); 64];
        let stop = AtomicBool::new(false);
        for k in 0..500 {
            let h = SnapshotHeader { sequence: k, ..Default::default() };
            recorder.record(&h, &agents, &ResponseHeader::default(), &commands, &stop);
            let st = recorder.stats();
            assert!(st.buffer_bytes <= budget, "step {k}: {} bytes of buffers", st.buffer_bytes);
        }
        let st = recorder.finish().unwrap();
        assert_eq!((st.written, st.dropped, st.unwritten), (500, 0, 0));
        let step_bytes = 64 * (size_of::<AgentState>() + size_of::<AgentCommand>());
        assert_eq!(st.buffer_bytes, st.buffers * step_bytes, "each buffer holds one 64-agent step");
    }

    #[test]
    fn a_stop_ends_a_wait_for_a_stalled_writer_and_finish_gives_up_in_bounded_time() {
        // A FIFO nobody reads after the header: the writer stalls for good.
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("sink");
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || {
                let file = File::open(&fifo).unwrap();
                std::thread::sleep(Duration::from_secs(20));
                drop(file);
            })
        };
        let mut recorder = Recorder::start(&fifo, header(), 64, RecordMode::Lossless { budget_bytes: 0 }).unwrap();
        let agents = vec![AgentState::default(); 64];
        // A stop already requested: once the pipe (64 KiB) is full and both
        // buffers wait for the writer, the next step is dropped within one
        // wait slice instead of waiting for good.
        let stop = AtomicBool::new(true);
        let mut k = 0;
        while recorder.stats().dropped == 0 {
            let h = SnapshotHeader { sequence: k, ..Default::default() };
            let started = Instant::now();
            recorder.record(&h, &agents, &ResponseHeader::default(), &[], &stop);
            assert!(started.elapsed() < Duration::from_millis(500), "step {k} waited {:?}", started.elapsed());
            k += 1;
            assert!(k < 1000, "the writer never stalled");
        }
        let started = Instant::now();
        let st = recorder.finish().unwrap();
        let took = started.elapsed();
        assert!(took >= FINISH_TIMEOUT && took < FINISH_TIMEOUT + Duration::from_secs(2), "{took:?}");
        assert!(st.unwritten > 0 && st.dropped == 1, "{st:?}");
        assert_eq!(st.written + st.unwritten + st.dropped, k, "{st:?}");
        drop(reader);
    }

    #[test]
    fn lossy_drops_are_counted_and_replay_names_the_first_gap() {
        let (stats, path) = record_steps(RecordMode::Lossy { budget_bytes: 0 }, 3000);
        assert_eq!(stats.written + stats.dropped, 3000);
        assert_eq!(stats.waits, 0, "a lossy recorder never waits");
        let recording = read(&path).unwrap();
        assert!(recording.header.lossy);
        assert_eq!(recording.end, Some((3000, stats.dropped)));
        let outcome = replay(&path, |_| {}).unwrap();
        match outcome.mismatch {
            None => assert_eq!(stats.dropped, 0),
            Some(Mismatch::Gap { from, missing }) => {
                let first_missing = (0..)
                    .zip(&recording.records)
                    .find(|(k, r)| r.step != *k)
                    .map_or(recording.records.len() as u64, |(k, _)| k);
                assert_eq!((from, outcome.identical), (first_missing, first_missing));
                assert!(missing >= 1);
            }
            Some(other) => panic!("a gap, not {other}"),
        }
    }

    /// The frame size of the end marker.
    fn end_frame_len() -> usize {
        FRAME_HEADER
            + bincode::Options::serialized_size(codec(), &Entry::End { steps: 20, dropped: 0 }).unwrap() as usize
    }

    #[test]
    fn a_recording_without_its_end_marker_is_read_and_said_to_be_incomplete() {
        let (_, path) = record_steps(RecordMode::default(), 20);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - end_frame_len()]).unwrap();
        let recording = read(&path).unwrap();
        assert_eq!((recording.records.len(), recording.end, recording.torn), (20, None, None));
    }

    #[test]
    fn a_torn_last_frame_is_reported_and_every_whole_step_before_it_replays() {
        let (_, path) = record_steps(RecordMode::default(), 20);
        let bytes = std::fs::read(&path).unwrap();
        let without_end = bytes.len() - end_frame_len();
        // Cut inside the last step's payload, inside its frame header, and
        // one byte into it: each time 19 whole steps replay.
        let last_len = {
            let recording = read(&path).unwrap();
            FRAME_HEADER
                + bincode::Options::serialized_size(codec(), &Entry::Step(Box::new(recording.records[19].clone())))
                    .unwrap() as usize
        };
        let last_start = without_end - last_len;
        for cut in [without_end - 1, last_start + 100, last_start + 5, last_start + 1] {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let outcome = replay(&path, |_| {}).unwrap();
            assert_eq!((outcome.identical, outcome.mismatch.clone(), outcome.end), (19, None, None), "cut at {cut}");
            let torn = outcome.torn.expect("a torn tail");
            assert_eq!((torn.entry, torn.byte, torn.bytes), (19, last_start as u64, (cut - last_start) as u64));
        }
    }

    #[test]
    fn every_single_bit_flip_after_the_magic_is_named_as_damage() {
        let (_, path) = record_steps(RecordMode::default(), 10);
        let bytes = std::fs::read(&path).unwrap();
        let mut rng = 0x9e37_79b9_7f4a_7c15_u64;
        let mut named = 0;
        for _ in 0..400 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let bit = 12 * 8 + rng % ((bytes.len() as u64 - 12) * 8);
            let mut damaged = bytes.clone();
            damaged[(bit / 8) as usize] ^= 1 << (bit % 8);
            std::fs::write(&path, &damaged).unwrap();
            match replay(&path, |_| {}) {
                Ok(Replay { mismatch: Some(Mismatch::Damaged { .. }), .. }) => named += 1,
                Err(RecordError::Damaged { entry: 0, byte: 12, .. }) => named += 1,
                other => panic!("bit {bit}: {other:?}"),
            }
        }
        assert_eq!(named, 400);
    }

    #[test]
    fn a_recording_of_another_format_is_refused_by_its_version() {
        let (_, path) = record_steps(RecordMode::default(), 2);
        let original = std::fs::read(&path).unwrap();
        let with_version = |v: u32| {
            let mut bytes = original.clone();
            bytes[8..12].copy_from_slice(&v.to_le_bytes());
            std::fs::write(&path, &bytes).unwrap();
            Reader::open(&path).err().expect("refused")
        };
        // The format before this one: its lags drew from another generator.
        let e = with_version(FORMAT_VERSION - 1);
        assert!(matches!(e, RecordError::Format { why: FormatError::Version { found: 3 }, .. }), "{e:?}");
        assert!(
            e.to_string().contains("format version 3 (this mrldm reads 4); it was recorded by an older mrldm"),
            "{e}"
        );
        assert!(with_version(2).to_string().contains("older mrldm"));
        assert!(with_version(5)
            .to_string()
            .contains("format version 5 (this mrldm reads 4); it was recorded by a newer"));
    }
}
