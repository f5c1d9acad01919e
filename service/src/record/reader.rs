//! Reading a recording back one frame at a time, in constant memory, with
//! damage and a torn tail told apart.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use super::*;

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
