//! The FMI 3.0 C API, exported unprefixed from the shared object: every
//! function of `fmi3Functions.h`, the ones a co-simulation FMU without
//! event mode, FMU state or derivatives does not support refusing with
//! `fmi3Error` and a logged message. Each function checks its pointers,
//! converts them to slices and calls [`Instance`]; a panic is caught and
//! reported as `fmi3Fatal`, never unwound into the importer.
//!
//! # Safety
//!
//! These functions are called by an FMI importer with the pointers the
//! standard describes: an instance returned by
//! [`fmi3InstantiateCoSimulation`] and not yet freed, and arrays of the
//! lengths passed beside them. A NULL instance or a NULL array of non-zero
//! length is refused, not dereferenced.
#![allow(clippy::missing_safety_doc, non_snake_case)]

use std::ffi::{c_char, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use crate::access::api;
use crate::instance::{Instance, Refused, StepNote};
use crate::variables::INSTANTIATION_TOKEN;

/// `fmi3Status`.
pub type Status = i32;
/// `fmi3OK`.
pub const OK: Status = 0;
/// `fmi3Warning`.
pub const WARNING: Status = 1;
/// `fmi3Discard`.
pub const DISCARD: Status = 2;
/// `fmi3Error`.
pub const ERROR: Status = 3;
/// `fmi3Fatal`.
pub const FATAL: Status = 4;

/// `fmi3LogMessageCallback`.
pub type LogMessage = Option<unsafe extern "C" fn(*mut c_void, Status, *const c_char, *const c_char)>;

/// An instance and the importer's logger.
pub struct Handle {
    instance: Instance,
    environment: *mut c_void,
    logger: LogMessage,
    logging_on: bool,
}

impl Handle {
    fn log(&self, status: Status, category: &CStr, message: &str) {
        // Errors always reach the importer; the rest only with logging on.
        if status < ERROR && !self.logging_on {
            return;
        }
        log_to(self.logger, self.environment, status, category, &format!("{}: {message}", self.instance.name));
    }

    fn refuse(&self, r: Refused) -> Status {
        self.log(ERROR, c"logStatusError", &r.0);
        ERROR
    }

    fn result(&self, r: Result<(), Refused>) -> Status {
        match r {
            Ok(()) => OK,
            Err(e) => self.refuse(e),
        }
    }
}

/// Calls `f` on the instance; a refusal is logged and becomes `fmi3Error`.
fn run(h: &mut Handle, f: impl FnOnce(&mut Instance) -> Result<(), Refused>) -> Status {
    let r = f(&mut h.instance);
    h.result(r)
}

fn log_to(logger: LogMessage, environment: *mut c_void, status: Status, category: &CStr, message: &str) {
    if let Some(f) = logger {
        let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
        // SAFETY: the importer's callback, called as the standard describes.
        unsafe { f(environment, status, category.as_ptr(), text.as_ptr()) };
    }
}

/// Runs `f` on the instance behind `instance`, catching panics.
unsafe fn with(instance: *mut c_void, f: impl FnOnce(&mut Handle) -> Status) -> Status {
    if instance.is_null() {
        return ERROR;
    }
    // SAFETY: a non-NULL instance is one of ours (the caller's contract).
    let handle = unsafe { &mut *(instance as *mut Handle) };
    match catch_unwind(AssertUnwindSafe(|| f(handle))) {
        Ok(s) => s,
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            log_to(handle.logger, handle.environment, FATAL, c"logStatusError", &format!("internal error: {what}"));
            FATAL
        }
    }
}

/// A slice from an importer's array; `None` for NULL with a non-zero length.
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
        // SAFETY: as above, and the array is the importer's to write.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

unsafe fn string(p: *const c_char) -> Option<String> {
    // SAFETY: a NUL-terminated string (the caller's contract).
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

/// `fmi3GetVersion`: "3.0".
#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3SetDebugLogging`: logging on or off (all categories alike); a NULL
/// category array of non-zero length is refused and changes nothing.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    instance: *mut c_void,
    logging_on: bool,
    n_categories: usize,
    categories: *const *const c_char,
) -> Status {
    unsafe {
        with(instance, |h| {
            if n_categories > 0 && categories.is_null() {
                return h.refuse(format!("fmi3SetDebugLogging: a NULL category array of length {n_categories}").into());
            }
            h.logging_on = logging_on;
            OK
        })
    }
}

/// `fmi3InstantiateCoSimulation`: NULL, with a logged message, when the
/// token is not this build's, the resources are missing, or event mode or
/// early return is requested.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    instantiation_token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    early_return_allowed: bool,
    _required_intermediate_variables: *const u32,
    _n_required_intermediate_variables: usize,
    instance_environment: *mut c_void,
    log_message: LogMessage,
    _intermediate_update: *const c_void,
) -> *mut c_void {
    let result = catch_unwind(AssertUnwindSafe(|| {
        let name = unsafe { string(instance_name) }.unwrap_or_else(|| "mrldm".into());
        let fail = |message: String| {
            log_to(log_message, instance_environment, ERROR, c"logStatusError", &format!("{name}: {message}"));
            std::ptr::null_mut::<c_void>()
        };
        let token = unsafe { string(instantiation_token) }.unwrap_or_default();
        if token != INSTANTIATION_TOKEN {
            return fail(format!(
                "fmi3InstantiateCoSimulation: instantiation token {token:?} is not this FMU's {INSTANTIATION_TOKEN:?} (model description and binary from different builds?)"
            ));
        }
        if event_mode_used || early_return_allowed {
            return fail("fmi3InstantiateCoSimulation: this FMU has no event mode and does not return early".into());
        }
        let Some(resources) = (unsafe { string(resource_path) }) else {
            return fail(
                "fmi3InstantiateCoSimulation: no resource path (the FMU needs its resources directory)".into(),
            );
        };
        let resources = PathBuf::from(resources.strip_prefix("file://").unwrap_or(&resources));
        match Instance::new(&name, &resources) {
            Ok(instance) => Box::into_raw(Box::new(Handle {
                instance,
                environment: instance_environment,
                logger: log_message,
                logging_on,
            })) as *mut c_void,
            Err(e) => fail(format!("fmi3InstantiateCoSimulation: {}", e.0)),
        }
    }));
    result.unwrap_or(std::ptr::null_mut())
}

/// `fmi3InstantiateModelExchange`: not supported (NULL).
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: LogMessage,
) -> *mut c_void {
    log_to(log_message, instance_environment, ERROR, c"logStatusError", "mrldm is a co-simulation FMU only");
    std::ptr::null_mut()
}

/// `fmi3InstantiateScheduledExecution`: not supported (NULL).
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: LogMessage,
    _clock_update: *const c_void,
    _lock_preemption: *const c_void,
    _unlock_preemption: *const c_void,
) -> *mut c_void {
    log_to(log_message, instance_environment, ERROR, c"logStatusError", "mrldm is a co-simulation FMU only");
    std::ptr::null_mut()
}

/// `fmi3FreeInstance`: disconnects and frees.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(instance: *mut c_void) {
    if !instance.is_null() {
        // SAFETY: ours, from Box::into_raw, freed once (the caller's contract).
        let handle = unsafe { Box::from_raw(instance as *mut Handle) };
        let _ = catch_unwind(AssertUnwindSafe(move || drop(handle)));
    }
}

/// `fmi3EnterConfigurationMode`.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterConfigurationMode(instance: *mut c_void) -> Status {
    unsafe { with(instance, |h| run(h, |i| i.enter_configuration())) }
}

/// `fmi3ExitConfigurationMode`.
#[no_mangle]
pub unsafe extern "C" fn fmi3ExitConfigurationMode(instance: *mut c_void) -> Status {
    unsafe { with(instance, |h| run(h, |i| i.exit_configuration())) }
}

/// `fmi3EnterInitializationMode`.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    instance: *mut c_void,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: bool,
    _stop_time: f64,
) -> Status {
    unsafe { with(instance, |h| run(h, |i| i.enter_initialization(start_time))) }
}

/// `fmi3ExitInitializationMode`: builds the stepper or connects.
#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(instance: *mut c_void) -> Status {
    unsafe {
        with(instance, |h| match h.instance.exit_initialization() {
            Ok(note) => {
                h.log(OK, c"logEvents", &note);
                OK
            }
            Err(e) => h.refuse(e),
        })
    }
}

/// `fmi3Terminate`.
#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(instance: *mut c_void) -> Status {
    unsafe { with(instance, |h| run(h, |i| i.terminate())) }
}

/// `fmi3Reset`.
#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(instance: *mut c_void) -> Status {
    unsafe {
        with(instance, |h| {
            h.instance.reset();
            OK
        })
    }
}

/// `fmi3DoStep`: `fmi3Warning` for a step that fell back to IDM (the
/// outputs are valid), `fmi3Error` for a refused call.
#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    instance: *mut c_void,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior_to_current_point: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Status {
    unsafe {
        with(instance, |h| {
            for flag in [event_handling_needed, terminate_simulation, early_return] {
                if !flag.is_null() {
                    *flag = false;
                }
            }
            let status = match h.instance.do_step(current_communication_point, communication_step_size) {
                Ok(StepNote::Ok) => OK,
                Ok(StepNote::Recovered(n)) => {
                    h.log(OK, c"logEvents", &format!("answered again after {n} fallback steps"));
                    OK
                }
                Ok(StepNote::Fallback(message) | StepNote::Held(message)) => {
                    if let Some(m) = message {
                        h.log(WARNING, c"logStatusWarning", &m);
                    }
                    WARNING
                }
                Err(e) => h.refuse(e),
            };
            if !last_successful_time.is_null() {
                let mut t = [0.0];
                let _ = h.instance.get::<api::Float64>(&[crate::variables::vr::TIME], &mut t);
                *last_successful_time = t[0];
            }
            status
        })
    }
}

macro_rules! getter_setter {
    ($get:ident, $set:ident, $t:ty, $api:ident) => {
        #[doc = concat!("`", stringify!($get), "`.")]
        #[no_mangle]
        pub unsafe extern "C" fn $get(
            instance: *mut c_void,
            vrs: *const u32,
            n_vrs: usize,
            values: *mut $t,
            n_values: usize,
        ) -> Status {
            unsafe {
                with(instance, |h| match (slice(vrs, n_vrs), slice_mut(values, n_values)) {
                    (Some(vrs), Some(values)) => run(h, |i| i.get::<api::$api>(vrs, values)),
                    _ => h.refuse(concat!(stringify!($get), ": a NULL array").into()),
                })
            }
        }

        #[doc = concat!("`", stringify!($set), "`.")]
        #[no_mangle]
        pub unsafe extern "C" fn $set(
            instance: *mut c_void,
            vrs: *const u32,
            n_vrs: usize,
            values: *const $t,
            n_values: usize,
        ) -> Status {
            unsafe {
                with(instance, |h| match (slice(vrs, n_vrs), slice(values, n_values)) {
                    (Some(vrs), Some(values)) => run(h, |i| i.set::<api::$api>(vrs, values)),
                    _ => h.refuse(concat!(stringify!($set), ": a NULL array").into()),
                })
            }
        }
    };
}

getter_setter!(fmi3GetFloat64, fmi3SetFloat64, f64, Float64);
getter_setter!(fmi3GetInt32, fmi3SetInt32, i32, Int32);
getter_setter!(fmi3GetUInt32, fmi3SetUInt32, u32, UInt32);
getter_setter!(fmi3GetInt64, fmi3SetInt64, i64, Int64);
getter_setter!(fmi3GetUInt64, fmi3SetUInt64, u64, UInt64);

/// Getters and setters of types no variable has: refused unless empty.
macro_rules! no_variables_of_type {
    ($get:ident, $set:ident, $t:ty) => {
        #[doc = concat!("`", stringify!($get), "`: no variable has this type.")]
        #[no_mangle]
        pub unsafe extern "C" fn $get(
            instance: *mut c_void,
            _vrs: *const u32,
            n_vrs: usize,
            _values: *mut $t,
            _n_values: usize,
        ) -> Status {
            unsafe { with(instance, |h| no_such(h, stringify!($get), n_vrs)) }
        }

        #[doc = concat!("`", stringify!($set), "`: no variable has this type.")]
        #[no_mangle]
        pub unsafe extern "C" fn $set(
            instance: *mut c_void,
            _vrs: *const u32,
            n_vrs: usize,
            _values: *const $t,
            _n_values: usize,
        ) -> Status {
            unsafe { with(instance, |h| no_such(h, stringify!($set), n_vrs)) }
        }
    };
}

fn no_such(h: &Handle, call: &str, n_vrs: usize) -> Status {
    if n_vrs == 0 {
        OK
    } else {
        h.refuse(format!("{call}: this FMU has no variable of that type").into())
    }
}

no_variables_of_type!(fmi3GetFloat32, fmi3SetFloat32, f32);
no_variables_of_type!(fmi3GetInt8, fmi3SetInt8, i8);
no_variables_of_type!(fmi3GetUInt8, fmi3SetUInt8, u8);
no_variables_of_type!(fmi3GetInt16, fmi3SetInt16, i16);
no_variables_of_type!(fmi3GetUInt16, fmi3SetUInt16, u16);
no_variables_of_type!(fmi3GetBoolean, fmi3SetBoolean, bool);

/// `fmi3GetString`: pointers valid until the next call on the instance.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetString(
    instance: *mut c_void,
    vrs: *const u32,
    n_vrs: usize,
    values: *mut *const c_char,
    n_values: usize,
) -> Status {
    unsafe {
        with(instance, |h| match (slice(vrs, n_vrs), slice_mut(values, n_values)) {
            (Some(vrs), Some(values)) => run(h, |i| i.get::<api::String>(vrs, values)),
            _ => h.refuse("fmi3GetString: a NULL array".into()),
        })
    }
}

/// `fmi3SetString`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetString(
    instance: *mut c_void,
    vrs: *const u32,
    n_vrs: usize,
    values: *const *const c_char,
    n_values: usize,
) -> Status {
    unsafe {
        with(instance, |h| match (slice(vrs, n_vrs), slice(values, n_values)) {
            (Some(vrs), Some(values)) => {
                let mut owned = Vec::with_capacity(values.len());
                for &p in values {
                    if p.is_null() {
                        return h.refuse("fmi3SetString: a NULL string".into());
                    }
                    owned.push(CStr::from_ptr(p).to_owned());
                }
                run(h, |i| i.set::<api::String>(vrs, &owned))
            }
            _ => h.refuse("fmi3SetString: a NULL array".into()),
        })
    }
}

/// `fmi3GetBinary`: no variable has this type.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetBinary(
    instance: *mut c_void,
    _vrs: *const u32,
    n_vrs: usize,
    _sizes: *mut usize,
    _values: *mut *const u8,
    _n_values: usize,
) -> Status {
    unsafe { with(instance, |h| no_such(h, "fmi3GetBinary", n_vrs)) }
}

/// `fmi3SetBinary`: no variable has this type.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetBinary(
    instance: *mut c_void,
    _vrs: *const u32,
    n_vrs: usize,
    _sizes: *const usize,
    _values: *const *const u8,
    _n_values: usize,
) -> Status {
    unsafe { with(instance, |h| no_such(h, "fmi3SetBinary", n_vrs)) }
}

/// Functions of capabilities this FMU does not declare: `fmi3Error` and a
/// logged message naming the function.
macro_rules! unsupported {
    ($( $name:ident ( $( $arg:ident : $t:ty ),* ) ; )*) => {
        $(
            #[doc = concat!("`", stringify!($name), "`: not supported by this FMU (fmi3Error).")]
            #[no_mangle]
            pub unsafe extern "C" fn $name(instance: *mut c_void, $( $arg: $t ),*) -> Status {
                $( let _ = $arg; )*
                unsafe {
                    with(instance, |h| {
                        h.refuse(concat!(stringify!($name), ": not supported by this co-simulation FMU (see its model description's capabilities)").into())
                    })
                }
            }
        )*
    };
}

unsupported! {
    fmi3EnterEventMode();
    fmi3GetClock(vrs: *const u32, n: usize, values: *mut bool);
    fmi3SetClock(vrs: *const u32, n: usize, values: *const bool);
    fmi3GetNumberOfVariableDependencies(vr: u32, n: *mut usize);
    fmi3GetVariableDependencies(dependent: u32, element: *mut usize, independents: *mut u32, elements: *mut usize, kinds: *mut i32, n: usize);
    fmi3GetFMUState(state: *mut *mut c_void);
    fmi3SetFMUState(state: *mut c_void);
    fmi3FreeFMUState(state: *mut *mut c_void);
    fmi3SerializedFMUStateSize(state: *mut c_void, size: *mut usize);
    fmi3SerializeFMUState(state: *mut c_void, bytes: *mut u8, size: usize);
    fmi3DeserializeFMUState(bytes: *const u8, size: usize, state: *mut *mut c_void);
    fmi3GetDirectionalDerivative(unknowns: *const u32, nu: usize, knowns: *const u32, nk: usize, seed: *const f64, ns: usize, sens: *mut f64, nsens: usize);
    fmi3GetAdjointDerivative(unknowns: *const u32, nu: usize, knowns: *const u32, nk: usize, seed: *const f64, ns: usize, sens: *mut f64, nsens: usize);
    fmi3GetIntervalDecimal(vrs: *const u32, n: usize, intervals: *mut f64, qualifiers: *mut i32);
    fmi3GetIntervalFraction(vrs: *const u32, n: usize, counters: *mut u64, resolutions: *mut u64, qualifiers: *mut i32);
    fmi3GetShiftDecimal(vrs: *const u32, n: usize, shifts: *mut f64);
    fmi3GetShiftFraction(vrs: *const u32, n: usize, counters: *mut u64, resolutions: *mut u64);
    fmi3SetIntervalDecimal(vrs: *const u32, n: usize, intervals: *const f64);
    fmi3SetIntervalFraction(vrs: *const u32, n: usize, counters: *const u64, resolutions: *const u64);
    fmi3SetShiftDecimal(vrs: *const u32, n: usize, shifts: *const f64);
    fmi3SetShiftFraction(vrs: *const u32, n: usize, counters: *const u64, resolutions: *const u64);
    fmi3EvaluateDiscreteStates();
    fmi3UpdateDiscreteStates(a: *mut bool, b: *mut bool, c: *mut bool, d: *mut bool, e: *mut bool, t: *mut f64);
    fmi3EnterContinuousTimeMode();
    fmi3CompletedIntegratorStep(no_prior: bool, enter_event: *mut bool, terminate: *mut bool);
    fmi3SetTime(time: f64);
    fmi3SetContinuousStates(x: *const f64, n: usize);
    fmi3GetContinuousStateDerivatives(dx: *mut f64, n: usize);
    fmi3GetEventIndicators(z: *mut f64, n: usize);
    fmi3GetContinuousStates(x: *mut f64, n: usize);
    fmi3GetNominalsOfContinuousStates(x: *mut f64, n: usize);
    fmi3GetNumberOfEventIndicators(n: *mut usize);
    fmi3GetNumberOfContinuousStates(n: *mut usize);
    fmi3EnterStepMode();
    fmi3GetOutputDerivatives(vrs: *const u32, n: usize, orders: *const i32, values: *mut f64, nv: usize);
    fmi3ActivateModelPartition(clock: u32, time: f64);
}
