//! One OSMP instance in safe Rust: its parameters, the step (SensorView
//! decoded, the merge found, the stepper asked, TrafficUpdate encoded) and
//! the double-buffered output. The C functions of [`crate::fmi2`] convert
//! pointers and call in here.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use mrldm_engine::in_process::InProcess;
use mrldm_engine::ServiceConfig;
use mrldm_model::dynamics::integrate;
use mrldm_wire::{AgentCommand, AgentState, Answer, Decision, SnapshotHeader, Transport, MAX_LANES};
use prost::Message;

use crate::osi;
use crate::road::{Road, RoadError};
use crate::scene::{self, Placed, Skipped};

/// The OSI version the messages are built from and the FMU declares.
pub const OSI_VERSION: (u32, u32, u32) = (3, 8, 0);
/// The `ExternalReference.type` of the decision written into each update.
pub const DECISION_REFERENCE_TYPE: &str = "net.mrldm.lag-decision";

/// A refused call: the message for the importer's logger.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

/// The parameters, as set.
#[derive(Debug, Clone, Default)]
pub struct Parameters {
    /// The driver-profile configuration (empty: the FMU's resources'
    /// `mrldm.toml`).
    pub config: String,
    /// The model's seed.
    pub seed: u64,
    /// The profile index of the driven vehicles.
    pub profile: u32,
    /// The OSI ids of the driven vehicles, comma-separated (empty: the
    /// SensorView's host vehicle).
    pub driven_ids: String,
    /// The ramp lane's OSI id when several lanes are on-ramps (0: the one).
    pub ramp_lane_id: u64,
}

/// What the importer's input variables hold at a step.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    /// Address or size 0: OSMP's "no valid buffer".
    Absent,
    /// A pair that cannot be read: why.
    Bad(&'a str),
    /// The bytes, copied from the importer's buffer.
    Bytes(&'a [u8]),
}

/// A driven vehicle's last good state, for its fallback.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Good {
    /// Where it was, m.
    position: [f64; 3],
    /// Its heading, rad.
    heading: f64,
    /// Its speed along the heading, m/s.
    speed: f64,
    /// When, s.
    t: f64,
}

/// What a step says beside its output, for the log.
#[derive(Debug, Clone, PartialEq)]
pub enum Note {
    /// A message for the log at warning level.
    Warning(String),
}

/// A driven vehicle's answer, as the scalar outputs show it (the first
/// driven vehicle's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Answered {
    /// The decision code (the wire's [`Decision`]).
    pub decision: u32,
    /// The agent status code (the wire's).
    pub status: u32,
    /// The acceleration applied over the step, m/s^2.
    pub accel: f64,
}

/// One instance.
pub struct Instance {
    /// The importer's name for it.
    pub name: String,
    resources: PathBuf,
    /// The parameters.
    pub params: Parameters,
    engine: Option<InProcess>,
    road: Option<(u64, Road)>,
    /// The last SensorView decoded (its buffers reused by the next).
    view: osi::SensorView,
    header: SnapshotHeader,
    agents: Vec<AgentState>,
    placed: Vec<Placed>,
    skipped: Vec<Skipped>,
    /// The driven_ids, sorted (empty: the host vehicle).
    driven: Vec<u64>,
    /// The first of the driven_ids as given: the scalar outputs show it.
    first_driven: u64,
    /// Two output buffers: the one written last, and the one before it,
    /// which the importer may still read until this step ends.
    out: [Vec<u8>; 2],
    current: usize,
    /// The input's (address, size), as set.
    pub input: (u64, i32),
    /// The first driven vehicle's answer of the last step.
    pub answered: Option<Answered>,
    /// Wall time of the last step, s.
    pub step_time_s: f64,
    /// The last road error, so it is logged once per change.
    last_road_error: Option<RoadError>,
    /// Each driven vehicle's last good state (pose written or read).
    good: HashMap<u64, Good>,
    /// The driven ids written in this step, so a duplicate id gets one
    /// update.
    written: Vec<u64>,
    /// The last SensorView timestamp within a step of its communication
    /// point, s, so time cannot run backwards.
    last_stamp: Option<f64>,
    /// The timestamp's offset from the communication point last warned
    /// about, s, so a steady offset is logged once.
    warned_offset: Option<f64>,
}

/// The configuration file in the FMU's resources used when `config` is empty.
pub const DEFAULT_CONFIG: &str = "mrldm.toml";

impl Instance {
    /// A new instance named `name` with its resources at `resources`.
    pub fn new(name: &str, resources: &Path) -> Self {
        Self {
            name: name.into(),
            resources: resources.into(),
            params: Parameters::default(),
            engine: None,
            road: None,
            view: osi::SensorView::default(),
            header: SnapshotHeader::default(),
            agents: Vec::new(),
            placed: Vec::new(),
            skipped: Vec::new(),
            driven: Vec::new(),
            first_driven: mrldm_wire::NO_MERGER,
            out: [Vec::new(), Vec::new()],
            current: 0,
            input: (0, 0),
            answered: None,
            step_time_s: 0.0,
            last_road_error: None,
            good: HashMap::new(),
            written: Vec::new(),
            last_stamp: None,
            warned_offset: None,
        }
    }

    /// Where its resources are.
    pub fn resources(&self) -> &Path {
        &self.resources
    }

    /// The configuration file the parameters name.
    pub fn config_path(&self) -> PathBuf {
        if self.params.config.is_empty() {
            self.resources.join(DEFAULT_CONFIG)
        } else {
            let p = Path::new(&self.params.config);
            if p.is_absolute() {
                p.into()
            } else {
                self.resources.join(p)
            }
        }
    }

    /// Initialisation ends: the configuration read, the stepper built, the
    /// driven ids parsed.
    pub fn initialise(&mut self) -> Result<String, Refused> {
        let path = self.config_path();
        let text = mrldm_engine::config::read_text(&path)
            .map_err(|e| Refused(format!("fmi2ExitInitializationMode: config {}: {e}", path.display())))?;
        let config = ServiceConfig::from_toml(&text)
            .map_err(|e| Refused(format!("fmi2ExitInitializationMode: config {}: {e}", path.display())))?;
        if self.params.profile as usize >= config.profiles.len() {
            return Err(Refused(format!(
                "fmi2ExitInitializationMode: profile {} is not one of the {} profiles of {}",
                self.params.profile,
                config.profiles.len(),
                path.display()
            )));
        }
        let mut driven = Vec::new();
        for part in self.params.driven_ids.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let id: u64 = part.parse().map_err(|_| {
                Refused(format!("fmi2ExitInitializationMode: driven_ids: {part:?} is not an OSI id (an integer)"))
            })?;
            driven.push(id);
        }
        self.first_driven = driven.first().copied().unwrap_or(mrldm_wire::NO_MERGER);
        driven.sort_unstable();
        driven.dedup();
        self.driven = driven;
        let capacity = mrldm_engine::config::MAX_CAPACITY.min(4096);
        let engine = InProcess::new(capacity, &config.profiles, self.params.seed, 1)
            .map_err(|e| Refused(format!("fmi2ExitInitializationMode: {e}")))?;
        self.engine = Some(engine);
        self.header = SnapshotHeader { session: 1, ..SnapshotHeader::default() };
        Ok(format!(
            "{} profiles from {}, seed {}, driving {}",
            config.profiles.len(),
            path.display(),
            self.params.seed,
            if self.driven.is_empty() { "the host vehicle".to_string() } else { self.params.driven_ids.clone() }
        ))
    }

    /// The output buffer of the last step: (address, size), (0, 0) before
    /// the first.
    pub fn output(&self) -> (u64, i32) {
        let b = &self.out[self.current];
        if b.is_empty() {
            (0, 0)
        } else {
            (b.as_ptr() as u64, b.len() as i32)
        }
    }

    /// One step from `t` over `h`, with `view` the SensorView at `t`.
    /// Writes the TrafficUpdate for `t + h`.
    pub fn step(&mut self, t: f64, h: f64, view: Input<'_>) -> Vec<Note> {
        let started = Instant::now();
        let mut notes = Vec::new();
        let mut update =
            osi::TrafficUpdate { version: Some(version()), timestamp: Some(timestamp(t + h)), ..Default::default() };
        self.answered = None;
        // Decoded into last step's message: its vectors keep their capacity.
        let mut decoded = std::mem::take(&mut self.view);
        decoded.clear();
        match view {
            Input::Absent => notes.push(Note::Warning(format!(
                "step at t = {t} s: no SensorView (OSMPSensorViewIn's address or size is 0): an empty TrafficUpdate"
            ))),
            Input::Bad(why) => notes.push(Note::Warning(format!(
                "step at t = {t} s: OSMPSensorViewIn not read: {why}: an empty TrafficUpdate"
            ))),
            Input::Bytes(bytes) => match decoded.merge(bytes) {
                Err(e) => notes.push(Note::Warning(format!(
                    "step at t = {t} s: the SensorView does not decode ({e}): an empty TrafficUpdate"
                ))),
                Ok(()) => match self.check_time(&decoded, t, h, &mut notes) {
                    Err(why) => notes.push(Note::Warning(format!("step at t = {t} s: {why}: an empty TrafficUpdate"))),
                    Ok(()) => self.answer(&decoded, t, h, &mut update, &mut notes),
                },
            },
        }
        self.view = decoded;
        // The buffer before the last stays untouched: the importer may read
        // it until this step ends.
        self.current = 1 - self.current;
        let out = &mut self.out[self.current];
        out.clear();
        update.encode(out).expect("a Vec grows as needed");
        self.step_time_s = started.elapsed().as_secs_f64();
        notes
    }

    /// The SensorView's timestamp (its own, else its ground truth's)
    /// against the communication point: a malformed one, or one earlier
    /// than the last view's that was within a step of its communication
    /// point, refuses the view; one more than a step away from `t` is
    /// answered as of `t`, logged once per offset and not remembered.
    fn check_time(&mut self, view: &osi::SensorView, t: f64, h: f64, notes: &mut Vec<Note>) -> Result<(), String> {
        let stamp = view.timestamp.or_else(|| view.global_ground_truth.as_ref().and_then(|g| g.timestamp));
        let Some(stamp) = stamp else { return Ok(()) };
        let (seconds, nanos) = (stamp.seconds.unwrap_or(0), stamp.nanos.unwrap_or(0));
        if seconds < 0 || nanos >= 1_000_000_000 {
            return Err(format!(
                "the SensorView's timestamp ({seconds} s, {nanos} ns) is not a valid OSI timestamp (seconds >= 0, nanos < 1e9)"
            ));
        }
        let at = seconds as f64 + f64::from(nanos) * 1e-9;
        if let Some(last) = self.last_stamp.filter(|&last| at < last) {
            return Err(format!("the SensorView's timestamp {at} s is earlier than the last one's ({last} s)"));
        }
        let offset = at - t;
        if offset.abs() <= h {
            self.last_stamp = Some(at);
        }
        if offset.abs() > h {
            if self.warned_offset.is_none_or(|w| (w - offset).abs() > h) {
                notes.push(Note::Warning(format!(
                    "step at t = {t} s: the SensorView's timestamp {at} s is more than a step from the communication point; answered as of t (logged once while the offset stays)"
                )));
                self.warned_offset = Some(offset);
            }
        } else {
            self.warned_offset = None;
        }
        Ok(())
    }

    /// The view's host vehicle (the id the wire reserves when driven_ids
    /// name the driven vehicles), or why there is nothing to drive.
    fn host_vehicle(&self, view: &osi::SensorView, truth: &osi::GroundTruth) -> Result<u64, String> {
        let host = view.host_vehicle_id.as_ref().or(truth.host_vehicle_id.as_ref()).and_then(|i| i.value);
        match host {
            _ if !self.driven.is_empty() => Ok(host.unwrap_or(mrldm_wire::NO_MERGER)),
            None => Err("no host_vehicle_id and no driven_ids: nothing to drive".to_string()),
            Some(mrldm_wire::NO_MERGER) => Err(format!(
                "host_vehicle_id {} is the id the wire reserves for no vehicle; name the driven vehicles with driven_ids",
                mrldm_wire::NO_MERGER
            )),
            Some(id) => Ok(id),
        }
    }

    fn answer(
        &mut self,
        view: &osi::SensorView,
        t: f64,
        h: f64,
        update: &mut osi::TrafficUpdate,
        notes: &mut Vec<Note>,
    ) {
        let Some(truth) = &view.global_ground_truth else {
            notes.push(Note::Warning(format!("step at t = {t} s: the SensorView has no global_ground_truth")));
            return;
        };
        let host = match self.host_vehicle(view, truth) {
            Ok(host) => [host],
            Err(why) => {
                notes.push(Note::Warning(format!("step at t = {t} s: {why}")));
                return;
            }
        };
        // The driven ids, sorted (driven_ids) or the host vehicle.
        let driven: &[u64] = if self.driven.is_empty() { &host } else { &self.driven };
        let first = if self.driven.is_empty() { host[0] } else { self.first_driven };
        let is_driven = |id: u64| driven.binary_search(&id).is_ok();
        if let Err(e) = Self::refresh_road(&mut self.road, self.params.ramp_lane_id, &truth.lane) {
            if self.last_road_error.as_ref() != Some(&e) {
                notes.push(Note::Warning(format!(
                    "step at t = {t} s: {e}: the driven vehicles keep their speed along their heading"
                )));
                self.last_road_error = Some(e);
            }
            self.written.clear();
            for o in &truth.moving_object {
                let Some(id) = o.id.and_then(|i| i.value).filter(|&i| is_driven(i)) else { continue };
                if self.written.contains(&id) {
                    continue;
                }
                self.written.push(id);
                Self::fall_back(&mut self.good, o, id, t, h, update, notes);
            }
            return;
        }
        self.last_road_error = None;
        let road = &self.road.as_ref().expect("refreshed").1;
        scene::observe(view, road, driven, self.params.profile, &mut self.agents, &mut self.placed, &mut self.skipped);
        for s in &self.skipped {
            if let Skipped::NoLane(id) | Skipped::NotFinite(id) | Skipped::DuplicateId(id) = s {
                if is_driven(*id) {
                    notes.push(Note::Warning(format!("step at t = {t} s: driven vehicle: {s}")));
                }
            }
        }
        self.header.sequence += 1;
        self.header.time_s = t;
        self.header.dt_s = h;
        self.header.lane_count = road.lanes.len() as u32;
        self.header.lanes = [mrldm_wire::Lane::default(); MAX_LANES];
        self.header.lanes[..road.lanes.len()].copy_from_slice(&road.lanes);
        let Some(engine) = self.engine.as_mut() else {
            notes.push(Note::Warning(format!("step at t = {t} s: not initialised (no configuration loaded)")));
            return;
        };
        let deadline = Instant::now() + std::time::Duration::from_secs(1);
        let Ok(response) = engine.step(&self.header, &self.agents, deadline) else {
            notes.push(Note::Warning(format!("step at t = {t} s: the stepper did not answer")));
            return;
        };
        // One walk in the view's order: the placed vehicles are the objects
        // that could be placed, in order, and the commands are the driven
        // (controlled) ones among them, in order.
        // A duplicate id is placed once (its first object): the later
        // objects with it are skipped here as in the scene.
        let (mut placed, mut commands) = (self.placed.iter().peekable(), response.agents().iter().peekable());
        self.written.clear();
        for o in &truth.moving_object {
            let Some(id) = o.id.and_then(|i| i.value) else { continue };
            let here = placed.next_if(|p| p.id == id);
            if !is_driven(id) || self.written.contains(&id) {
                continue;
            }
            self.written.push(id);
            let Some(p) = here else {
                Self::fall_back(&mut self.good, o, id, t, h, update, notes);
                continue;
            };
            let Some(c) = commands.next_if(|c| c.id == id) else { continue };
            let next = advanced(road, p, Some(o), c, h);
            if let Some((g, _, _)) = good_of(&next, t + h) {
                self.good.insert(id, g);
            }
            update.update.push(next);
            if id == first {
                self.answered = Some(Answered { decision: c.decision, status: c.status, accel: c.accel_mps2 });
            }
        }
    }

    /// Writes driven vehicle `o`'s fallback: from its pose in the view
    /// where that is finite, else from its last good state; nothing (and
    /// a warning) when neither is known.
    fn fall_back(
        good: &mut HashMap<u64, Good>,
        o: &osi::MovingObject,
        id: u64,
        t: f64,
        h: f64,
        update: &mut osi::TrafficUpdate,
        notes: &mut Vec<Note>,
    ) {
        let from = match (good_of(o, t), good.get(&id)) {
            // A finite position with a speed or heading it does not say:
            // those of the last good state.
            (Some((now, speed_known, heading_known)), Some(before)) => Good {
                speed: if speed_known { now.speed } else { before.speed },
                heading: if heading_known { now.heading } else { before.heading },
                ..now
            },
            (Some((now, _, _)), None) => now,
            (None, Some(before)) => *before,
            (None, None) => {
                notes.push(Note::Warning(format!(
                    "step at t = {t} s: driven vehicle {id}: no finite pose in the view and none before it: no update written"
                )));
                return;
            }
        };
        let next = coast(o, &from, t + h);
        if let Some((g, _, _)) = good_of(&next, t + h) {
            good.insert(id, g);
        }
        update.update.push(next);
    }

    /// Rebuilds the road when the ground truth's lanes are not the ones it
    /// was built from (by [`crate::road::fingerprint`]).
    fn refresh_road(road: &mut Option<(u64, Road)>, ramp: u64, lanes: &[osi::Lane]) -> Result<(), RoadError> {
        if lanes.is_empty() {
            // Lanes sent once: keep the road of the last view that had them.
            return if road.is_some() { Ok(()) } else { Err(RoadError::NoRamp) };
        }
        let print = crate::road::fingerprint(lanes);
        if road.as_ref().is_some_and(|(known, _)| *known == print) {
            return Ok(());
        }
        // A road that cannot be built is forgotten: the next view maps again.
        *road = None;
        *road = Some((print, Road::from_lanes(lanes, (ramp != 0).then_some(ramp))?));
        Ok(())
    }
}

/// The interface version this FMU speaks.
pub fn version() -> osi::InterfaceVersion {
    osi::InterfaceVersion {
        version_major: Some(OSI_VERSION.0),
        version_minor: Some(OSI_VERSION.1),
        version_patch: Some(OSI_VERSION.2),
    }
}

/// `t` seconds as an OSI timestamp.
pub fn timestamp(t: f64) -> osi::Timestamp {
    let seconds = t.floor();
    let nanos = ((t - seconds) * 1e9).round().min(999_999_999.0);
    osi::Timestamp { seconds: Some(seconds as i64), nanos: Some(nanos as u32) }
}

fn vector(x: f64, y: f64, z: f64) -> osi::Vector3d {
    osi::Vector3d { x: Some(x), y: Some(y), z: Some(z) }
}

/// The decision's external reference: `decision=...`, the four
/// probabilities, the status and the merger.
fn decision_reference(c: &AgentCommand) -> osi::ExternalReference {
    let decision = Decision::try_from(c.decision).map(|d| d.name()).unwrap_or("unknown");
    let status = mrldm_wire::AgentStatus::try_from(c.status).map(|s| s.name()).unwrap_or("unknown");
    let p = c.probabilities;
    let merger = if c.merger_id == mrldm_wire::NO_MERGER { String::new() } else { c.merger_id.to_string() };
    osi::ExternalReference {
        reference: Some("mrldm".into()),
        r#type: Some(DECISION_REFERENCE_TYPE.into()),
        identifier: vec![
            format!("decision={decision}"),
            format!("p_yield_behind={}", p[0]),
            format!("p_yield_ahead={}", p[1]),
            format!("p_block={}", p[2]),
            format!("p_do_nothing={}", p[3]),
            format!("status={status}"),
            format!("merger_id={merger}"),
            format!("accel={}", c.accel_mps2),
        ],
    }
}

/// The driven vehicle `p` after `h` at the commanded acceleration, along
/// the frame at its lateral offset: pose, velocity and acceleration at the
/// next communication point.
fn advanced(road: &Road, p: &Placed, o: Option<&osi::MovingObject>, c: &AgentCommand, h: f64) -> osi::MovingObject {
    let (s, v) = integrate(p.s_centre, p.v, c.accel_mps2, h);
    let ([x, y], heading) = road.frame.at(s, p.d);
    let (ux, uy) = (heading.cos(), heading.sin());
    let a = if v > 0.0 { c.accel_mps2 } else { 0.0 };
    let dimension = o.and_then(|o| o.base.as_ref()).and_then(|b| b.dimension);
    osi::MovingObject {
        id: Some(osi::Identifier { value: Some(p.id) }),
        base: Some(osi::BaseMoving {
            dimension,
            position: Some(vector(x, y, p.z)),
            orientation: Some(osi::Orientation3d { roll: Some(0.0), pitch: Some(0.0), yaw: Some(heading) }),
            velocity: Some(vector(v * ux, v * uy, 0.0)),
            acceleration: Some(vector(a * ux, a * uy, 0.0)),
            ..Default::default()
        }),
        source_reference: vec![decision_reference(c)],
        ..Default::default()
    }
}

/// The speed `o`'s velocity gives, if it is finite.
fn speed_of(o: &osi::MovingObject) -> Option<f64> {
    let v = o.base.as_ref()?.velocity.as_ref()?;
    let (vx, vy) = (v.x.unwrap_or(0.0), v.y.unwrap_or(0.0));
    let speed = vx.hypot(vy);
    speed.is_finite().then_some(speed)
}

/// `o`'s state at `t`, if its position is finite: heading from its yaw,
/// else its velocity's direction, else 0; speed from its velocity, else 0;
/// and whether the speed and the heading were known.
fn good_of(o: &osi::MovingObject, t: f64) -> Option<(Good, bool, bool)> {
    let base = o.base.as_ref()?;
    let p = base.position.as_ref()?;
    let (x, y) = (p.x?, p.y?);
    let z = p.z.filter(|z| z.is_finite()).unwrap_or(0.0);
    if !(x.is_finite() && y.is_finite()) {
        return None;
    }
    let v = base.velocity.as_ref();
    let (vx, vy) = v.map_or((0.0, 0.0), |v| (v.x.unwrap_or(0.0), v.y.unwrap_or(0.0)));
    let yaw = base.orientation.as_ref().and_then(|o| o.yaw).filter(|y| y.is_finite());
    let moving = vx.is_finite() && vy.is_finite() && vx.hypot(vy) > 0.0;
    let heading = yaw.or(moving.then(|| vy.atan2(vx)));
    let speed = speed_of(o);
    let good = Good { position: [x, y, z], heading: heading.unwrap_or(0.0), speed: speed.unwrap_or(0.0), t };
    Some((good, speed.is_some(), heading.is_some()))
}

/// A driven vehicle the merge does not hold (no merge, off its lanes, a
/// pose it cannot use) at `until`: from the state `from`, its speed kept
/// along its heading for the time since.
fn coast(o: &osi::MovingObject, from: &Good, until: f64) -> osi::MovingObject {
    let base = o.base.clone().unwrap_or_default();
    let (ux, uy) = (from.heading.cos(), from.heading.sin());
    let travelled = from.speed * (until - from.t).max(0.0);
    let [x, y, z] = from.position;
    osi::MovingObject {
        id: o.id,
        base: Some(osi::BaseMoving {
            position: Some(vector(x + ux * travelled, y + uy * travelled, z)),
            orientation: Some(osi::Orientation3d { roll: Some(0.0), pitch: Some(0.0), yaw: Some(from.heading) }),
            velocity: Some(vector(from.speed * ux, from.speed * uy, 0.0)),
            acceleration: Some(vector(0.0, 0.0, 0.0)),
            dimension: base
                .dimension
                .filter(|d| [d.length, d.width, d.height].iter().all(|x| x.is_none_or(|x| x.is_finite() && x >= 0.0))),
            ..Default::default()
        }),
        source_reference: vec![osi::ExternalReference {
            reference: Some("mrldm".into()),
            r#type: Some(DECISION_REFERENCE_TYPE.into()),
            identifier: vec!["decision=none".into(), "status=fallback".into()],
        }],
        ..Default::default()
    }
}
