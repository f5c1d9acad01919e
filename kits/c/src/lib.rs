//! The C ABI of the mrldm host client: a vehicle-dynamics host written in C
//! (CarMaker's User.c, a custom rig) connects to `mrldm serve`, sends a
//! snapshot per step with a deadline in nanoseconds, and reads the answer.
//!
//! Every function returns a status code ([`MRLDM_OK`] ...), and
//! [`mrldm_last_error`] gives the message of the last failure. A step
//! copies the response into caller-owned memory and allocates nothing of
//! its own. The wire structs are those of `mrldm-wire` (wire/README.md), laid
//! out identically in `include/mrldm_host.h`.
//!
//! What it may depend on: `mrldm-wire`, `mrldm-road` (the road's rules) and `mrldm-shm` alone (and bitflags for its
//! compile-time checks); a C host links nothing of the model or the
//! service.

#![warn(missing_docs)]
#![allow(clippy::missing_safety_doc)]

use std::ffi::{c_char, CStr, CString};
use std::time::{Duration, Instant};

use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{AgentCommand, AgentState, ResponseHeader, SnapshotHeader, StepError, WaitMode};

/// Success.
pub const MRLDM_OK: i32 = 0;
/// No response by the deadline: apply your own fallback and carry on.
pub const MRLDM_TIMEOUT: i32 = 1;
/// No service is connected under the prefix.
pub const MRLDM_SERVICE_GONE: i32 = 2;
/// An argument was invalid (null pointer, bad prefix, buffer too small).
pub const MRLDM_INVALID: i32 = 3;
/// The shared-memory transport failed.
pub const MRLDM_TRANSPORT: i32 = 4;

/// Agent flag bits (`AgentState.flags`): the service answers for the agent.
pub const MRLDM_AGENT_CONTROLLED: u32 = 1 << 0;
/// Agent flag bits: the agent is merging from a ramp.
pub const MRLDM_AGENT_MERGING: u32 = 1 << 1;
/// Snapshot status bit (`ResponseHeader.status`): time went backwards; held.
pub const MRLDM_SNAPSHOT_TIME_BACKWARDS: u32 = 1 << 0;
/// Snapshot status bit: the sequence did not increase; held.
pub const MRLDM_SNAPSHOT_REPEATED_SEQUENCE: u32 = 1 << 1;
/// Snapshot status bit: more agents than the capacity; the rest dropped.
pub const MRLDM_SNAPSHOT_OVER_CAPACITY: u32 = 1 << 2;
/// Snapshot status bit: a bad dt or time; held.
pub const MRLDM_SNAPSHOT_INVALID_HEADER: u32 = 1 << 3;
/// Snapshot status bit: another protocol version; nothing computed.
pub const MRLDM_SNAPSHOT_PROTOCOL_MISMATCH: u32 = 1 << 4;
/// Snapshot status bit: at least one agent has a non-OK status.
pub const MRLDM_SNAPSHOT_AGENT_FAULTS: u32 = 1 << 5;
/// Snapshot status bit: the sample claims more agents than its shared memory holds; nothing read.
pub const MRLDM_SNAPSHOT_INVALID_LENGTH: u32 = 1 << 6;
/// Snapshot status bit: the road description breaks a rule ([`mrldm_check_road`] says which); held.
pub const MRLDM_SNAPSHOT_INVALID_ROAD: u32 = 1 << 7;

// The bits above are the wire contract's (cbindgen cannot evaluate the
// bitflags): a change there fails to compile here.
const _: () = {
    use mrldm_wire::{AgentFlags as F, SnapshotStatus as S};
    assert!(MRLDM_AGENT_CONTROLLED == F::CONTROLLED.bits() && MRLDM_AGENT_MERGING == F::MERGING.bits());
    assert!(F::all().bits() == MRLDM_AGENT_CONTROLLED | MRLDM_AGENT_MERGING);
    assert!(MRLDM_SNAPSHOT_TIME_BACKWARDS == S::TIME_BACKWARDS.bits());
    assert!(MRLDM_SNAPSHOT_REPEATED_SEQUENCE == S::REPEATED_SEQUENCE.bits());
    assert!(MRLDM_SNAPSHOT_OVER_CAPACITY == S::OVER_CAPACITY.bits());
    assert!(MRLDM_SNAPSHOT_INVALID_HEADER == S::INVALID_HEADER.bits());
    assert!(MRLDM_SNAPSHOT_PROTOCOL_MISMATCH == S::PROTOCOL_MISMATCH.bits());
    assert!(MRLDM_SNAPSHOT_AGENT_FAULTS == S::AGENT_FAULTS.bits());
    assert!(MRLDM_SNAPSHOT_INVALID_LENGTH == S::INVALID_LENGTH.bits());
    assert!(MRLDM_SNAPSHOT_INVALID_ROAD == S::INVALID_ROAD.bits());
    assert!(S::all().bits() == (1 << 8) - 1);
};

/// Wait modes for [`mrldm_connect`].
pub const MRLDM_WAIT_SPIN: u32 = 0;
/// Poll, then sleep.
pub const MRLDM_WAIT_HYBRID: u32 = 1;
/// Sleep on an event.
pub const MRLDM_WAIT_EVENT: u32 = 2;

/// A connection; opaque to C.
pub struct MrldmHost {
    client: HostClient,
    error: CString,
}

thread_local! {
    static CONNECT_ERROR: std::cell::RefCell<CString> = std::cell::RefCell::new(CString::default());
}

fn set_error(host: Option<&mut MrldmHost>, message: String) {
    let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
    match host {
        Some(h) => h.error = text,
        None => CONNECT_ERROR.with(|e| *e.borrow_mut() = text),
    }
}

/// Connects to the service under `prefix` (NUL-terminated) and waits up to
/// `connect_timeout_ns` for it. `max_agents` is the most agents a snapshot
/// will carry. On success `*out` holds the connection.
#[no_mangle]
pub unsafe extern "C" fn mrldm_connect(
    prefix: *const c_char,
    max_agents: u32,
    wait_mode: u32,
    connect_timeout_ns: u64,
    out: *mut *mut MrldmHost,
) -> i32 {
    if prefix.is_null() || out.is_null() {
        set_error(None, "mrldm_connect: prefix and out must not be null".into());
        return MRLDM_INVALID;
    }
    // SAFETY: checked non-null; the caller passes a NUL-terminated string.
    let Ok(prefix) = unsafe { CStr::from_ptr(prefix) }.to_str() else {
        set_error(None, "mrldm_connect: prefix is not UTF-8".into());
        return MRLDM_INVALID;
    };
    let wait = match wait_mode {
        MRLDM_WAIT_SPIN => WaitMode::Spin,
        MRLDM_WAIT_HYBRID => WaitMode::Hybrid,
        MRLDM_WAIT_EVENT => WaitMode::Event,
        other => {
            set_error(None, format!("mrldm_connect: wait mode {other} is not 0, 1 or 2"));
            return MRLDM_INVALID;
        }
    };
    let options = ClientOptions { max_agents: max_agents.max(1) as usize, wait, ..ClientOptions::default() };
    let mut client = match HostClient::connect(prefix, options) {
        Ok(c) => c,
        Err(e) => {
            set_error(None, format!("mrldm_connect: {e}"));
            return match e {
                mrldm_shm::IpcError::InvalidPrefix(_) => MRLDM_INVALID,
                _ => MRLDM_TRANSPORT,
            };
        }
    };
    if client.wait_for_service(Duration::from_nanos(connect_timeout_ns)).is_err() {
        set_error(None, format!("mrldm_connect: no service under prefix {prefix:?}"));
        return MRLDM_SERVICE_GONE;
    }
    let host = Box::new(MrldmHost { client, error: CString::default() });
    // SAFETY: checked non-null.
    unsafe { *out = Box::into_raw(host) };
    MRLDM_OK
}

/// Sends `header` and `agents[0..agent_count]`, and waits until
/// `deadline_ns` from now at most. On [`MRLDM_OK`] the response header is
/// written to `*response` and its commands to `commands[0..*command_count]`
/// (`command_capacity` entries available; [`MRLDM_INVALID`] if too few).
#[no_mangle]
pub unsafe extern "C" fn mrldm_step(
    host: *mut MrldmHost,
    header: *const SnapshotHeader,
    agents: *const AgentState,
    agent_count: u32,
    deadline_ns: u64,
    response: *mut ResponseHeader,
    commands: *mut AgentCommand,
    command_capacity: u32,
    command_count: *mut u32,
) -> i32 {
    let deadline = Instant::now() + Duration::from_nanos(deadline_ns);
    // SAFETY: null-checked; the caller owns the host it got from mrldm_connect.
    let Some(host) = (unsafe { host.as_mut() }) else { return MRLDM_INVALID };
    if header.is_null() || response.is_null() || command_count.is_null() || (agent_count > 0 && agents.is_null()) {
        set_error(Some(host), "mrldm_step: null pointer".into());
        return MRLDM_INVALID;
    }
    // SAFETY: checked non-null; the caller provides `agent_count` agents.
    // `from_raw_parts` needs a non-null pointer even for no agents, and C
    // callers pass NULL for an empty array: take the empty slice instead.
    let h = unsafe { &*header };
    let a =
        if agent_count == 0 { &[][..] } else { unsafe { std::slice::from_raw_parts(agents, agent_count as usize) } };
    match host.client.step(h, a, deadline) {
        Ok(r) => {
            let n = r.agents().len();
            if n > command_capacity as usize || (n > 0 && commands.is_null()) {
                set_error(Some(host), format!("mrldm_step: {n} commands, room for {command_capacity}"));
                return MRLDM_INVALID;
            }
            // SAFETY: checked non-null and large enough; no copy of zero
            // commands, for which `commands` may be NULL.
            unsafe {
                *response = *r.header();
                if n > 0 {
                    std::ptr::copy_nonoverlapping(r.agents().as_ptr(), commands, n);
                }
                *command_count = n as u32;
            }
            MRLDM_OK
        }
        Err(StepError::Timeout) => MRLDM_TIMEOUT,
        Err(StepError::ServiceGone) => MRLDM_SERVICE_GONE,
        Err(e) => {
            set_error(Some(host), format!("mrldm_step: {e}"));
            MRLDM_TRANSPORT
        }
    }
}

/// Cleans up after crashed peers and tells whether a service is connected
/// (1) or not (0). Slow (file system): call it after timeouts, off the
/// deadline.
#[no_mangle]
pub unsafe extern "C" fn mrldm_check_service(host: *mut MrldmHost) -> i32 {
    // SAFETY: null-checked; owned by the caller.
    match unsafe { host.as_mut() } {
        Some(h) => i32::from(h.client.check_service()),
        None => 0,
    }
}

/// 1 once SIGINT or SIGTERM has arrived (iceoryx2 takes these signals over:
/// a host must poll this and stop by itself), else 0.
#[no_mangle]
pub extern "C" fn mrldm_termination_requested() -> i32 {
    i32::from(mrldm_shm::signals::termination_requested())
}

/// The message of the last failure on `host` (or of the last failed
/// [`mrldm_connect`] on this thread when `host` is null). Valid until the
/// next call on the same host.
#[no_mangle]
pub unsafe extern "C" fn mrldm_last_error(host: *const MrldmHost) -> *const c_char {
    // SAFETY: null-checked; owned by the caller.
    match unsafe { host.as_ref() } {
        Some(h) => h.error.as_ptr(),
        None => CONNECT_ERROR.with(|e| e.borrow().as_ptr()),
    }
}

/// Checks the road of `header` (its `lane_count` and `lanes`) by the
/// service's rules, without a service: [`MRLDM_OK`] when the service will
/// take it, else [`MRLDM_INVALID`] with the first broken rule in
/// `mrldm_last_error(NULL)` (the lane, its id and why). Check a road once,
/// when you build it.
#[no_mangle]
pub unsafe extern "C" fn mrldm_check_road(header: *const SnapshotHeader) -> i32 {
    // SAFETY: null-checked; the caller passes a SnapshotHeader.
    let Some(header) = (unsafe { header.as_ref() }) else {
        set_error(None, "mrldm_check_road: header must not be null".into());
        return MRLDM_INVALID;
    };
    match mrldm_road::SoundRoad::of_header(header).error() {
        None => MRLDM_OK,
        Some(e) => {
            set_error(None, format!("mrldm_check_road: {e}"));
            MRLDM_INVALID
        }
    }
}

/// Closes a connection (null is ignored).
#[no_mangle]
pub unsafe extern "C" fn mrldm_close(host: *mut MrldmHost) {
    if !host.is_null() {
        // SAFETY: from mrldm_connect, closed once.
        drop(unsafe { Box::from_raw(host) });
    }
}

/// The protocol version these structs describe.
#[no_mangle]
pub extern "C" fn mrldm_protocol_version() -> u32 {
    mrldm_wire::PROTOCOL_VERSION
}

/// The library's version, "MAJOR.MINOR.PATCH" (the release's: the same as
/// `mrldm --version` and the pkg-config file's), NUL-terminated, static.
#[no_mangle]
pub extern "C" fn mrldm_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}
