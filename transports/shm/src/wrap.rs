//! The wire types as iceoryx2 payloads: each wrapped in a transparent
//! newtype that carries iceoryx2's type name, so that `mrldm-wire` itself
//! needs no iceoryx2.

use iceoryx2::prelude::ZeroCopySend;
use mrldm_wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader};

/// A wire type as iceoryx2 sees it: the same bytes.
#[repr(transparent)]
#[derive(Debug, Clone, Copy, Default)]
pub struct Shm<T>(pub T);

macro_rules! named {
    ($t:ty, $name:literal) => {
        // SAFETY: the wrapped types are `#[repr(C)]` integers and floats
        // without padding (mrldm-wire checks the layout at compile time),
        // hold no pointers, and every process names them the same.
        unsafe impl ZeroCopySend for Shm<$t> {
            unsafe fn type_name() -> &'static str {
                $name
            }
        }
    };
}
named!(SnapshotHeader, "mrldm::SnapshotHeader");
named!(AgentState, "mrldm::AgentState");
named!(ResponseHeader, "mrldm::ResponseHeader");
named!(AgentCommand, "mrldm::AgentCommand");

/// `items` as their iceoryx2 payload type (the same memory).
pub fn wrap<T>(items: &[T]) -> &[Shm<T>] {
    // SAFETY: `Shm<T>` is `repr(transparent)` over `T`.
    unsafe { core::slice::from_raw_parts(items.as_ptr().cast(), items.len()) }
}

/// `items` as the wire type they wrap (the same memory).
pub fn unwrap<T>(items: &[Shm<T>]) -> &[T] {
    // SAFETY: `Shm<T>` is `repr(transparent)` over `T`.
    unsafe { core::slice::from_raw_parts(items.as_ptr().cast(), items.len()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_explicit() {
        unsafe {
            assert_eq!(<Shm<SnapshotHeader> as ZeroCopySend>::type_name(), "mrldm::SnapshotHeader");
            assert_eq!(<Shm<AgentState> as ZeroCopySend>::type_name(), "mrldm::AgentState");
            assert_eq!(<Shm<ResponseHeader> as ZeroCopySend>::type_name(), "mrldm::ResponseHeader");
            assert_eq!(<Shm<AgentCommand> as ZeroCopySend>::type_name(), "mrldm::AgentCommand");
        }
    }
}
