//! Session recording and replay: every answered snapshot and its response,
//! written by a thread of its own (`writer.rs`), read back one step at a time
//! (`reader.rs`) to re-run the service logic bit for bit (`replay.rs`). This
//! module holds the format.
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

mod reader;
mod replay;
mod writer;

pub use reader::{read, Reader, Recording, TornTail};
pub use replay::{replay, Mismatch, Replay};
pub use writer::{write, RecordStats, Recorder, DEFAULT_BUDGET_BYTES, FINISH_TIMEOUT};

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use mrldm_wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader};

/// Identifies a recording.
pub const MAGIC: [u8; 8] = *b"MRLDMREC";
/// Version of the recording format (2: step indices and an end marker; 3:
/// framed entries with checksums; 4: the same frames, from a service whose
/// lags draw from a counter-based generator, so a replay of an older
/// recording would not match; 5: snapshots of wire protocol 2, whose road
/// has up to 32 lanes with a start each).
pub const FORMAT_VERSION: u32 = 5;
/// A frame's length, complement and checksum, bytes.
const FRAME_HEADER: usize = 12;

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

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io { path: path.to_path_buf(), source }
}

fn encode_error(path: &Path) -> impl Fn(bincode::Error) -> RecordError + '_ {
    move |source| RecordError::Encode { path: path.to_path_buf(), source }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ServiceConfig, Stepper};
    use mrldm_wire::{AgentFlags, Lane, PROTOCOL_VERSION};
    use std::fs::File;
    use std::sync::atomic::AtomicBool;
    use std::time::{Duration, Instant};

    fn header() -> RecordHeader {
        RecordHeader {
            magic: MAGIC,
            format_version: FORMAT_VERSION,
            mrldm_version: "test".into(),
            iceoryx2_version: mrldm_shm::ICEORYX2_VERSION.into(),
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
        let mut agents: Vec<AgentState> =
            (0..64).map(|k| AgentState::new(k, 0, 10.0 * k as f64, 20.0).with_flags(AgentFlags::CONTROLLED)).collect();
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
        assert!(matches!(e, RecordError::Format { why: FormatError::Version { found: 4 }, .. }), "{e:?}");
        assert!(
            e.to_string().contains("format version 4 (this mrldm reads 5); it was recorded by an older mrldm"),
            "{e}"
        );
        assert!(with_version(2).to_string().contains("older mrldm"));
        assert!(with_version(6)
            .to_string()
            .contains("format version 6 (this mrldm reads 5); it was recorded by a newer"));
    }
}
