//! The FMI 2.0 co-simulation C API, exported unprefixed: every function of
//! `fmi2Functions.h`; the ones a co-simulation FMU without FMU state,
//! derivatives or asynchronous steps does not support refuse with
//! `fmi2Error` and a logged message. A panic is caught and reported as
//! `fmi2Fatal`, never unwound into the importer.
//!
//! # Safety
//!
//! These functions are called by an FMI importer with the pointers the
//! standard describes: a component returned by [`fmi2Instantiate`] and not
//! yet freed, and arrays of the lengths passed beside them. A NULL
//! component or a NULL array of non-zero length is refused, not
//! dereferenced. The SensorView's address and size are checked before a
//! byte is read ([`crate::memory`]): a zero address or size is OSMP's "no
//! valid buffer"; a negative size, an address outside user space or bytes
//! that are not readable memory give `fmi2Warning` and an empty
//! TrafficUpdate, and the next step goes on.
#![allow(clippy::missing_safety_doc, non_snake_case)]

use std::ffi::{c_char, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use crate::instance::{Input, Instance, Note};
use crate::variables::{vr, GUID};

/// `fmi2Status`.
pub type Status = i32;
/// `fmi2OK`.
pub const OK: Status = 0;
/// `fmi2Warning`.
pub const WARNING: Status = 1;
/// `fmi2Error`.
pub const ERROR: Status = 3;
/// `fmi2Fatal`.
pub const FATAL: Status = 4;

/// `fmi2CallbackLogger` (variadic: the message is a printf format).
pub type Logger = Option<unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...)>;

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    /// The logger.
    pub logger: Logger,
    /// `allocateMemory` (not used).
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    /// `freeMemory` (not used).
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    /// `stepFinished` (not used: steps are synchronous).
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    /// The importer's environment pointer, passed back to the logger.
    pub component_environment: *mut c_void,
}

/// Where an instance is in the FMI 2.0 co-simulation state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Instantiated,
    Initialization,
    Step,
    Terminated,
}

/// An instance, its phase and the importer's logger.
pub struct Handle {
    instance: Instance,
    name: CString,
    phase: Phase,
    time_s: f64,
    logger: Logger,
    environment: *mut c_void,
    logging_on: bool,
    /// The string parameters, as the importer reads them back.
    strings: [CString; 3],
    /// The input's lo, hi and size as set.
    input: [i32; 3],
    /// The SensorView's bytes, copied from the importer's buffer.
    bytes: Vec<u8>,
}

impl Handle {
    fn log(&self, status: Status, category: &CStr, message: &str) {
        if status < ERROR && !self.logging_on {
            return;
        }
        if let Some(f) = self.logger {
            let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
            // SAFETY: the importer's callback; "%s" keeps the text out of
            // the format.
            unsafe {
                f(self.environment, self.name.as_ptr(), status, category.as_ptr(), c"%s".as_ptr(), text.as_ptr())
            };
        }
    }

    fn refuse(&self, message: &str) -> Status {
        self.log(ERROR, c"logStatusError", message);
        ERROR
    }

    fn allowed(&self, call: &str, phases: &[Phase]) -> Result<(), Status> {
        if phases.contains(&self.phase) {
            Ok(())
        } else {
            Err(self.refuse(&format!("{call}: not allowed in {:?} (allowed in {phases:?})", self.phase)))
        }
    }
}

/// Runs `f` on the handle behind `c`, catching panics.
unsafe fn with(c: *mut c_void, f: impl FnOnce(&mut Handle) -> Status) -> Status {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: a non-NULL component is one of ours (the caller's contract).
    let h = unsafe { &mut *(c as *mut Handle) };
    match catch_unwind(AssertUnwindSafe(|| f(h))) {
        Ok(s) => s,
        Err(_) => {
            h.log(FATAL, c"logStatusError", "internal error (a panic); the instance is unusable");
            FATAL
        }
    }
}

unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the importer passes arrays of the length beside them.
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: as `slice`.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// The path of a `file:` URI (percent-escapes decoded), or the text itself.
fn uri_path(uri: &str) -> PathBuf {
    let rest = uri.strip_prefix("file://").or_else(|| uri.strip_prefix("file:")).unwrap_or(uri);
    let rest = if let Some(r) = rest.strip_prefix("localhost/") { format!("/{r}") } else { rest.to_string() };
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            if let Ok(b) = u8::from_str_radix(&rest[i + 1..i + 3], 16) {
                out.push(b);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    PathBuf::from(String::from_utf8_lossy(&out).into_owned())
}

/// `fmi2GetTypesPlatform`.
#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// `fmi2GetVersion`.
#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// `fmi2Instantiate`: co-simulation only; `fmuGUID` must be this build's.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: i32,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: i32,
    logging_on: i32,
) -> *mut c_void {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: the importer passes NUL-terminated strings.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let (logger, environment) = if functions.is_null() {
        (None, std::ptr::null_mut())
    } else {
        // SAFETY: a non-NULL callback struct, as the standard requires.
        let f = unsafe { &*functions };
        (f.logger, f.component_environment)
    };
    let name = text(instance_name);
    let handle = Box::new(Handle {
        instance: Instance::new(&name, &uri_path(&text(resource_location))),
        name: CString::new(name.replace('\0', " ")).unwrap_or_default(),
        phase: Phase::Instantiated,
        time_s: 0.0,
        logger,
        environment,
        logging_on: logging_on != 0,
        strings: [CString::default(), CString::default(), CString::default()],
        input: [0; 3],
        bytes: Vec::new(),
    });
    if functions.is_null() || logger.is_none() {
        // FMI 2.0: the callback functions, the logger among them, are
        // required; there is no one to tell.
        return std::ptr::null_mut();
    }
    if instance_name.is_null() {
        handle.refuse("fmi2Instantiate: instanceName is NULL (FMI 2.0 requires a name)");
        return std::ptr::null_mut();
    }
    if fmu_type != 1 {
        handle.refuse("fmi2Instantiate: this FMU is for co-simulation only (fmi2CoSimulation)");
        return std::ptr::null_mut();
    }
    if text(guid) != GUID {
        handle.refuse(&format!("fmi2Instantiate: GUID {:?} is not this FMU's {GUID:?}", text(guid)));
        return std::ptr::null_mut();
    }
    Box::into_raw(handle) as *mut c_void
}

/// `fmi2FreeInstance`.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: ours, from fmi2Instantiate, freed once (the caller's contract).
        drop(unsafe { Box::from_raw(c as *mut Handle) });
    }
}

/// The log categories of the model description.
pub const LOG_CATEGORIES: [&str; 3] = ["logEvents", "logStatusWarning", "logStatusError"];

/// `fmi2SetDebugLogging`: on or off; `n` categories named (0: all), each
/// one of [`LOG_CATEGORIES`]. The FMU logs by severity, so naming any
/// category switches logging as a whole.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    on: i32,
    n: usize,
    categories: *const *const c_char,
) -> Status {
    unsafe {
        with(c, |h| {
            let Some(names) = slice(categories, n) else {
                return h.refuse(&format!("fmi2SetDebugLogging: nCategories is {n} but categories is NULL"));
            };
            for &name in names {
                if name.is_null() {
                    return h.refuse("fmi2SetDebugLogging: a NULL category name");
                }
                // SAFETY: NUL-terminated strings from the importer.
                let name = CStr::from_ptr(name).to_string_lossy();
                if !LOG_CATEGORIES.contains(&name.as_ref()) {
                    return h.refuse(&format!(
                        "fmi2SetDebugLogging: {name:?} is not a log category of this FMU ({LOG_CATEGORIES:?})"
                    ));
                }
            }
            h.logging_on = on != 0;
            OK
        })
    }
}

/// `fmi2SetupExperiment`: the start time.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tolerance_defined: i32,
    _tolerance: f64,
    start: f64,
    _stop_defined: i32,
    _stop: f64,
) -> Status {
    unsafe {
        with(c, |h| {
            if let Err(s) = h.allowed("fmi2SetupExperiment", &[Phase::Instantiated]) {
                return s;
            }
            if !start.is_finite() {
                return h.refuse(&format!("fmi2SetupExperiment: startTime {start} is not finite"));
            }
            h.time_s = start;
            OK
        })
    }
}

/// `fmi2EnterInitializationMode`.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Status {
    unsafe {
        with(c, |h| {
            if let Err(s) = h.allowed("fmi2EnterInitializationMode", &[Phase::Instantiated]) {
                return s;
            }
            h.phase = Phase::Initialization;
            OK
        })
    }
}

/// `fmi2ExitInitializationMode`: reads the configuration, builds the stepper.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Status {
    unsafe {
        with(c, |h| {
            if let Err(s) = h.allowed("fmi2ExitInitializationMode", &[Phase::Initialization]) {
                return s;
            }
            match h.instance.initialise() {
                Ok(note) => {
                    h.log(OK, c"logEvents", &note);
                    h.phase = Phase::Step;
                    OK
                }
                Err(e) => h.refuse(&e.0),
            }
        })
    }
}

/// `fmi2Terminate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Status {
    unsafe {
        with(c, |h| {
            if let Err(s) = h.allowed("fmi2Terminate", &[Phase::Step, Phase::Initialization]) {
                return s;
            }
            h.phase = Phase::Terminated;
            OK
        })
    }
}

/// `fmi2Reset`: back to instantiated, parameters at their defaults.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Status {
    unsafe {
        with(c, |h| {
            let name = h.instance.name.clone();
            let resources = h.instance.resources().to_path_buf();
            h.instance = Instance::new(&name, &resources);
            h.phase = Phase::Instantiated;
            h.time_s = 0.0;
            h.strings = [CString::default(), CString::default(), CString::default()];
            h.input = [0; 3];
            OK
        })
    }
}

/// `fmi2DoStep`: one step from `t` over `h` on the SensorView set.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: *mut c_void, t: f64, dt: f64, _no_set_prior: i32) -> Status {
    unsafe {
        with(c, |h| {
            if let Err(s) = h.allowed("fmi2DoStep", &[Phase::Step]) {
                return s;
            }
            if !(dt.is_finite() && dt > 0.0) {
                return h.refuse(&format!("fmi2DoStep: communicationStepSize {dt} is not a positive finite number"));
            }
            if !t.is_finite() || (t - h.time_s).abs() > 1e-9 * h.time_s.abs().max(1.0) {
                return h.refuse(&format!(
                    "fmi2DoStep: currentCommunicationPoint {t} is not the FMU's time {} (steps must follow each other)",
                    h.time_s
                ));
            }
            let [lo, hi, size] = h.input;
            let address = (u64::from(hi as u32) << 32) | u64::from(lo as u32);
            let mut bytes = std::mem::take(&mut h.bytes);
            let why;
            let view = if address == 0 || size == 0 {
                Input::Absent
            } else {
                match crate::memory::copy_in(address, i64::from(size), &mut bytes) {
                    Ok(()) => Input::Bytes(&bytes),
                    Err(e) => {
                        why = format!("base.hi {hi:#x}, base.lo {lo:#x}, size {size}: {e}");
                        Input::Bad(&why)
                    }
                }
            };
            let notes = h.instance.step(t, dt, view);
            h.bytes = bytes;
            h.time_s = t + dt;
            let mut status = OK;
            for Note::Warning(n) in notes {
                h.log(WARNING, c"logStatusWarning", &n);
                status = WARNING;
            }
            status
        })
    }
}

/// `fmi2CancelStep`: steps are synchronous, there is nothing to cancel.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> Status {
    unsafe { with(c, |h| h.refuse("fmi2CancelStep: steps are synchronous (no asynchronous doStep)")) }
}

/// `fmi2GetInteger`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(c: *mut c_void, vrs: *const u32, n: usize, values: *mut i32) -> Status {
    unsafe {
        with(c, |h| {
            let (Some(vrs), Some(values)) = (slice(vrs, n), slice_mut(values, n)) else {
                return h.refuse("fmi2GetInteger: a NULL array");
            };
            let (address, size) = h.instance.output();
            for (&r, out) in vrs.iter().zip(values) {
                *out = match r {
                    vr::SENSOR_VIEW_LO => h.input[0],
                    vr::SENSOR_VIEW_HI => h.input[1],
                    vr::SENSOR_VIEW_SIZE => h.input[2],
                    vr::TRAFFIC_UPDATE_LO => address as u32 as i32,
                    vr::TRAFFIC_UPDATE_HI => (address >> 32) as u32 as i32,
                    vr::TRAFFIC_UPDATE_SIZE => size,
                    vr::SEED => h.instance.params.seed as i32,
                    vr::PROFILE => h.instance.params.profile as i32,
                    vr::DECISION => h.instance.answered.map_or(0, |a| a.decision as i32),
                    vr::STATUS => h.instance.answered.map_or(-1, |a| a.status as i32),
                    _ => return h.refuse(&format!("fmi2GetInteger: no Integer variable has value reference {r}")),
                };
            }
            OK
        })
    }
}

/// `fmi2SetInteger`: the SensorView's address and size; the parameters
/// before initialisation ends.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(c: *mut c_void, vrs: *const u32, n: usize, values: *const i32) -> Status {
    unsafe {
        with(c, |h| {
            let (Some(vrs), Some(values)) = (slice(vrs, n), slice(values, n)) else {
                return h.refuse("fmi2SetInteger: a NULL array");
            };
            let parameters = matches!(h.phase, Phase::Instantiated | Phase::Initialization);
            for (&r, &x) in vrs.iter().zip(values) {
                let ok = match r {
                    vr::SENSOR_VIEW_LO | vr::SENSOR_VIEW_HI | vr::SENSOR_VIEW_SIZE => true,
                    vr::SEED | vr::PROFILE if !parameters => {
                        return h.refuse(&format!("fmi2SetInteger: parameter {r} is fixed once initialisation ends"))
                    }
                    vr::SEED => true,
                    vr::PROFILE => x >= 0,
                    _ => return h.refuse(&format!("fmi2SetInteger: no settable Integer has value reference {r}")),
                };
                if !ok {
                    return h.refuse(&format!("fmi2SetInteger: value reference {r} = {x} is not allowed"));
                }
            }
            for (&r, &x) in vrs.iter().zip(values) {
                match r {
                    vr::SENSOR_VIEW_LO => h.input[0] = x,
                    vr::SENSOR_VIEW_HI => h.input[1] = x,
                    vr::SENSOR_VIEW_SIZE => h.input[2] = x,
                    vr::SEED => h.instance.params.seed = u64::from(x as u32),
                    vr::PROFILE => h.instance.params.profile = x as u32,
                    _ => unreachable!("checked above"),
                }
            }
            OK
        })
    }
}

/// `fmi2GetReal`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(c: *mut c_void, vrs: *const u32, n: usize, values: *mut f64) -> Status {
    unsafe {
        with(c, |h| {
            let (Some(vrs), Some(values)) = (slice(vrs, n), slice_mut(values, n)) else {
                return h.refuse("fmi2GetReal: a NULL array");
            };
            for (&r, out) in vrs.iter().zip(values) {
                *out = match r {
                    vr::ACCELERATION => h.instance.answered.map_or(0.0, |a| a.accel),
                    vr::STEP_TIME => h.instance.step_time_s,
                    _ => return h.refuse(&format!("fmi2GetReal: no Real variable has value reference {r}")),
                };
            }
            OK
        })
    }
}

/// `fmi2SetReal`: this FMU has no Real inputs.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(c: *mut c_void, _vrs: *const u32, n: usize, _values: *const f64) -> Status {
    unsafe { with(c, |h| if n == 0 { OK } else { h.refuse("fmi2SetReal: this FMU has no settable Real") }) }
}

/// `fmi2GetBoolean`: this FMU has no Boolean variables.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(c: *mut c_void, _vrs: *const u32, n: usize, _values: *mut i32) -> Status {
    unsafe { with(c, |h| if n == 0 { OK } else { h.refuse("fmi2GetBoolean: this FMU has no Boolean variable") }) }
}

/// `fmi2SetBoolean`: this FMU has no Boolean variables.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(c: *mut c_void, _vrs: *const u32, n: usize, _values: *const i32) -> Status {
    unsafe { with(c, |h| if n == 0 { OK } else { h.refuse("fmi2SetBoolean: this FMU has no Boolean variable") }) }
}

/// `fmi2GetString`: pointers valid until the next set.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *mut *const c_char,
) -> Status {
    unsafe {
        with(c, |h| {
            let (Some(vrs), Some(values)) = (slice(vrs, n), slice_mut(values, n)) else {
                return h.refuse("fmi2GetString: a NULL array");
            };
            for (&r, out) in vrs.iter().zip(values) {
                *out = match r {
                    vr::CONFIG => h.strings[0].as_ptr(),
                    vr::DRIVEN_IDS => h.strings[1].as_ptr(),
                    vr::RAMP_LANE_ID => h.strings[2].as_ptr(),
                    _ => return h.refuse(&format!("fmi2GetString: no String variable has value reference {r}")),
                };
            }
            OK
        })
    }
}

/// `fmi2SetString`: the string parameters, before initialisation ends.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *const *const c_char,
) -> Status {
    unsafe {
        with(c, |h| {
            let (Some(vrs), Some(values)) = (slice(vrs, n), slice(values, n)) else {
                return h.refuse("fmi2SetString: a NULL array");
            };
            if !matches!(h.phase, Phase::Instantiated | Phase::Initialization) {
                return h.refuse("fmi2SetString: the string parameters are fixed once initialisation ends");
            }
            let mut owned = Vec::with_capacity(n);
            for (&r, &p) in vrs.iter().zip(values) {
                if !matches!(r, vr::CONFIG | vr::DRIVEN_IDS | vr::RAMP_LANE_ID) {
                    return h.refuse(&format!("fmi2SetString: no settable String has value reference {r}"));
                }
                // SAFETY: NUL-terminated strings from the importer (NULL is "").
                let s = if p.is_null() { CString::default() } else { CStr::from_ptr(p).to_owned() };
                if r == vr::RAMP_LANE_ID
                    && !s.is_empty()
                    && s.to_str().ok().and_then(|t| t.parse::<u64>().ok()).is_none()
                {
                    return h.refuse(&format!("fmi2SetString: ramp_lane_id {s:?} is not an OSI id (an integer)"));
                }
                owned.push((r, s));
            }
            for (r, s) in owned {
                let text = s.to_string_lossy().into_owned();
                match r {
                    vr::CONFIG => (h.instance.params.config, h.strings[0]) = (text, s),
                    vr::DRIVEN_IDS => (h.instance.params.driven_ids, h.strings[1]) = (text, s),
                    _ => (h.instance.params.ramp_lane_id, h.strings[2]) = (text.parse().unwrap_or(0), s),
                }
            }
            OK
        })
    }
}

/// Functions of FMU state, derivatives and status queries this FMU does
/// not support: refused with a message.
macro_rules! unsupported {
    ($($name:ident($($arg:ident: $t:ty),*)),* $(,)?) => {
        $(
            #[doc = concat!("`", stringify!($name), "`: not supported.")]
            #[no_mangle]
            pub unsafe extern "C" fn $name(c: *mut c_void, $($arg: $t),*) -> Status {
                $(let _ = $arg;)*
                unsafe { with(c, |h| h.refuse(concat!(stringify!($name), ": not supported by this FMU"))) }
            }
        )*
    };
}

unsupported!(
    fmi2GetFMUstate(state: *mut *mut c_void),
    fmi2SetFMUstate(state: *mut c_void),
    fmi2FreeFMUstate(state: *mut *mut c_void),
    fmi2SerializedFMUstateSize(state: *mut c_void, size: *mut usize),
    fmi2SerializeFMUstate(state: *mut c_void, bytes: *mut c_char, size: usize),
    fmi2DeSerializeFMUstate(bytes: *const c_char, size: usize, state: *mut *mut c_void),
    fmi2GetDirectionalDerivative(a: *const u32, na: usize, b: *const u32, nb: usize, dv: *const f64, out: *mut f64),
    fmi2SetRealInputDerivatives(vrs: *const u32, n: usize, order: *const i32, values: *const f64),
    fmi2GetRealOutputDerivatives(vrs: *const u32, n: usize, order: *const i32, values: *mut f64),
    fmi2GetStatus(kind: i32, value: *mut i32),
    fmi2GetRealStatus(kind: i32, value: *mut f64),
    fmi2GetIntegerStatus(kind: i32, value: *mut i32),
    fmi2GetBooleanStatus(kind: i32, value: *mut i32),
    fmi2GetStringStatus(kind: i32, value: *mut *const c_char),
);
