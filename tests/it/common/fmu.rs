//! An FMU instance driven through its exported C functions, as an importer
//! would: resources unpacked into a temporary directory, a logger that keeps
//! every message, snapshots set variable by variable from reused buffers.

use std::ffi::{c_char, c_void, CStr, CString};
use std::path::Path;
use std::sync::Mutex;

use mrldm_fmu::fmi3::{self, Status};
use mrldm_fmu::variables::{vr, INSTANTIATION_TOKEN};
use mrldm_wire::{AgentState, SnapshotHeader, MAX_LANES};

/// The messages an instance logged, (status, message).
#[derive(Default)]
pub struct Log(pub Mutex<Vec<(Status, String)>>);

unsafe extern "C" fn logger(env: *mut c_void, status: Status, _category: *const c_char, message: *const c_char) {
    // SAFETY: `env` is the `Log` of the instance, alive while it is.
    let log = unsafe { &*(env as *const Log) };
    let text = unsafe { CStr::from_ptr(message) }.to_string_lossy().into_owned();
    log.0.lock().unwrap().push((status, text));
}

/// Unpacks the FMU's resources (as `mrldm-fmu-pack` writes them) into `dir`.
pub fn resources(dir: &Path) {
    for (name, bytes) in mrldm_fmu::pack::files().unwrap() {
        if let Some(rest) = name.strip_prefix("resources/") {
            std::fs::write(dir.join(rest), bytes).unwrap();
        }
    }
}

/// Instantiates with `resources` and `token`; the instance pointer (NULL on
/// refusal) and its log.
pub fn instantiate(resources: Option<&Path>, token: &str) -> (*mut c_void, Box<Log>) {
    let log = Box::<Log>::default();
    let name = CString::new("test").unwrap();
    let token = CString::new(token).unwrap();
    let path = resources.map(|p| CString::new(format!("{}/", p.display())).unwrap());
    let instance = unsafe {
        fmi3::fmi3InstantiateCoSimulation(
            name.as_ptr(),
            token.as_ptr(),
            path.as_ref().map_or(std::ptr::null(), |p| p.as_ptr()),
            false,
            true,
            false,
            false,
            std::ptr::null(),
            0,
            &*log as *const Log as *mut c_void,
            Some(logger),
            std::ptr::null(),
        )
    };
    (instance, log)
}

/// One instance and reused buffers.
pub struct Fmu {
    /// The instance.
    pub instance: *mut c_void,
    log: Box<Log>,
    _dir: tempfile::TempDir,
    f: Vec<f64>,
    i32s: Vec<i32>,
    u32s: Vec<u32>,
    u64s: Vec<u64>,
    i64s: Vec<i64>,
    capacity: usize,
}

/// The outputs of one step for the first `n` slots.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outputs {
    pub acceleration: Vec<f64>,
    pub decision: Vec<i64>,
    pub status: Vec<i64>,
    pub probabilities: [Vec<f64>; 4],
    pub merger_id: Vec<u64>,
}

impl Fmu {
    /// An instantiated FMU with its resources, configured for `capacity`.
    pub fn new(capacity: usize) -> Self {
        let dir = tempfile::tempdir().unwrap();
        resources(dir.path());
        let (instance, log) = instantiate(Some(dir.path()), INSTANTIATION_TOKEN);
        assert!(!instance.is_null(), "instantiation failed: {:?}", log.0.lock().unwrap());
        let fmu = Fmu {
            instance,
            log,
            _dir: dir,
            f: Vec::with_capacity(6 * capacity),
            i32s: Vec::with_capacity(2 * capacity.max(MAX_LANES)),
            u32s: Vec::with_capacity(2 * capacity),
            u64s: Vec::with_capacity(capacity),
            i64s: Vec::with_capacity(capacity.max(MAX_LANES)),
            capacity,
        };
        unsafe {
            assert_eq!(fmi3::fmi3EnterConfigurationMode(instance), fmi3::OK);
            assert_eq!(fmi3::fmi3SetUInt32(instance, &vr::CAPACITY, 1, &(capacity as u32), 1), fmi3::OK);
            assert_eq!(fmi3::fmi3ExitConfigurationMode(instance), fmi3::OK);
        }
        fmu
    }

    /// Initialised in `mode` (1 service, 2 embedded) with `prefix`.
    pub fn initialised(capacity: usize, mode: i64, prefix: &str, deadline_s: f64) -> Self {
        let fmu = Fmu::new(capacity);
        assert_eq!(fmu.set_i64(&[vr::MODE], &[mode]), fmi3::OK);
        assert_eq!(fmu.set_string(vr::PREFIX, prefix), fmi3::OK);
        assert_eq!(fmu.set_f64(&[vr::DEADLINE], &[deadline_s]), fmi3::OK);
        assert_eq!(fmu.init(), fmi3::OK, "{:?}", fmu.log());
        fmu
    }

    /// Enters and exits initialisation at time 0.
    pub fn init(&self) -> Status {
        unsafe {
            let s = fmi3::fmi3EnterInitializationMode(self.instance, false, 0.0, 0.0, false, 0.0);
            if s != fmi3::OK {
                return s;
            }
            fmi3::fmi3ExitInitializationMode(self.instance)
        }
    }

    /// Everything logged so far.
    pub fn log(&self) -> Vec<(Status, String)> {
        self.log.0.lock().unwrap().clone()
    }

    /// The last message logged.
    pub fn last(&self) -> String {
        self.log().last().map(|(_, m)| m.clone()).unwrap_or_default()
    }

    pub fn set_f64(&self, vrs: &[u32], x: &[f64]) -> Status {
        unsafe { fmi3::fmi3SetFloat64(self.instance, vrs.as_ptr(), vrs.len(), x.as_ptr(), x.len()) }
    }
    pub fn get_f64(&self, vrs: &[u32], x: &mut [f64]) -> Status {
        unsafe { fmi3::fmi3GetFloat64(self.instance, vrs.as_ptr(), vrs.len(), x.as_mut_ptr(), x.len()) }
    }
    pub fn set_u32(&self, vrs: &[u32], x: &[u32]) -> Status {
        unsafe { fmi3::fmi3SetUInt32(self.instance, vrs.as_ptr(), vrs.len(), x.as_ptr(), x.len()) }
    }
    pub fn get_u32(&self, vrs: &[u32], x: &mut [u32]) -> Status {
        unsafe { fmi3::fmi3GetUInt32(self.instance, vrs.as_ptr(), vrs.len(), x.as_mut_ptr(), x.len()) }
    }
    pub fn set_i64(&self, vrs: &[u32], x: &[i64]) -> Status {
        unsafe { fmi3::fmi3SetInt64(self.instance, vrs.as_ptr(), vrs.len(), x.as_ptr(), x.len()) }
    }
    pub fn get_i64(&self, vrs: &[u32], x: &mut [i64]) -> Status {
        unsafe { fmi3::fmi3GetInt64(self.instance, vrs.as_ptr(), vrs.len(), x.as_mut_ptr(), x.len()) }
    }
    pub fn set_string(&self, r: u32, value: &str) -> Status {
        let c = CString::new(value).unwrap();
        let p = c.as_ptr();
        unsafe { fmi3::fmi3SetString(self.instance, &r, 1, &p, 1) }
    }

    /// fmi3DoStep from `t` over `h`.
    pub fn step(&self, t: f64, h: f64) -> Status {
        let (mut a, mut b, mut c, mut last) = (false, false, false, 0.0);
        unsafe { fmi3::fmi3DoStep(self.instance, t, h, true, &mut a, &mut b, &mut c, &mut last) }
    }

    /// Sets the road and the agents of a snapshot (from reused buffers: no
    /// allocation once they have grown).
    pub fn set_snapshot(&mut self, header: &SnapshotHeader, agents: &[AgentState]) -> Status {
        let n = agents.len();
        let cap = self.capacity;
        let lanes = &header.lanes;
        let mut worst = fmi3::OK;
        let mut check = |s: Status| worst = worst.max(s);
        check(self.set_u32(&[vr::LANE_COUNT, vr::AGENT_COUNT], &[header.lane_count, n as u32]));
        self.i32s.clear();
        self.i32s.extend(lanes.iter().map(|l| l.id));
        self.i32s.extend(lanes.iter().map(|l| l.merges_into));
        check(self.set_i32(&[vr::LANE_ID, vr::LANE_MERGES_INTO]));
        self.i64s.clear();
        self.i64s.extend(lanes.iter().map(|l| i64::from(l.kind)));
        check(unsafe { fmi3::fmi3SetInt64(self.instance, &vr::LANE_KIND, 1, self.i64s.as_ptr(), self.i64s.len()) });
        self.f.clear();
        self.f.extend(lanes.iter().map(|l| l.center_d_m));
        self.f.extend(lanes.iter().map(|l| l.width_m));
        self.f.extend(lanes.iter().map(|l| if l.end_s_m.is_nan() { 0.0 } else { l.end_s_m }));
        check(unsafe {
            fmi3::fmi3SetFloat64(
                self.instance,
                [vr::LANE_CENTER_D, vr::LANE_WIDTH, vr::LANE_END_S].as_ptr(),
                3,
                self.f.as_ptr(),
                self.f.len(),
            )
        });
        let pad = cap - n;
        self.u64s.clear();
        self.u64s.extend(agents.iter().map(|a| a.id));
        self.u64s.extend(std::iter::repeat_n(0, pad));
        check(unsafe { fmi3::fmi3SetUInt64(self.instance, &vr::ID, 1, self.u64s.as_ptr(), cap) });
        self.i32s.clear();
        self.i32s.extend(agents.iter().map(|a| a.lane));
        self.i32s.extend(std::iter::repeat_n(0, pad));
        check(unsafe { fmi3::fmi3SetInt32(self.instance, &vr::LANE, 1, self.i32s.as_ptr(), cap) });
        self.u32s.clear();
        self.u32s.extend(agents.iter().map(|a| a.flags));
        self.u32s.extend(std::iter::repeat_n(0, pad));
        self.u32s.extend(agents.iter().map(|a| a.profile));
        self.u32s.extend(std::iter::repeat_n(0, pad));
        check(unsafe {
            fmi3::fmi3SetUInt32(self.instance, [vr::FLAGS, vr::PROFILE].as_ptr(), 2, self.u32s.as_ptr(), 2 * cap)
        });
        self.f.clear();
        for field in [
            |a: &AgentState| a.s_m,
            |a: &AgentState| a.d_m,
            |a: &AgentState| a.v_mps,
            |a: &AgentState| a.a_mps2,
            |a: &AgentState| a.length_m,
            |a: &AgentState| a.width_m,
        ] {
            self.f.extend(agents.iter().map(field));
            self.f.extend(std::iter::repeat_n(1.0, pad));
        }
        let vrs = [vr::S, vr::D, vr::V, vr::A, vr::LENGTH, vr::WIDTH];
        check(unsafe { fmi3::fmi3SetFloat64(self.instance, vrs.as_ptr(), 6, self.f.as_ptr(), 6 * cap) });
        worst
    }

    fn set_i32(&self, vrs: &[u32]) -> Status {
        unsafe { fmi3::fmi3SetInt32(self.instance, vrs.as_ptr(), vrs.len(), self.i32s.as_ptr(), self.i32s.len()) }
    }

    /// Reads the per-slot outputs into `out` (whole capacity).
    pub fn outputs_into(&self, out: &mut Outputs) {
        let cap = self.capacity;
        out.acceleration.resize(cap, 0.0);
        for p in &mut out.probabilities {
            p.resize(cap, 0.0);
        }
        out.decision.resize(cap, 0);
        out.status.resize(cap, 0);
        out.merger_id.resize(cap, 0);
        assert_eq!(self.get_f64(&[vr::ACCELERATION], &mut out.acceleration), fmi3::OK);
        for (r, p) in
            [vr::P_YIELD_BEHIND, vr::P_YIELD_AHEAD, vr::P_BLOCK, vr::P_DO_NOTHING].iter().zip(&mut out.probabilities)
        {
            assert_eq!(self.get_f64(&[*r], p), fmi3::OK);
        }
        assert_eq!(self.get_i64(&[vr::DECISION], &mut out.decision), fmi3::OK);
        assert_eq!(self.get_i64(&[vr::STATUS], &mut out.status), fmi3::OK);
        assert_eq!(
            unsafe { fmi3::fmi3GetUInt64(self.instance, &vr::MERGER_ID, 1, out.merger_id.as_mut_ptr(), cap) },
            fmi3::OK
        );
    }

    /// The scalar `step_status` output.
    pub fn step_status(&self) -> i64 {
        let mut s = [0];
        assert_eq!(self.get_i64(&[vr::STEP_STATUS], &mut s), fmi3::OK);
        s[0]
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        unsafe { fmi3::fmi3FreeInstance(self.instance) };
    }
}
