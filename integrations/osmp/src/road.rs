//! The OSI road seen as the wire's road: the merge found in the ground
//! truth's lanes, and the frame around it.
//!
//! - The **ramp** is a driving lane whose subtype is `ENTRY` or `ONRAMP`
//!   (OSI's acceleration-lane and on-ramp subtypes); the lanes it continues
//!   from (its antecessors, by lane pairing) belong to it too.
//! - The **target main lane** is the ramp's left neighbour
//!   (`left_adjacent_lane_id`), or when none is given the nearest driving
//!   lane to its left; the other **main lanes** are that lane's left
//!   neighbours, in turn.
//! - The **frame** is the target main lane's centre line, extended by its
//!   antecessors and successors: `s` is the arc length along it (from its
//!   first point), `d` the signed distance from it, positive to the left of
//!   the direction of travel. A straight road and a curved one are the same
//!   to it.
//! - A lane's `center_d` is the mean `d` of its centre line's points, its
//!   width the distance to its neighbour's centre (3.5 m when it has none);
//!   the ramp ends where its centre line ends.

use std::collections::HashMap;

pub use mrldm_road::frame::{FramePoint, LineError, Polyline, MAX_POINTS};
use mrldm_wire::{Lane, LaneKind, MAX_LANES};

use crate::osi;

/// The wire's id of the ramp lane.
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
    /// Several are, and none was chosen.
    #[error("{0} lanes are on-ramp or entry lanes ({1}); name one with the ramp_lane_id parameter")]
    SeveralRamps(usize, String),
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
    /// The wire's lanes: main lanes from the target lane leftwards (ids 0,
    /// 1, ...), then the ramp ([`RAMP_LANE`]).
    pub lanes: Vec<Lane>,
    /// OSI lane id -> index into `lanes`.
    pub lane_of: HashMap<u64, usize>,
}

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

/// The lanes a lane continues into (`forward`) or from, by lane pairing.
fn paired(lane: &osi::Lane, forward: bool) -> Vec<u64> {
    let Some(c) = &lane.classification else { return Vec::new() };
    c.lane_pairing
        .iter()
        .filter_map(|p| if forward { id(&p.successor_lane_id) } else { id(&p.antecessor_lane_id) })
        .collect()
}

impl Road {
    /// The merge of `lanes` (a ground truth's), with `ramp` naming the ramp
    /// lane when several qualify.
    pub fn from_lanes(lanes: &[osi::Lane], ramp: Option<u64>) -> Result<Self, RoadError> {
        let by_id: HashMap<u64, &osi::Lane> = lanes.iter().filter_map(|l| Some((id(&l.id)?, l))).collect();
        let ramp_lane = match ramp {
            Some(r) => *by_id.get(&r).ok_or(RoadError::UnknownRamp(r))?,
            None => {
                let ramps: Vec<&osi::Lane> = lanes.iter().filter(|l| is_ramp(l)).collect();
                match ramps[..] {
                    [] => return Err(RoadError::NoRamp),
                    [one] => one,
                    _ => {
                        let ids: Vec<String> = ramps.iter().filter_map(|l| id(&l.id)).map(|i| i.to_string()).collect();
                        return Err(RoadError::SeveralRamps(ramps.len(), ids.join(", ")));
                    }
                }
            }
        };
        let ramp_id = id(&ramp_lane.id).unwrap_or(0);
        let ramp_line = centre_line(ramp_lane)?;
        let target = Self::target_lane(ramp_lane, &ramp_line, lanes, &by_id)?;
        let target_id = id(&target.id).unwrap_or(0);

        // The frame: the target lane with its antecessors and successors.
        let chain = Self::chain(target, &by_id);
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
        let frame = Polyline::new(points).map_err(|e| RoadError::BadCentreLine(target_id, e))?;
        let sweep = frame.sweep();
        if sweep > std::f64::consts::PI {
            return Err(RoadError::Winds(target_id, sweep.to_degrees()));
        }

        let (mut wire, mut lane_of) = Self::main_lanes(target, ramp_lane, &frame, &by_id)?;
        let centre_0 = wire[0].center_d_m;
        let ramp_centre = mean_d(&frame, &ramp_line);
        let start = ramp_line.points()[0];
        let end = *ramp_line.points().last().expect("two points at least");
        let ramp_width = centre_0 - ramp_centre;
        wire.push(Lane {
            id: RAMP_LANE,
            kind: LaneKind::Ramp.code(),
            merges_into: 0,
            center_d_m: ramp_centre,
            width_m: if ramp_width.is_finite() && ramp_width > 0.5 { ramp_width } else { DEFAULT_WIDTH_M },
            start_s_m: frame.project(start).s.min(frame.project(end).s),
            end_s_m: frame.project(end).s,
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
        Ok(Self { frame, lanes: wire, lane_of })
    }

    /// The main lanes: the target lane, then its left neighbours in turn,
    /// as wire lanes 0, 1, ..., and the OSI lanes of each one's chain.
    fn main_lanes(
        target: &osi::Lane,
        ramp_lane: &osi::Lane,
        frame: &Polyline,
        by_id: &HashMap<u64, &osi::Lane>,
    ) -> Result<(Vec<Lane>, HashMap<u64, usize>), RoadError> {
        let mut mains = vec![target];
        while let Some(left) = mains
            .last()
            .and_then(|l| l.classification.as_ref())
            .and_then(|c| c.left_adjacent_lane_id.first())
            .and_then(|i| i.value)
            .and_then(|i| by_id.get(&i).copied())
            .filter(|l| is_driving(l) && !mains.iter().any(|m| m.id == l.id))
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
        let ramp_centre = centre(ramp_lane)?;
        let mut wire = Vec::new();
        let mut lane_of = HashMap::new();
        for (k, m) in mains.iter().enumerate() {
            let width = match (k.checked_sub(1).map(|j| centres[j]), centres.get(k + 1)) {
                (Some(right), _) => centres[k] - right,
                (None, Some(left)) => left - centres[k],
                (None, None) => centres[k] - ramp_centre,
            };
            let width = if width.is_finite() && width > 0.5 { width } else { DEFAULT_WIDTH_M };
            wire.push(Lane {
                id: k as i32,
                kind: LaneKind::Main.code(),
                merges_into: -1,
                center_d_m: centres[k],
                width_m: width,
                end_s_m: f64::INFINITY,
                ..Lane::default()
            });
            for l in Self::chain(m, by_id) {
                if let Some(i) = id(&l.id) {
                    lane_of.entry(i).or_insert(k);
                }
            }
        }
        Ok((wire, lane_of))
    }

    /// The ramp's target lane: its left neighbour if it names one, else the
    /// driving lane nearest to the left of its end.
    fn target_lane<'a>(
        ramp: &osi::Lane,
        ramp_line: &Polyline,
        lanes: &'a [osi::Lane],
        by_id: &HashMap<u64, &'a osi::Lane>,
    ) -> Result<&'a osi::Lane, RoadError> {
        let ramp_id = id(&ramp.id).unwrap_or(0);
        let named = ramp
            .classification
            .as_ref()
            .and_then(|c| c.left_adjacent_lane_id.first())
            .and_then(|i| i.value)
            .and_then(|i| by_id.get(&i).copied());
        if let Some(l) = named {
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
                // To the ramp's left: the ramp's end lies to the lane's right.
                (p.d < 0.0 && p.d > -2.0 * DEFAULT_WIDTH_M && (p.heading - probe.heading).cos() > 0.5)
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
        assert!(matches!(Road::from_lanes(&two, None), Err(RoadError::SeveralRamps(2, _))));
        assert_eq!(Road::from_lanes(&two, Some(9)).unwrap().lanes.len(), 2);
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
