//! Whether a received sample lies in memory this process has mapped.
//!
//! iceoryx2 0.10 builds a received slice from the element count in the
//! sample's header, which sits in the sending host's own shared memory and
//! which the host can overwrite after it has loaned the sample; iceoryx2
//! does not compare it with the size of the host's data segment, and does
//! not expose that size. A host that claims more elements than its chunk
//! holds would make the service read past the segment: memory of another
//! mapping, or none at all (a segmentation fault). [`MappedRanges`] checks
//! the claim against what the kernel has mapped for the sample, as listed in
//! `/proc/self/maps`, before anything is read. On systems other than
//! Linux there is no such list, and no check is made.
//!
//! The ranges found are kept, per publisher, so that a step costs a few
//! comparisons; the list is read again only when a sample starts outside
//! every kept range (a new publisher or data segment), or, at most once per
//! [`REREAD_GAP`], when a sample runs past the end of the range it starts
//! in. A kept range stays right while its publisher lives: iceoryx2 unmaps
//! a publisher's segments only when the publisher goes (a new publisher has
//! a new id) or replaces a segment by a larger one.
//!
//! Depends on std only.

use std::io::Read;
use std::time::{Duration, Instant};

/// The shortest time between two readings of `/proc/self/maps` caused by
/// samples that run past the range they start in.
pub const REREAD_GAP: Duration = Duration::from_millis(100);

/// Ranges kept; the oldest is replaced when all are in use.
const KEPT: usize = 8;

#[derive(Debug, Clone, Copy, Default)]
struct Kept {
    origin: u128,
    start: usize,
    end: usize,
}

/// The mapped ranges samples were found in, per publisher.
#[derive(Debug, Default)]
pub struct MappedRanges {
    kept: [Kept; KEPT],
    used: usize,
    next: usize,
    text: Vec<u8>,
    reread_at: Option<Instant>,
}

impl MappedRanges {
    /// True when `start..end`, the bytes of a sample from the publisher
    /// `origin`, lie in one mapping of this process.
    pub fn contains(&mut self, origin: u128, start: usize, end: usize) -> bool {
        if !cfg!(target_os = "linux") {
            return true;
        }
        if end < start {
            return false;
        }
        if let Some(k) = self.kept[..self.used].iter().find(|k| k.origin == origin && k.start <= start && start < k.end)
        {
            if end <= k.end {
                return true;
            }
            if self.reread_at.is_some_and(|t| t.elapsed() < REREAD_GAP) {
                return false;
            }
        }
        self.reread_at = Some(Instant::now());
        match self.mapping_of(start) {
            Some((lo, hi)) => {
                self.keep(Kept { origin, start: lo, end: hi });
                end <= hi
            }
            None => false,
        }
    }

    fn keep(&mut self, k: Kept) {
        if let Some(slot) = self.kept[..self.used].iter_mut().find(|x| x.origin == k.origin && x.start == k.start) {
            *slot = k;
            return;
        }
        if self.used < KEPT {
            self.kept[self.used] = k;
            self.used += 1;
        } else {
            self.kept[self.next] = k;
            self.next = (self.next + 1) % KEPT;
        }
    }

    /// The mapping that holds `address`, read from `/proc/self/maps`.
    fn mapping_of(&mut self, address: usize) -> Option<(usize, usize)> {
        self.text.clear();
        std::fs::File::open("/proc/self/maps").ok()?.read_to_end(&mut self.text).ok()?;
        mapping_in(&self.text, address)
    }
}

/// The range `lo..hi` of the line of a `/proc/<pid>/maps` listing that
/// holds `address`.
fn mapping_in(maps: &[u8], address: usize) -> Option<(usize, usize)> {
    maps.split(|&b| b == b'\n').find_map(|line| {
        let range = line.split(|&b| b == b' ').next()?;
        let dash = range.iter().position(|&b| b == b'-')?;
        let lo = usize::from_str_radix(std::str::from_utf8(&range[..dash]).ok()?, 16).ok()?;
        let hi = usize::from_str_radix(std::str::from_utf8(&range[dash + 1..]).ok()?, 16).ok()?;
        (lo <= address && address < hi).then_some((lo, hi))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_listing_is_read_line_by_line() {
        let maps = b"55d0c000-55d0d000 r--p 00000000 08:01 123 /usr/bin/x\n\
                     7f0000000000-7f0000021000 rw-s 00000000 00:19 77 /dev/shm/iox2_a\n\
                     7ffd00000000-7ffd00001000 rw-p 00000000 00:00 0 [stack]\n";
        assert_eq!(mapping_in(maps, 0x7f0000000010), Some((0x7f0000000000, 0x7f0000021000)));
        assert_eq!(mapping_in(maps, 0x55d0c000), Some((0x55d0c000, 0x55d0d000)));
        assert_eq!(mapping_in(maps, 0x55d0d000), None, "the end is outside");
        assert_eq!(mapping_in(b"garbage\n", 1), None);
    }

    #[test]
    #[cfg(target_os = "linux")]
    fn memory_of_this_process_is_found_and_its_end_respected() {
        let buffer = vec![0u8; 1 << 20];
        let (start, end) = (buffer.as_ptr() as usize, buffer.as_ptr() as usize + buffer.len());
        let mut ranges = MappedRanges::default();
        assert!(ranges.contains(7, start, end));
        assert!(ranges.contains(7, start + 16, end), "answered from the kept range");
        // Far past the end of any heap mapping: refused, without reading
        // the listing again so soon.
        assert!(!ranges.contains(7, start, end + (1 << 40)));
        assert!(!ranges.contains(7, start, start.wrapping_sub(1)), "a range that wraps");
        assert!(!ranges.contains(8, 16, 32), "the zero page is never mapped");
    }
}
