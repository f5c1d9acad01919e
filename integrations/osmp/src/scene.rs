//! A SensorView's moving objects as the wire's agents: each vehicle's
//! bounding-box centre projected onto the road's frame ([`crate::road`]),
//! its speed and acceleration along the frame, its front bumper half a
//! length ahead of the centre. The driven vehicles are `CONTROLLED`, the
//! vehicles on the ramp `MERGING`; every other vehicle is read, never
//! answered for.

use mrldm_wire::{AgentFlags, AgentState, LaneKind};

use crate::osi;
use crate::road::Road;

/// A vehicle's length and width when the view does not give them, m.
pub const DEFAULT_LENGTH_M: f64 = 4.5;
/// See [`DEFAULT_LENGTH_M`].
pub const DEFAULT_WIDTH_M: f64 = 1.8;

/// One moving object in the frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placed {
    /// Its OSI id (also its wire id).
    pub id: u64,
    /// Its bounding-box centre along the frame, m.
    pub s_centre: f64,
    /// Across the frame, m, left positive.
    pub d: f64,
    /// Its height above the frame (kept as it was), m.
    pub z: f64,
    /// Speed along the frame, m/s.
    pub v: f64,
    /// Acceleration along the frame, m/s^2 (0 when not given).
    pub a: f64,
    /// Its bounding box.
    pub length: f64,
    /// See `length`.
    pub width: f64,
    /// The wire lane it is on.
    pub lane: i32,
    /// The frame's heading at its centre, rad.
    pub heading: f64,
}

/// Why a moving object is not in the snapshot.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Skipped {
    /// No id, or the id the wire reserves.
    #[error("a moving object without a usable id")]
    NoId,
    /// A position, velocity or dimension is missing, NaN or infinite.
    #[error("moving object {0}: its position, velocity or size is missing or not finite")]
    NotFinite(u64),
    /// Another moving object before it in the view has its id: the first
    /// is used, this one left out.
    #[error("moving object {0}: its id is a duplicate of an earlier object's (the first is used)")]
    DuplicateId(u64),
    /// It is on none of the merge's lanes.
    #[error("moving object {0}: on none of the merge's lanes")]
    NoLane(u64),
}

fn finite(x: Option<f64>) -> Option<f64> {
    x.filter(|x| x.is_finite())
}

/// `view`'s vehicles on `road`: the agents (the `driven` ones, a sorted
/// list, `CONTROLLED` with `profile`) into `agents`, their placements into
/// `placed` (same order), what was left out into `skipped`. The buffers
/// are cleared first.
pub fn observe(
    view: &osi::SensorView,
    road: &Road,
    driven: &[u64],
    profile: u32,
    agents: &mut Vec<AgentState>,
    placed: &mut Vec<Placed>,
    skipped: &mut Vec<Skipped>,
) {
    agents.clear();
    placed.clear();
    skipped.clear();
    let Some(truth) = &view.global_ground_truth else { return };
    // The ids that occur more than once: the first object with each is used.
    let mut ids: Vec<u64> = truth.moving_object.iter().filter_map(|o| o.id.and_then(|i| i.value)).collect();
    ids.sort_unstable();
    let mut repeated: Vec<(u64, bool)> = ids.windows(2).filter(|w| w[0] == w[1]).map(|w| (w[0], false)).collect();
    repeated.dedup();
    for o in &truth.moving_object {
        if let Some(r) = o.id.and_then(|i| i.value).and_then(|id| repeated.iter_mut().find(|r| r.0 == id)) {
            if r.1 {
                skipped.push(Skipped::DuplicateId(r.0));
                continue;
            }
            r.1 = true;
        }
        match place(o, road) {
            Ok(p) => {
                let controlled = driven.binary_search(&p.id).is_ok();
                let ramp = road.lanes.iter().any(|l| l.id == p.lane && l.lane_kind().is_some_and(LaneKind::merges));
                let mut flags = AgentFlags::empty();
                if controlled {
                    flags |= AgentFlags::CONTROLLED;
                }
                if ramp {
                    flags |= AgentFlags::MERGING;
                }
                agents.push(
                    AgentState::new(p.id, p.lane, p.s_centre + 0.5 * p.length, p.v)
                        .with_flags(flags)
                        .with_profile(if controlled { profile } else { 0 })
                        .with_d(p.d)
                        .with_size(p.length, p.width),
                );
                if let Some(last) = agents.last_mut() {
                    last.a_mps2 = p.a;
                }
                placed.push(p);
            }
            Err(e) => skipped.push(e),
        }
    }
}

/// One moving object in the frame of `road`.
pub fn place(o: &osi::MovingObject, road: &Road) -> Result<Placed, Skipped> {
    let id = o.id.as_ref().and_then(|i| i.value).filter(|&i| i != mrldm_wire::NO_MERGER).ok_or(Skipped::NoId)?;
    let base = o.base.as_ref().ok_or(Skipped::NotFinite(id))?;
    let pos = base.position.as_ref().ok_or(Skipped::NotFinite(id))?;
    let (x, y) = (finite(pos.x).ok_or(Skipped::NotFinite(id))?, finite(pos.y).ok_or(Skipped::NotFinite(id))?);
    let z = finite(pos.z).unwrap_or(0.0);
    let (vx, vy) = match &base.velocity {
        Some(v) => (finite(v.x).ok_or(Skipped::NotFinite(id))?, finite(v.y).ok_or(Skipped::NotFinite(id))?),
        None => (0.0, 0.0),
    };
    let dim = base.dimension.as_ref();
    let size = |x: Option<f64>, default: f64| match x {
        None => Ok(default),
        Some(x) if x.is_finite() && x > 0.0 => Ok(x),
        Some(_) => Err(Skipped::NotFinite(id)),
    };
    let length = size(dim.and_then(|d| d.length), DEFAULT_LENGTH_M)?;
    let width = size(dim.and_then(|d| d.width), DEFAULT_WIDTH_M)?;
    let f = road.frame.project([x, y]);
    let v = (vx * f.heading.cos() + vy * f.heading.sin()).max(0.0);
    let (ux, uy) = (f.heading.cos(), f.heading.sin());
    let a = base
        .acceleration
        .as_ref()
        .map(|a| a.x.unwrap_or(0.0) * ux + a.y.unwrap_or(0.0) * uy)
        .filter(|a| a.is_finite())
        .unwrap_or(0.0);
    // The lane: the one the view assigns, else the one under the centre.
    let assigned = o
        .moving_object_classification
        .as_ref()
        .map(|c| c.assigned_lane_id.as_slice())
        .filter(|l| !l.is_empty())
        .unwrap_or(&o.assigned_lane_id);
    #[allow(deprecated)]
    let lane = assigned
        .iter()
        .filter_map(|i| i.value)
        .find_map(|i| road.wire_lane(i))
        .or_else(|| road.lane_at(f.d))
        .ok_or(Skipped::NoLane(id))?;
    Ok(Placed { id, s_centre: f.s, d: f.d, z, v, a, length, width, lane: lane.id, heading: f.heading })
}
