//! The accessor column of the variable table: where each variable's values
//! live in an [`Instance`], how they are read, and for the settable ones how
//! a value is checked and written. [`Instance::get`] and [`Instance::set`]
//! serve every `fmi3Get*`/`fmi3Set*` call from it, so a variable is named
//! once, in its row of [`crate::variables::VARIABLES`].

use std::ffi::{c_char, CString};

use mrldm_wire::{AgentState, Lane, MAX_LANES};

use crate::instance::Instance;
use crate::variables::{Kind, Variable, MAX_CAPACITY};

/// Reads a variable's values into the importer's array (its length checked).
pub type Get<T> = fn(&Instance, &mut [T]);
/// Checks the values of a set before anything is written: the reason
/// (without the call's name) when one is refused.
pub type Check<T> = fn(&Instance, &Variable, &[T]) -> Result<(), String>;
/// Writes checked values.
pub type Put<T> = fn(&mut Instance, &[T]);

/// How a variable is read and, if it may be set, checked and written; the
/// variant is the C API type that reaches it.
#[derive(Debug, Clone, Copy)]
pub enum Access {
    /// `fmi3GetFloat64`/`fmi3SetFloat64`.
    Float64(Get<f64>, Option<(Check<f64>, Put<f64>)>),
    /// `fmi3GetInt32`/`fmi3SetInt32`.
    Int32(Get<i32>, Option<(Check<i32>, Put<i32>)>),
    /// `fmi3GetUInt32`/`fmi3SetUInt32`.
    UInt32(Get<u32>, Option<(Check<u32>, Put<u32>)>),
    /// `fmi3GetUInt64`/`fmi3SetUInt64`.
    UInt64(Get<u64>, Option<(Check<u64>, Put<u64>)>),
    /// `fmi3GetInt64`/`fmi3SetInt64` (enumerations).
    Int64(Get<i64>, Option<(Check<i64>, Put<i64>)>),
    /// `fmi3GetString`/`fmi3SetString`: pointers into the instance out,
    /// owned strings in.
    String(Get<*const c_char>, Option<(Check<CString>, Put<CString>)>),
}

/// One C API type: the values it reads and writes and its variant of
/// [`Access`].
pub trait Api {
    /// Its name in the C functions (`Float64` in `fmi3GetFloat64`).
    const NAME: &'static str;
    /// Its getter's name (`fmi3GetFloat64`).
    const GET: &'static str;
    /// Its setter's name (`fmi3SetFloat64`).
    const SET: &'static str;
    /// What `fmi3Set*` passes in.
    type In;
    /// What `fmi3Get*` writes out.
    type Out;
    /// The reader and writer of `access`, if it is of this type.
    #[allow(clippy::type_complexity)] // the two halves of one row
    fn of(access: &Access) -> Option<(Get<Self::Out>, Option<(Check<Self::In>, Put<Self::In>)>)>;
}

macro_rules! api {
    ($marker:ident, $in:ty, $out:ty) => {
        #[doc = concat!("The `fmi3Get", stringify!($marker), "`/`fmi3Set", stringify!($marker), "` type.")]
        pub struct $marker;

        impl Api for $marker {
            const NAME: &'static str = stringify!($marker);
            const GET: &'static str = concat!("fmi3Get", stringify!($marker));
            const SET: &'static str = concat!("fmi3Set", stringify!($marker));
            type In = $in;
            type Out = $out;
            fn of(access: &Access) -> Option<(Get<$out>, Option<(Check<$in>, Put<$in>)>)> {
                match *access {
                    Access::$marker(get, set) => Some((get, set)),
                    _ => None,
                }
            }
        }
    };
}

/// The C API types, as type parameters of [`Instance::get`] and [`Instance::set`].
pub mod api {
    use super::*;
    api!(Float64, f64, f64);
    api!(Int32, i32, i32);
    api!(UInt32, u32, u32);
    api!(UInt64, u64, u64);
    api!(Int64, i64, i64);
    api!(String, CString, *const c_char);
}

impl Access {
    /// The C API type that reaches it.
    pub fn api(&self) -> &'static str {
        match self {
            Access::Float64(..) => api::Float64::NAME,
            Access::Int32(..) => api::Int32::NAME,
            Access::UInt32(..) => api::UInt32::NAME,
            Access::UInt64(..) => api::UInt64::NAME,
            Access::Int64(..) => api::Int64::NAME,
            Access::String(..) => api::String::NAME,
        }
    }

    /// Whether it may be set at all (its causality says when).
    pub fn settable(&self) -> bool {
        match self {
            Access::Float64(_, s) => s.is_some(),
            Access::Int32(_, s) => s.is_some(),
            Access::UInt32(_, s) => s.is_some(),
            Access::UInt64(_, s) => s.is_some(),
            Access::Int64(_, s) => s.is_some(),
            Access::String(_, s) => s.is_some(),
        }
    }
}

/// Every value accepted.
pub fn any<T>(_: &Instance, _: &Variable, _: &[T]) -> Result<(), String> {
    Ok(())
}

/// The first of `xs` that `ok` refuses, as the set's refusal.
fn each_value(v: &Variable, xs: &[f64], ok: impl Fn(f64) -> bool) -> Result<(), String> {
    match xs.iter().enumerate().find(|(_, &x)| !ok(x)) {
        None => Ok(()),
        Some((i, x)) => {
            let at = if xs.len() > 1 { format!("[{i}]") } else { String::new() };
            Err(format!("{}{at} = {x} is not allowed ({})", v.name, v.description))
        }
    }
}

/// Finite values only.
pub fn finite(_: &Instance, v: &Variable, xs: &[f64]) -> Result<(), String> {
    each_value(v, xs, f64::is_finite)
}

/// Finite or infinite, never NaN (a main lane's end).
pub fn not_nan(_: &Instance, v: &Variable, xs: &[f64]) -> Result<(), String> {
    each_value(v, xs, |x| !x.is_nan())
}

/// Finite and >= 0.
pub fn non_negative(_: &Instance, v: &Variable, xs: &[f64]) -> Result<(), String> {
    each_value(v, xs, |x| x.is_finite() && x >= 0.0)
}

/// A deadline: 0 < x <= 10 s.
pub fn deadline(_: &Instance, v: &Variable, xs: &[f64]) -> Result<(), String> {
    each_value(v, xs, |x| x > 0.0 && x <= 10.0)
}

/// A connect timeout: 0 to 600 s.
pub fn connect_timeout(_: &Instance, v: &Variable, xs: &[f64]) -> Result<(), String> {
    each_value(v, xs, |x| (0.0..=600.0).contains(&x))
}

/// 1 to [`MAX_CAPACITY`] slots.
pub fn capacity(_: &Instance, _: &Variable, x: &[u32]) -> Result<(), String> {
    match x[0] {
        n if n == 0 || n as usize > MAX_CAPACITY => Err(format!("capacity = {n}: must be 1 to {MAX_CAPACITY}")),
        _ => Ok(()),
    }
}

/// At most [`MAX_LANES`] lanes.
pub fn lane_count(_: &Instance, _: &Variable, x: &[u32]) -> Result<(), String> {
    match x[0] {
        n if n as usize > MAX_LANES => Err(format!("lane_count = {n}: at most {MAX_LANES}")),
        _ => Ok(()),
    }
}

/// At most the instance's capacity.
pub fn agent_count(i: &Instance, _: &Variable, x: &[u32]) -> Result<(), String> {
    match x[0] {
        n if n as usize > i.params.capacity => {
            Err(format!("agent_count = {n}: more than capacity {}", i.params.capacity))
        }
        _ => Ok(()),
    }
}

/// One of the variable's enumeration items.
pub fn item(_: &Instance, v: &Variable, xs: &[i64]) -> Result<(), String> {
    let Kind::Enum(t) = v.kind else { return Ok(()) };
    match xs.iter().enumerate().find(|(_, x)| !t.contains(**x)) {
        None => Ok(()),
        Some((i, x)) => {
            let at = if xs.len() > 1 { format!("[{i}]") } else { String::new() };
            let items: Vec<String> = t.items().iter().map(|(name, v)| format!("{v} {name}")).collect();
            Err(format!("{}{at} = {x} is not a {} ({})", v.name, t.name(), items.join(", ")))
        }
    }
}

/// An iceoryx2 prefix the service could serve under.
pub fn prefix(_: &Instance, _: &Variable, x: &[CString]) -> Result<(), String> {
    let p = x[0].to_string_lossy();
    mrldm_wire::check_prefix(&p).map_err(|e| format!("prefix {p:?}: {e}"))
}

/// Copies `f` of each item into `out`.
pub fn get_each<S, T>(items: &[S], out: &mut [T], f: impl Fn(&S) -> T) {
    for (o, item) in out.iter_mut().zip(items) {
        *o = f(item);
    }
}

/// Writes `x` into each lane with `f`.
pub fn set_lanes<T: Copy>(lanes: &mut [Lane; MAX_LANES], x: &[T], f: impl Fn(&mut Lane, T)) {
    for (l, &x) in lanes.iter_mut().zip(x) {
        f(l, x);
    }
}

/// Writes `x` into each agent slot with `f`.
pub fn set_agents<T: Copy>(agents: &mut [AgentState], x: &[T], f: impl Fn(&mut AgentState, T)) {
    for (a, &x) in agents.iter_mut().zip(x) {
        f(a, x);
    }
}

/// A per-slot input: `agent!(Float64, s_m, finite)` reads and writes the
/// field `s_m` of each agent slot, checking with `finite`.
macro_rules! agent {
    ($api:ident, $field:ident, $check:expr) => {
        $crate::access::Access::$api(
            |i, o| $crate::access::get_each(&i.agents, o, |a| a.$field),
            Some(($check, |i, x| $crate::access::set_agents(&mut i.agents, x, |a, x| a.$field = x))),
        )
    };
}

/// A per-lane input, as [`agent`] for the road description's lanes.
macro_rules! lane {
    ($api:ident, $field:ident, $check:expr) => {
        $crate::access::Access::$api(
            |i, o| $crate::access::get_each(&i.header.lanes, o, |l| l.$field),
            Some(($check, |i, x| $crate::access::set_lanes(&mut i.header.lanes, x, |l, x| l.$field = x))),
        )
    };
}

/// A per-slot output: `output!(Float64, acceleration)` copies out that array.
macro_rules! output {
    ($api:ident, $($field:tt)+) => {
        $crate::access::Access::$api(|i, o| o.copy_from_slice(&i.out.$($field)+), None)
    };
}

/// A scalar: `scalar!(Float64, |i| i.time_s)` is read-only;
/// `scalar!(Float64, params.deadline_s, check)` is a settable field.
macro_rules! scalar {
    ($api:ident, $read:expr) => {
        $crate::access::Access::$api(|i, o| o[0] = ($read)(i), None)
    };
    ($api:ident, $($field:ident).+, $check:expr) => {
        $crate::access::Access::$api(|i, o| o[0] = i.$($field).+, Some(($check, |i, x| i.$($field).+ = x[0])))
    };
}

pub(crate) use {agent, lane, output, scalar};
