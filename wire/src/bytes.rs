//! The wire structs as bytes: how they cross the network (over zenoh,
//! `wire/README.md`, "Over zenoh") and how a road description is compared
//! with another, one encoding with one set of checks. Every struct is
//! `#[repr(C)]` of integers and floats with explicit padding fields (the
//! layout asserts in this crate), so its bytes are its memory and every bit
//! pattern is a value.

use crate::{AgentCommand, AgentState, Lane, ResponseHeader, SnapshotHeader};

/// The wire structs, whose bytes are their memory.
pub trait Plain: Copy + Default + private::Sealed {}

mod private {
    pub trait Sealed {}
    impl Sealed for crate::SnapshotHeader {}
    impl Sealed for crate::AgentState {}
    impl Sealed for crate::ResponseHeader {}
    impl Sealed for crate::AgentCommand {}
    impl Sealed for crate::Lane {}
}
impl Plain for SnapshotHeader {}
impl Plain for AgentState {}
impl Plain for ResponseHeader {}
impl Plain for AgentCommand {}
impl Plain for Lane {}

/// The bytes of `items`, as they lie in memory (two equal descriptions
/// are equal bytes, NaN included).
pub fn as_bytes<T: Plain>(items: &[T]) -> &[u8] {
    // SAFETY: `T` is repr(C) of integers and floats with explicit padding
    // fields (the layout asserts of this crate): every byte is initialised.
    unsafe { std::slice::from_raw_parts(items.as_ptr().cast::<u8>(), std::mem::size_of_val(items)) }
}

/// Appends the bytes of `items` to `out`: a payload is the header's bytes
/// followed by the items'.
pub fn encode<T: Plain>(out: &mut Vec<u8>, items: &[T]) {
    out.extend_from_slice(as_bytes(items));
}

/// A header of type `H` followed by `T`s, read from a payload into `items`:
/// `None` when the length is not a header plus a whole number of items.
pub fn decode<H: Plain, T: Plain>(bytes: &[u8], items: &mut Vec<T>) -> Option<H> {
    let (h, t) = (std::mem::size_of::<H>(), std::mem::size_of::<T>());
    if bytes.len() < h || (bytes.len() - h) % t != 0 {
        return None;
    }
    // SAFETY: every bit pattern is a valid `H` and `T` (integers and floats),
    // and the reads are unaligned reads within `bytes`.
    let header = unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<H>()) };
    items.clear();
    for chunk in bytes[h..].chunks_exact(t) {
        // SAFETY: as above, `chunk` is `t` bytes long.
        items.push(unsafe { std::ptr::read_unaligned(chunk.as_ptr().cast::<T>()) });
    }
    Some(header)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payloads_round_trip_and_bad_lengths_are_refused() {
        let h = SnapshotHeader { lane_count: 2, session: 7, sequence: 9, time_s: 1.5, ..Default::default() };
        let agents = [
            AgentState { id: 3, s_m: 12.5, ..Default::default() },
            AgentState { id: 4, v_mps: 3.0, ..Default::default() },
        ];
        let mut bytes = Vec::new();
        encode(&mut bytes, &[h]);
        encode(&mut bytes, &agents);
        assert_eq!(bytes.len(), 1576 + 2 * 72);
        let mut back = Vec::new();
        assert_eq!(decode::<SnapshotHeader, AgentState>(&bytes, &mut back), Some(h));
        assert_eq!(back, agents);
        assert_eq!(decode::<SnapshotHeader, AgentState>(&bytes[..bytes.len() - 1], &mut back), None);
        assert_eq!(decode::<SnapshotHeader, AgentState>(&bytes[..100], &mut back), None);
    }

    #[test]
    fn equal_lanes_are_equal_bytes() {
        let a = [Lane::main(0, 0.0, 3.5), Lane::ramp(100, 0, -3.5, 3.5, 0.0, f64::NAN)];
        let mut b = a;
        assert_eq!(as_bytes(&a), as_bytes(&b), "NaN included");
        b[1].end_s_m = 250.0;
        assert_ne!(as_bytes(&a), as_bytes(&b));
    }
}
