//! The importer's buffer, read without trusting its address.
//!
//! OSMP passes a message as an address (two 32-bit halves) and a size set
//! by the importer. An importer bug (a stale `base.lo` beside a new
//! `base.hi`, a size from another message, a buffer freed too early) makes
//! that pair point at memory that is not there or not readable, and
//! reading it directly would take the importer's process down. So the
//! bytes are copied into the FMU's own buffer by `process_vm_readv(2)` on
//! this very process: the kernel checks every page and answers `EFAULT`
//! (or a short count) instead of a fault. Where that system call is not
//! allowed (a seccomp profile that forbids it), the pair is checked
//! against `/proc/self/maps` instead: every byte must lie in readable
//! mappings that follow each other without a gap.
//!
//! What stays trusted: that readable bytes at the address are the
//! importer's SensorView of this step (any bytes are decoded as protobuf
//! and refused if they do not decode), and, on the `/proc/self/maps` path
//! only, that the importer does not unmap the buffer while the step copies
//! it.
//!
//! Depends on std and nix.

use std::io::{IoSliceMut, Read};

use nix::sys::uio::{process_vm_readv, RemoteIoVec};
use nix::unistd::Pid;

/// The largest SensorView read, bytes (a larger size is refused).
pub const MAX_VIEW_BYTES: usize = 256 << 20;

/// Why an importer's (address, size) pair was not read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BadBuffer {
    /// The size is negative.
    #[error("size {0} is negative")]
    NegativeSize(i64),
    /// The size is above [`MAX_VIEW_BYTES`].
    #[error("size {0} is above the {MAX_VIEW_BYTES} bytes this FMU reads")]
    TooLarge(usize),
    /// The address is outside the address space a process can map.
    #[error("address {0:#x} cannot be a buffer (outside user space)")]
    OutOfSpace(u64),
    /// Some bytes of the range are not readable.
    #[error("only {readable} of the {size} bytes at {address:#x} are readable memory of this process")]
    Unreadable {
        /// The address.
        address: u64,
        /// The size claimed.
        size: usize,
        /// How many bytes from the address could be read.
        readable: usize,
    },
}

/// Copies `size` bytes at `address` into `into` (cleared first), or says
/// why not. `size` 0 or address 0 are OSMP's "no buffer", handled before.
pub fn copy_in(address: u64, size: i64, into: &mut Vec<u8>) -> Result<(), BadBuffer> {
    into.clear();
    let size = usize::try_from(size).map_err(|_| BadBuffer::NegativeSize(size))?;
    if size > MAX_VIEW_BYTES {
        return Err(BadBuffer::TooLarge(size));
    }
    // x86_64 and aarch64 user space ends below 2^47 (2^48 with 5-level
    // tables on aarch64); an address above 2^56 is garbage on every
    // 64-bit Linux.
    if address >= 1 << 56 || address.checked_add(size as u64).is_none_or(|end| end > 1 << 56) {
        return Err(BadBuffer::OutOfSpace(address));
    }
    match copy_checked(address as usize, size, into) {
        Some(readable) if readable == size => Ok(()),
        Some(readable) => {
            into.clear();
            Err(BadBuffer::Unreadable { address, size, readable })
        }
        None => {
            // The system call is not available: the mappings decide.
            into.clear();
            let readable = readable_from(address as usize, size);
            if readable < size {
                return Err(BadBuffer::Unreadable { address, size, readable });
            }
            // SAFETY: every byte of the range lies in readable mappings of
            // this process (just checked); the importer keeps the buffer
            // for the step (OSMP).
            let src = unsafe { std::slice::from_raw_parts(address as usize as *const u8, size) };
            into.extend_from_slice(src);
            Ok(())
        }
    }
}

/// The most bytes copied by one system call: a lie about the size costs
/// at most this much memory before it is found out.
const CHUNK: usize = 1 << 20;

/// How many bytes from `address` `process_vm_readv` copied onto `into`
/// (stopping at the first unreadable page), or None when the call is not
/// available here.
fn copy_checked(address: usize, size: usize, into: &mut Vec<u8>) -> Option<usize> {
    let mut done = 0;
    while done < size {
        let chunk = CHUNK.min(size - done);
        into.resize(done + chunk, 0);
        let remote = [RemoteIoVec { base: address + done, len: chunk }];
        let mut local = [IoSliceMut::new(&mut into[done..])];
        match process_vm_readv(Pid::this(), &mut local, &remote) {
            Ok(0) => break,
            Ok(n) => done += n,
            Err(nix::errno::Errno::EINTR) => continue,
            Err(nix::errno::Errno::EFAULT) => break,
            Err(_) if done == 0 => return None,
            Err(_) => break,
        }
    }
    into.truncate(done);
    Some(done)
}

/// How many bytes from `address` lie in readable mappings that follow
/// each other, per `/proc/self/maps` (0 when it cannot be read).
fn readable_from(address: usize, size: usize) -> usize {
    let mut text = Vec::new();
    if std::fs::File::open("/proc/self/maps").and_then(|mut f| f.read_to_end(&mut text)).is_err() {
        return 0;
    }
    readable_in(&text, address, size)
}

/// [`readable_from`] on a listing.
fn readable_in(maps: &[u8], address: usize, size: usize) -> usize {
    let end = address.saturating_add(size);
    let mut at = address;
    // The listing is sorted by address.
    for line in maps.split(|&b| b == b'\n') {
        let mut fields = line.split(|&b| b == b' ');
        let (Some(range), Some(perms)) = (fields.next(), fields.next()) else { continue };
        let Some(dash) = range.iter().position(|&b| b == b'-') else { continue };
        let hex = |b: &[u8]| std::str::from_utf8(b).ok().and_then(|s| usize::from_str_radix(s, 16).ok());
        let (Some(lo), Some(hi)) = (hex(&range[..dash]), hex(&range[dash + 1..])) else { continue };
        if hi <= at {
            continue;
        }
        if lo > at || perms.first() != Some(&b'r') {
            break;
        }
        at = hi;
        if at >= end {
            return size;
        }
    }
    at.saturating_sub(address).min(size)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_listing_covers_a_range_only_with_readable_mappings_that_touch() {
        let maps =
            b"1000-3000 r--p 0 0:0 0 /a\n3000-4000 rw-p 0 0:0 0\n4000-5000 ---p 0 0:0 0\n6000-7000 r-xp 0 0:0 0\n";
        assert_eq!(readable_in(maps, 0x1800, 0x2000), 0x2000, "two touching mappings");
        assert_eq!(readable_in(maps, 0x3800, 0x1000), 0x800, "a PROT_NONE page after");
        assert_eq!(readable_in(maps, 0x5000, 0x10), 0, "a gap");
        assert_eq!(readable_in(maps, 0x6000, 0x2000), 0x1000, "past the last");
        assert_eq!(readable_in(b"garbage", 0x6000, 1), 0);
    }

    #[test]
    fn this_processs_memory_is_copied_and_garbage_addresses_refused() {
        let data: Vec<u8> = (0..100_000u32).map(|i| i as u8).collect();
        let mut into = Vec::new();
        copy_in(data.as_ptr() as u64, data.len() as i64, &mut into).unwrap();
        assert_eq!(into, data);
        for address in [1u64, 4096, 0xdead_beef_u64 << 32 | 0x1000] {
            let e = copy_in(address, 64, &mut into).unwrap_err();
            assert!(matches!(e, BadBuffer::Unreadable { readable: 0, .. } | BadBuffer::OutOfSpace(_)), "{e}");
            assert!(into.is_empty());
        }
        assert_eq!(copy_in(16, -5, &mut into), Err(BadBuffer::NegativeSize(-5)));
        assert_eq!(copy_in(u64::MAX - 8, 64, &mut into), Err(BadBuffer::OutOfSpace(u64::MAX - 8)));
        assert_eq!(copy_in(16, 1 << 40, &mut into), Err(BadBuffer::TooLarge(1 << 40)));
    }

    #[test]
    fn a_buffer_that_runs_into_a_page_without_access_is_refused_at_that_page() {
        use nix::sys::mman::{mmap_anonymous, mprotect, munmap, MapFlags, ProtFlags};
        let page = 4096usize;
        let len = std::num::NonZeroUsize::new(3 * page).unwrap();
        // SAFETY: a fresh private mapping, unmapped at the end.
        let base =
            unsafe { mmap_anonymous(None, len, ProtFlags::PROT_READ | ProtFlags::PROT_WRITE, MapFlags::MAP_PRIVATE) }
                .unwrap();
        // SAFETY: the mapping's last page, ours.
        unsafe { mprotect(base.byte_add(2 * page), page, ProtFlags::PROT_NONE) }.unwrap();
        let address = base.as_ptr() as u64;
        let mut into = Vec::new();
        copy_in(address, 2 * page as i64, &mut into).unwrap();
        let e = copy_in(address + 100, 2 * page as i64 + 1, &mut into).unwrap_err();
        assert_eq!(e, BadBuffer::Unreadable { address: address + 100, size: 2 * page + 1, readable: 2 * page - 100 });
        // SAFETY: mapped above, not used after.
        unsafe { munmap(base, 3 * page) }.unwrap();
    }
}
