//! The OSI road seen as the wire's road: every merge found in the ground
//! truth's lanes, and the frame around them.
//!
//! - A **ramp** is a driving lane whose subtype is `ENTRY` or `ONRAMP`
//!   (OSI's acceleration-lane and on-ramp subtypes) and that continues into
//!   no other such lane; the lanes it continues from (its antecessors, by
//!   lane pairing) belong to it too. Every ramp of the view is served
//!   (`ramp_lane_id` restricts to one). A ramp that continues into a
//!   driving lane (an exit) is the auxiliary lane of a weave.
//! - A ramp's **target main lane** is its left neighbour
//!   (`left_adjacent_lane_id`: a ramp on the right), else its right
//!   neighbour (`right_adjacent_lane_id`: a ramp on the left), else the
//!   nearest driving lane beside the ramp's end, on either side.
//! - The **main lanes** are the first ramp's target lane, its right
//!   neighbours in turn down to the rightmost (wire lane 0), and from there
//!   its left neighbours (1, 2, ...); each with the chain of its
//!   antecessors and successors.
//! - The **frame** is the rightmost main lane's centre line, extended by its
//!   antecessors and successors: `s` is the arc length along it (from its
//!   first point), `d` the signed distance from it, positive to the left of
//!   the direction of travel. A straight road and a curved one are the same
//!   to it.
//! - A main lane's `center_d` is the mean `d` of its centre line's points,
//!   a ramp's the median (a ramp that curves in keeps most of its points
//!   beside the road); a lane's width is the distance to its neighbour's
//!   centre (3.5 m when it has none); a ramp lies beside its main lane
//!   from its first point within 1 m of its `center_d` to its last point. The wire road is checked by the service's rules
//!   (`mrldm_road::check_road`): overlapping ramps are refused by name.

use std::collections::HashMap;

pub use mrldm_road::frame::{FramePoint, LineError, Polyline, MAX_POINTS};
use mrldm_wire::{Lane, LaneKind, MAX_LANES};

use crate::osi;

/// The wire's id of the first ramp lane (the next ones: 101, 102, ...
/// along the road).
pub const RAMP_LANE: i32 = mrldm_wire::FIRST_RAMP_LANE_ID;
/// A lane's width when nothing says it, m.
pub const DEFAULT_WIDTH_M: f64 = 3.5;
/// How many points of a lane its mean offset from the frame is taken
/// over, at most (evenly spaced along its points).
const MEAN_SAMPLES: usize = 256;

/// Why a ground truth has no merge the wire can carry.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoadError {
    /// No lane is an on-ramp or an entry lane.
    #[error("no lane is an on-ramp or entry lane (Lane.Classification.subtype ENTRY or ONRAMP)")]
    NoRamp,
    /// A ramp's target lane is not a main lane of the first ramp's road.
    #[error("ramp lane {0}: its target lane {1} is not on the road of the other ramps; name one ramp with the ramp_lane_id parameter")]
    OtherRoad(u64, u64),
    /// The wire road breaks a rule of the wire (overlapping ramps, ...).
    #[error("the road as the wire carries it: {0}")]
    Wire(mrldm_road::RoadError),
    /// The chosen ramp lane is not in the ground truth.
    #[error("ramp lane {0}: no such lane")]
    UnknownRamp(u64),
    /// The ramp has no driving lane to its left.
    #[error("ramp lane {0}: no driving lane beside it to its left")]
    NoTargetLane(u64),
    /// A lane the merge needs has no usable centre line.
    #[error("lane {0}: its centre line cannot be used: {1}")]
    BadCentreLine(u64, LineError),
    /// The frame (the target lane and its continuations) sweeps more than
    /// half a turn: it crosses itself, or bends back as no freeway does.
    #[error("lane {0}: the target lane's centre line and its continuations turn by {1:.0} degrees, more than 180 (a loop or a line that crosses itself)")]
    Winds(u64, f64),
    /// More lanes than the wire carries.
    #[error("{0} lanes in the merge; the wire carries at most {MAX_LANES}")]
    TooManyLanes(usize),
}

/// A fingerprint of everything [`Road::from_lanes`] reads of `lanes`
/// (ids, type, subtype, centre lines, neighbours, pairings): equal
/// fingerprints, the same road. Linear in the points, a few multiplies
/// per coordinate.
pub fn fingerprint(lanes: &[osi::Lane]) -> u64 {
    let mut h = 0x9e37_79b9_7f4a_7c15u64;
    let mut mix = |x: u64| h = (h ^ x).wrapping_mul(0x1000_0000_01b3).rotate_left(29);
    let ids = |v: &[osi::Identifier], mix: &mut dyn FnMut(u64)| {
        mix(v.len() as u64);
        v.iter().for_each(|i| mix(i.value.unwrap_or(u64::MAX)));
    };
    mix(lanes.len() as u64);
    for lane in lanes {
        mix(id(&lane.id).unwrap_or(u64::MAX));
        let Some(c) = &lane.classification else {
            mix(1);
            continue;
        };
        mix(u64::from(c.r#type.unwrap_or(-1) as u32) << 32 | u64::from(c.subtype.unwrap_or(-1) as u32));
        mix(c.centerline.len() as u64);
        for p in &c.centerline {
            mix(p.x.unwrap_or(f64::NAN).to_bits());
            mix(p.y.unwrap_or(f64::NAN).to_bits());
        }
        ids(&c.left_adjacent_lane_id, &mut mix);
        ids(&c.right_adjacent_lane_id, &mut mix);
        mix(c.lane_pairing.len() as u64);
        for p in &c.lane_pairing {
            mix(id(&p.antecessor_lane_id).unwrap_or(u64::MAX));
            mix(id(&p.successor_lane_id).unwrap_or(u64::MAX));
        }
    }
    h
}

/// The merge and its frame.
#[derive(Debug, Clone)]
pub struct Road {
    /// The frame: the target main lane's centre line and its continuations.
    pub frame: Polyline,
    /// The wire's lanes: main lanes from the rightmost leftwards (ids 0,
    /// 1, ...), then the ramps ([`RAMP_LANE`], 101, ... along the road).
    pub lanes: Vec<Lane>,
    /// OSI lane id -> index into `lanes`.
    pub lane_of: HashMap<u64, usize>,
}

/// Where a ramp's centre line lies beside the frame: the median distance
/// of its points from the frame (a ramp that curves in from afar keeps
/// most of its points beside the road), and the `s` of its first point
/// within [`BESIDE_M`] of that.
fn beside(frame: &Polyline, line: &Polyline) -> (f64, f64) {
    let points = line.points();
    let step = points.len().div_ceil(MEAN_SAMPLES).max(1);
    let mut ds: Vec<f64> = points.iter().step_by(step).map(|&p| frame.project(p).d).collect();
    ds.sort_by(f64::total_cmp);
    let centre = ds[ds.len() / 2];
    let start = points
        .iter()
        .map(|&p| frame.project(p))
        .find(|f| (f.d - centre).abs() <= BESIDE_M)
        .map_or_else(|| frame.project(points[0]).s, |f| f.s);
    (centre, start)
}

/// A ramp's point this close to the ramp's lateral place lies beside the
/// road, m.
const BESIDE_M: f64 = 1.0;

/// The mean distance of `line`'s points from `frame`.
/// over at most [`MEAN_SAMPLES`] of them, evenly spaced by index.
fn mean_d(frame: &Polyline, line: &Polyline) -> f64 {
    let points = line.points();
    let step = points.len().div_ceil(MEAN_SAMPLES).max(1);
    let sampled = points.iter().step_by(step);
    let n = sampled.clone().count();
    sampled.map(|&p| frame.project(p).d).sum::<f64>() / n as f64
}

fn id(i: &Option<osi::Identifier>) -> Option<u64> {
    i.as_ref().and_then(|i| i.value)
}

fn centre_line(lane: &osi::Lane) -> Result<Polyline, RoadError> {
    let points = lane.classification.as_ref().map(|c| c.centerline.as_slice()).unwrap_or_default();
    if points.len() > MAX_POINTS {
        // Refused before a point is looked at.
        return Err(RoadError::BadCentreLine(id(&lane.id).unwrap_or(0), LineError::TooManyPoints(points.len())));
    }
    Polyline::new(points.iter().map(|v| [v.x.unwrap_or(f64::NAN), v.y.unwrap_or(f64::NAN)]))
        .map_err(|e| RoadError::BadCentreLine(id(&lane.id).unwrap_or(0), e))
}

fn is_driving(lane: &osi::Lane) -> bool {
    lane.classification.as_ref().is_some_and(|c| c.r#type == Some(osi::lane::classification::Type::Driving as i32))
}

fn is_ramp(lane: &osi::Lane) -> bool {
    use osi::lane::classification::Subtype;
    is_driving(lane)
        && lane
            .classification
            .as_ref()
            .and_then(|c| c.subtype)
            .is_some_and(|s| s == Subtype::Entry as i32 || s == Subtype::Onramp as i32)
}

/// The lane named as `lane`'s left (`left`) or right neighbour.
fn neighbour<'a>(lane: &osi::Lane, left: bool, by_id: &HashMap<u64, &'a osi::Lane>) -> Option<&'a osi::Lane> {
    let c = lane.classification.as_ref()?;
    let ids = if left { &c.left_adjacent_lane_id } else { &c.right_adjacent_lane_id };
    ids.first().and_then(|i| i.value).and_then(|i| by_id.get(&i).copied())
}

/// The lanes a lane continues into (`forward`) or from, by lane pairing.
fn paired(lane: &osi::Lane, forward: bool) -> Vec<u64> {
    let Some(c) = &lane.classification else { return Vec::new() };
    c.lane_pairing
        .iter()
        .filter_map(|p| if forward { id(&p.successor_lane_id) } else { id(&p.antecessor_lane_id) })
        .collect()
}

impl Road {
    /// The merges of `lanes` (a ground truth's): every ramp, or only
    /// `ramp` when given.
    pub fn from_lanes(lanes: &[osi::Lane], ramp: Option<u64>) -> Result<Self, RoadError> {
        let by_id: HashMap<u64, &osi::Lane> = lanes.iter().filter_map(|l| Some((id(&l.id)?, l))).collect();
        let ramps: Vec<&osi::Lane> = match ramp {
            Some(r) => vec![*by_id.get(&r).ok_or(RoadError::UnknownRamp(r))?],
            None => lanes
                .iter()
                .filter(|l| is_ramp(l) && !paired(l, true).iter().any(|n| by_id.get(n).is_some_and(|n| is_ramp(n))))
                .collect(),
        };
        if ramps.is_empty() {
            return Err(RoadError::NoRamp);
        }
        let mut lines = Vec::with_capacity(ramps.len());
        let mut targets = Vec::with_capacity(ramps.len());
        for r in &ramps {
            let line = centre_line(r)?;
            targets.push(Self::target_lane(r, &line, lanes, &by_id)?);
            lines.push(line);
        }
        // The main lanes, from the rightmost: the first target's right
        // neighbours, in turn.
        let mut rightmost = targets[0];
        let mut walked = vec![rightmost.id];
        while let Some(right) =
            neighbour(rightmost, false, &by_id).filter(|l| is_driving(l) && !is_ramp(l) && !walked.contains(&l.id))
        {
            walked.push(right.id);
            rightmost = right;
        }

        let frame = Self::frame_along(rightmost, &by_id)?;
        let (mut wire, mut lane_of) = Self::main_lanes(rightmost, &lines[0], &frame, &by_id)?;
        if wire.len() + ramps.len() > MAX_LANES {
            return Err(RoadError::TooManyLanes(wire.len() + ramps.len()));
        }
        // The ramps, in order along the road.
        let mut placed: Vec<(f64, usize)> =
            lines.iter().enumerate().map(|(k, l)| (frame.project(l.points()[0]).s, k)).collect();
        placed.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (n, &(_, k)) in placed.iter().enumerate() {
            let (ramp_lane, line, target) = (ramps[k], &lines[k], targets[k]);
            let ramp_id = id(&ramp_lane.id).unwrap_or(0);
            let target_id = id(&target.id).unwrap_or(0);
            let Some(&t) =
                lane_of.get(&target_id).filter(|&&t| t < wire.len() && wire[t].lane_kind() == Some(LaneKind::Main))
            else {
                return Err(RoadError::OtherRoad(ramp_id, target_id));
            };
            let (centre, start) = beside(&frame, line);
            let width = (wire[t].center_d_m - centre).abs();
            let end = frame.project(*line.points().last().expect("two points")).s;
            let weave = paired(ramp_lane, true).iter().any(|n| by_id.get(n).is_some_and(|l| is_driving(l)));
            let kind = if weave { LaneKind::Auxiliary } else { LaneKind::Ramp };
            wire.push(Lane {
                id: RAMP_LANE + n as i32,
                kind: kind.code(),
                merges_into: wire[t].id,
                center_d_m: centre,
                width_m: if width.is_finite() && width > 0.5 { width } else { DEFAULT_WIDTH_M },
                start_s_m: start.min(end),
                end_s_m: end,
                ..Lane::default()
            });
            let ramp_index = wire.len() - 1;
            // The ramp, and the lanes that lead into it (unless they are main).
            lane_of.insert(ramp_id, ramp_index);
            let mut upstream = paired(ramp_lane, false);
            let mut seen = vec![ramp_id];
            while let Some(i) = upstream.pop() {
                if seen.contains(&i) {
                    continue;
                }
                seen.push(i);
                lane_of.entry(i).or_insert(ramp_index);
                if let Some(l) = by_id.get(&i) {
                    upstream.extend(paired(l, false));
                }
            }
        }
        mrldm_road::check_road(&wire).map_err(RoadError::Wire)?;
        Ok(Self { frame, lanes: wire, lane_of })
    }

    /// The frame: `lane`'s centre line with its antecessors' and
    /// successors', refused when it winds more than half a turn.
    fn frame_along(lane: &osi::Lane, by_id: &HashMap<u64, &osi::Lane>) -> Result<Polyline, RoadError> {
        let frame_id = id(&lane.id).unwrap_or(0);
        // The frame: the rightmost main lane with its antecessors and successors.
        let chain = Self::chain(lane, by_id);
        // Where one lane's line starts behind the end of the one before it
        // (an overlap where they meet), its points up to that end are left
        // out: the frame runs forwards.
        let mut points: Vec<[f64; 2]> = Vec::new();
        for l in &chain {
            let line = centre_line(l)?;
            let ahead = |p: &[f64; 2], points: &[[f64; 2]]| match points {
                [.., a, b] => (b[0] - a[0]) * (p[0] - b[0]) + (b[1] - a[1]) * (p[1] - b[1]) > 0.0,
                _ => true,
            };
            for p in line.points() {
                if ahead(p, &points) {
                    points.push(*p);
                }
            }
        }
        let frame = Polyline::new(points).map_err(|e| RoadError::BadCentreLine(frame_id, e))?;
        let sweep = frame.sweep();
        if sweep > std::f64::consts::PI {
            return Err(RoadError::Winds(frame_id, sweep.to_degrees()));
        }
        Ok(frame)
    }

    /// The main lanes: `rightmost`, then its left neighbours in turn, as
    /// wire lanes 0, 1, ..., and the OSI lanes of each one's chain.
    fn main_lanes(
        rightmost: &osi::Lane,
        ramp_line: &Polyline,
        frame: &Polyline,
        by_id: &HashMap<u64, &osi::Lane>,
    ) -> Result<(Vec<Lane>, HashMap<u64, usize>), RoadError> {
        let mut mains = vec![rightmost];
        while let Some(left) = mains
            .last()
            .and_then(|l| neighbour(l, true, by_id))
            .filter(|l| is_driving(l) && !is_ramp(l) && !mains.iter().any(|m| m.id == l.id))
        {
            mains.push(left);
        }
        if mains.len() + 1 > MAX_LANES {
            return Err(RoadError::TooManyLanes(mains.len() + 1));
        }
        let centre = |l: &osi::Lane| -> Result<f64, RoadError> { Ok(mean_d(frame, &centre_line(l)?)) };
        let mut centres = Vec::new();
        for m in &mains {
            centres.push(centre(m)?);
        }
        let ramp_centre = beside(frame, ramp_line).0;
        let mut wire = Vec::new();
        let mut lane_of = HashMap::new();
        for (k, m) in mains.iter().enumerate() {
            let width = match (k.checked_sub(1).map(|j| centres[j]), centres.get(k + 1)) {
                (Some(right), _) => centres[k] - right,
                (None, Some(left)) => left - centres[k],
                (None, None) => (centres[k] - ramp_centre).abs(),
            };
            let width = if width.is_finite() && width > 0.5 { width } else { DEFAULT_WIDTH_M };
            wire.push(Lane::main(k as i32, centres[k], width));
            for l in Self::chain(m, by_id) {
                if let Some(i) = id(&l.id) {
                    lane_of.entry(i).or_insert(k);
                }
            }
        }
        Ok((wire, lane_of))
    }

    /// The ramp's target lane: its left neighbour if it names one, else its
    /// right neighbour, else the driving lane nearest beside its end.
    fn target_lane<'a>(
        ramp: &osi::Lane,
        ramp_line: &Polyline,
        lanes: &'a [osi::Lane],
        by_id: &HashMap<u64, &'a osi::Lane>,
    ) -> Result<&'a osi::Lane, RoadError> {
        let ramp_id = id(&ramp.id).unwrap_or(0);
        let named = |left| neighbour(ramp, left, by_id).filter(|l| is_driving(l) && !is_ramp(l));
        if let Some(l) = named(true).or_else(|| named(false)) {
            return Ok(l);
        }
        let end = *ramp_line.points().last().expect("two points at least");
        let probe = ramp_line.project(end);
        lanes
            .iter()
            .filter(|l| is_driving(l) && !is_ramp(l) && l.id != ramp.id)
            .filter_map(|l| {
                let line = centre_line(l).ok()?;
                let p = line.project(end);
                // Beside the ramp's end, within two lane widths, heading alike.
                (p.d != 0.0 && p.d.abs() < 2.0 * DEFAULT_WIDTH_M && (p.heading - probe.heading).cos() > 0.5)
                    .then_some((p.d.abs(), l))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, l)| l)
            .ok_or(RoadError::NoTargetLane(ramp_id))
    }

    /// `lane` with its antecessors before it and successors after it (the
    /// first pairing each way; a lane met twice ends the chain).
    fn chain<'a>(lane: &'a osi::Lane, by_id: &HashMap<u64, &'a osi::Lane>) -> Vec<&'a osi::Lane> {
        let mut seen = vec![lane.id];
        let mut before = Vec::new();
        let mut l = lane;
        while let Some(a) = paired(l, false).first().and_then(|a| by_id.get(a).copied()) {
            if seen.contains(&a.id) {
                break;
            }
            seen.push(a.id);
            before.push(a);
            l = a;
        }
        before.reverse();
        before.push(lane);
        let mut l = lane;
        while let Some(s) = paired(l, true).first().and_then(|s| by_id.get(s).copied()) {
            if seen.contains(&s.id) {
                break;
            }
            seen.push(s.id);
            before.push(s);
            l = s;
        }
        before
    }

    /// The wire lane of OSI lane `lane`, if it belongs to the merge.
    pub fn wire_lane(&self, lane: u64) -> Option<&Lane> {
        self.lane_of.get(&lane).map(|&k| &self.lanes[k])
    }

    /// The wire lane nearest to `d` (within its width), for an object no
    /// lane is assigned to.
    pub fn lane_at(&self, d: f64) -> Option<&Lane> {
        self.lanes
            .iter()
            .map(|l| ((d - l.center_d_m).abs(), l))
            .filter(|(off, l)| *off <= 0.5 * l.width_m)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, l)| l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lane(
        id: u64,
        y: f64,
        from: f64,
        to: f64,
        subtype: osi::lane::classification::Subtype,
        left: Option<u64>,
    ) -> osi::Lane {
        osi::Lane {
            id: Some(osi::Identifier { value: Some(id) }),
            classification: Some(osi::lane::Classification {
                r#type: Some(osi::lane::classification::Type::Driving as i32),
                subtype: Some(subtype as i32),
                centerline: (0..=((to - from) / 10.0) as usize)
                    .map(|k| osi::Vector3d { x: Some(from + 10.0 * k as f64), y: Some(y), z: Some(0.0) })
                    .collect(),
                left_adjacent_lane_id: left.map(|l| osi::Identifier { value: Some(l) }).into_iter().collect(),
                ..Default::default()
            }),
            ..Default::default()
        }
    }

    use osi::lane::classification::Subtype::{Entry, Normal, Onramp};

    #[test]
    fn the_merge_is_found_with_and_without_a_named_neighbour() {
        for left in [Some(1), None] {
            let lanes = [
                lane(1, 0.0, -100.0, 500.0, Normal, Some(2)),
                lane(2, 3.5, -100.0, 500.0, Normal, None),
                lane(9, -3.2, 0.0, 200.0, Entry, left),
            ];
            let road = Road::from_lanes(&lanes, None).unwrap();
            assert_eq!(road.lanes.len(), 3, "{left:?}");
            let (main0, main1, ramp) = (&road.lanes[0], &road.lanes[1], &road.lanes[2]);
            assert_eq!((main0.id, main1.id, ramp.id), (0, 1, RAMP_LANE));
            assert!((main1.center_d_m - 3.5).abs() < 1e-9 && (ramp.center_d_m + 3.2).abs() < 1e-9);
            assert!((main0.width_m - 3.5).abs() < 1e-9 && (ramp.width_m - 3.2).abs() < 1e-9);
            // The frame starts at the target lane's first point: s = x + 100.
            assert!((ramp.end_s_m - 300.0).abs() < 1e-9, "{}", ramp.end_s_m);
            assert_eq!(road.wire_lane(9).map(|l| l.id), Some(RAMP_LANE));
            assert_eq!(road.wire_lane(2).map(|l| l.id), Some(1));
            assert_eq!(road.lane_at(-3.0).map(|l| l.id), Some(RAMP_LANE));
            assert_eq!(road.lane_at(40.0), None);
        }
    }

    #[test]
    fn a_road_without_one_clear_ramp_is_refused_by_name() {
        let mains = [lane(1, 0.0, -100.0, 500.0, Normal, None)];
        assert_eq!(Road::from_lanes(&mains, None).unwrap_err(), RoadError::NoRamp);
        let two =
            [mains[0].clone(), lane(8, -3.5, 0.0, 200.0, Entry, Some(1)), lane(9, -3.5, 300.0, 400.0, Onramp, Some(1))];
        // Both ramps are served, in order along the road; one when named.
        let both = Road::from_lanes(&two, None).unwrap();
        assert_eq!(both.lanes.iter().map(|l| l.id).collect::<Vec<_>>(), [0, RAMP_LANE, RAMP_LANE + 1]);
        assert_eq!((both.wire_lane(8).map(|l| l.id), both.wire_lane(9).map(|l| l.id)), (Some(100), Some(101)));
        assert_eq!(Road::from_lanes(&two, Some(9)).unwrap().lanes.len(), 2);
        // Two ramps beside the same lane, on the same side, that overlap.
        let mut overlapping = two.clone();
        overlapping[2] = lane(9, -3.5, 100.0, 400.0, Onramp, Some(1));
        assert!(matches!(
            Road::from_lanes(&overlapping, None),
            Err(RoadError::Wire(mrldm_road::RoadError::Overlap { id: 101, other: 100, .. }))
        ));
        assert_eq!(Road::from_lanes(&two, Some(7)).unwrap_err(), RoadError::UnknownRamp(7));
        let alone = [lane(9, -3.5, 0.0, 200.0, Entry, None)];
        assert_eq!(Road::from_lanes(&alone, None).unwrap_err(), RoadError::NoTargetLane(9));
        let mut broken = two.clone();
        broken[1].classification.as_mut().unwrap().centerline.truncate(1);
        assert_eq!(
            Road::from_lanes(&broken, Some(8)).unwrap_err(),
            RoadError::BadCentreLine(8, LineError::TooFewPoints)
        );
    }

    #[test]
    fn a_target_lane_that_winds_is_refused() {
        let mut lanes = vec![lane(1, 0.0, -100.0, 500.0, Normal, None), lane(9, -3.5, 0.0, 200.0, Entry, Some(1))];
        let c = lanes[0].classification.as_mut().unwrap();
        c.centerline = (0..=300)
            .map(|k| {
                let a = (k as f64).to_radians();
                osi::Vector3d { x: Some(100.0 * a.sin()), y: Some(100.0 - 100.0 * a.cos()), z: None }
            })
            .collect();
        assert!(matches!(Road::from_lanes(&lanes, None), Err(RoadError::Winds(1, d)) if d > 180.0));
    }
}
