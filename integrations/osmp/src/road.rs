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

use mrldm_wire::{Lane, LaneKind, MAX_LANES};

use crate::osi;

/// The wire's id of the ramp lane.
pub const RAMP_LANE: i32 = 100;
/// A lane's width when nothing says it, m.
pub const DEFAULT_WIDTH_M: f64 = 3.5;
/// The smallest cell of a centre line's grid, m.
const GRID_CELL_M: f64 = 20.0;
/// How many rings of cells a projection searches before it looks at every
/// segment (a point that far from the line is off the road anyway).
const GRID_RINGS: i64 = 4;

/// A centre line: points with their arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    points: Vec<[f64; 2]>,
    /// Arc length at each point, from the first.
    s: Vec<f64>,
    /// Each segment's unit direction and length.
    segments: Vec<([f64; 2], f64)>,
    /// The segments by grid cell (the cells their bounding boxes touch).
    grid: HashMap<(i64, i64), Vec<u32>>,
    /// The grid's cell size, m.
    cell: f64,
}

/// A point in the frame: along, across, and the frame's heading there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePoint {
    /// Arc length along the frame, m.
    pub s: f64,
    /// Signed distance from it, m, positive to the left.
    pub d: f64,
    /// The frame's heading at `s`, rad (counter-clockwise from +x).
    pub heading: f64,
}

impl Polyline {
    /// The polyline through `points`, repeated points dropped; `None` with
    /// fewer than two distinct finite points.
    pub fn new(points: impl IntoIterator<Item = [f64; 2]>) -> Option<Self> {
        let mut pts: Vec<[f64; 2]> = Vec::new();
        for p in points {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return None;
            }
            if pts.last().is_none_or(|q| (p[0] - q[0]).hypot(p[1] - q[1]) > 1e-9) {
                pts.push(p);
            }
        }
        if pts.len() < 2 {
            return None;
        }
        let mut s = vec![0.0];
        let mut segments = Vec::with_capacity(pts.len() - 1);
        for w in pts.windows(2) {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            let len = dx.hypot(dy);
            s.push(s[s.len() - 1] + len);
            segments.push(([dx / len, dy / len], len));
        }
        let cell = (s[s.len() - 1] / segments.len() as f64).max(GRID_CELL_M);
        let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        for (i, w) in pts.windows(2).enumerate() {
            let key = |x: f64| (x / cell).floor() as i64;
            let (x0, x1) = (key(w[0][0].min(w[1][0])), key(w[0][0].max(w[1][0])));
            let (y0, y1) = (key(w[0][1].min(w[1][1])), key(w[0][1].max(w[1][1])));
            for gx in x0..=x1 {
                for gy in y0..=y1 {
                    grid.entry((gx, gy)).or_default().push(i as u32);
                }
            }
        }
        Some(Self { points: pts, s, segments, grid, cell })
    }

    /// Its length, m.
    pub fn length(&self) -> f64 {
        self.s[self.s.len() - 1]
    }

    /// Its points.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// The squared distance from `p` to segment `i` and where along it
    /// the nearest point lies (the end segments extended beyond the ends).
    fn to_segment(&self, i: usize, p: [f64; 2]) -> (f64, f64) {
        let ([ux, uy], len) = self.segments[i];
        let a = self.points[i];
        let (px, py) = (p[0] - a[0], p[1] - a[1]);
        let lo = if i == 0 { f64::NEG_INFINITY } else { 0.0 };
        let hi = if i == self.segments.len() - 1 { f64::INFINITY } else { len };
        let t = (px * ux + py * uy).clamp(lo, hi);
        let (cx, cy) = (px - ux * t, py - uy * t);
        (cx * cx + cy * cy, t)
    }

    /// `p` in the frame: its nearest point on the line (the end segments
    /// extended beyond the ends), the arc length there and the signed
    /// distance. The end segments first, then the grid's cells in rings
    /// around `p` until no nearer segment can be left; a point beyond the
    /// grid falls back to every segment.
    pub fn project(&self, p: [f64; 2]) -> FramePoint {
        let last = self.segments.len() - 1;
        let consider = |i: usize, best: &mut (f64, usize, f64)| {
            let (dist, t) = self.to_segment(i, p);
            if dist < best.0 || (dist == best.0 && i < best.1) {
                *best = (dist, i, t);
            }
        };
        let (dist, t) = self.to_segment(0, p);
        let mut best = (dist, 0usize, t);
        consider(last, &mut best);
        let (fx, fy) = ((p[0] / self.cell).floor(), (p[1] / self.cell).floor());
        // A point absurdly far away (or not finite) is left to the full scan.
        let near = fx.abs() < 1e12 && fy.abs() < 1e12;
        let (cx, cy) = if near { (fx as i64, fy as i64) } else { (0, 0) };
        let mut searched = false;
        for ring in (0..GRID_RINGS).take_while(|_| near) {
            for gx in cx - ring..=cx + ring {
                for gy in cy - ring..=cy + ring {
                    if (gx - cx).abs() != ring && (gy - cy).abs() != ring {
                        continue; // an inner cell, seen in an earlier ring
                    }
                    for &i in self.grid.get(&(gx, gy)).map(Vec::as_slice).unwrap_or(&[]) {
                        consider(i as usize, &mut best);
                    }
                }
            }
            // What lies beyond this ring is at least `ring` cells away.
            if best.0.sqrt() <= ring as f64 * self.cell {
                searched = true;
                break;
            }
        }
        if !searched {
            for i in 0..=last {
                consider(i, &mut best);
            }
        }
        let (_, i, t) = best;
        let ([ux, uy], _) = self.segments[i];
        let a = self.points[i];
        let d = ux * (p[1] - a[1]) - uy * (p[0] - a[0]);
        FramePoint { s: self.s[i] + t, d, heading: uy.atan2(ux) }
    }

    /// The world point at `s` along and `d` across (left positive), and
    /// the heading there; beyond the ends along the end segments.
    pub fn at(&self, s: f64, d: f64) -> ([f64; 2], f64) {
        let i = match self.s.iter().position(|&x| x > s) {
            Some(0) => 0,
            Some(k) => (k - 1).min(self.points.len() - 2),
            None => self.points.len() - 2,
        };
        let ([ux, uy], _) = self.segments[i];
        let heading = uy.atan2(ux);
        let t = s - self.s[i];
        let a = self.points[i];
        ([a[0] + ux * t - uy * d, a[1] + uy * t + ux * d], heading)
    }
}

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
    #[error("lane {0}: its centre line has fewer than two finite points")]
    NoCentreLine(u64),
    /// More lanes than the wire carries.
    #[error("{0} lanes in the merge; the wire carries at most {MAX_LANES}")]
    TooManyLanes(usize),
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
fn mean_d(frame: &Polyline, line: &Polyline) -> f64 {
    line.points().iter().map(|&p| frame.project(p).d).sum::<f64>() / line.points().len() as f64
}

fn id(i: &Option<osi::Identifier>) -> Option<u64> {
    i.as_ref().and_then(|i| i.value)
}

fn centre_line(lane: &osi::Lane) -> Option<Polyline> {
    let c = lane.classification.as_ref()?;
    Polyline::new(c.centerline.iter().map(|v| [v.x.unwrap_or(f64::NAN), v.y.unwrap_or(f64::NAN)]))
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
        let ramp_line = centre_line(ramp_lane).ok_or(RoadError::NoCentreLine(ramp_id))?;
        let target = Self::target_lane(ramp_lane, &ramp_line, lanes, &by_id)?;
        let target_id = id(&target.id).unwrap_or(0);

        // The frame: the target lane with its antecessors and successors.
        let chain = Self::chain(target, &by_id);
        let mut points: Vec<[f64; 2]> = Vec::new();
        for l in &chain {
            let line = centre_line(l).ok_or(RoadError::NoCentreLine(id(&l.id).unwrap_or(0)))?;
            points.extend_from_slice(line.points());
        }
        let frame = Polyline::new(points).ok_or(RoadError::NoCentreLine(target_id))?;

        let (mut wire, mut lane_of) = Self::main_lanes(target, ramp_lane, &frame, &by_id)?;
        let centre_0 = wire[0].center_d_m;
        let ramp_centre = mean_d(&frame, &ramp_line);
        let end = *ramp_line.points().last().expect("two points at least");
        let ramp_width = centre_0 - ramp_centre;
        wire.push(Lane {
            id: RAMP_LANE,
            kind: LaneKind::Ramp.code(),
            merges_into: 0,
            center_d_m: ramp_centre,
            width_m: if ramp_width.is_finite() && ramp_width > 0.5 { ramp_width } else { DEFAULT_WIDTH_M },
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
        let centre = |l: &osi::Lane| -> Result<f64, RoadError> {
            let line = centre_line(l).ok_or(RoadError::NoCentreLine(id(&l.id).unwrap_or(0)))?;
            Ok(mean_d(frame, &line))
        };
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
                let line = centre_line(l)?;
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

    #[test]
    fn a_point_projects_and_comes_back_on_straight_and_curved_lines() {
        let straight = Polyline::new([[0.0, 0.0], [100.0, 0.0]]).unwrap();
        let p = straight.project([30.0, 2.0]);
        assert!((p.s - 30.0).abs() < 1e-12 && (p.d - 2.0).abs() < 1e-12);
        let arc: Vec<[f64; 2]> = (0..=90)
            .map(|k| {
                let a = (k as f64).to_radians();
                [200.0 * a.sin() + 50.0, 200.0 - 200.0 * a.cos() - 20.0]
            })
            .collect();
        let curved = Polyline::new(arc).unwrap();
        for (s, d) in [(10.0, 0.0), (150.0, 1.75), (250.0, -3.5), (310.0, 0.5)] {
            let (xy, _) = curved.at(s, d);
            let back = curved.project(xy);
            assert!((back.s - s).abs() < 1e-6 && (back.d - d).abs() < 1e-6, "{s} {d}: {back:?}");
        }
        // Beyond the ends: along the end segments.
        let (xy, h) = straight.at(120.0, -1.0);
        assert!((xy[0] - 120.0).abs() < 1e-12 && (xy[1] + 1.0).abs() < 1e-12 && h == 0.0);
        assert!((straight.project([-5.0, 0.0]).s + 5.0).abs() < 1e-12);
    }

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
        assert_eq!(Road::from_lanes(&broken, Some(8)).unwrap_err(), RoadError::NoCentreLine(8));
    }

    #[test]
    fn the_grid_finds_the_segment_every_segment_would() {
        // A wiggly line of uneven segments, and points near it and far.
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pts = vec![[0.0, 0.0]];
        for k in 1..300 {
            let [x, y] = pts[k - 1];
            pts.push([x + 1.0 + 30.0 * next(), y + 20.0 * (next() - 0.5)]);
        }
        let line = Polyline::new(pts).unwrap();
        for k in 0..2000 {
            let p = match k {
                0 => [1e300, -1e300],
                1 => [-1e13, 5.0],
                _ => [-500.0 + 6000.0 * next(), -300.0 + 600.0 * next()],
            };
            let brute = (0..line.segments.len())
                .map(|i| (line.to_segment(i, p), i))
                .min_by(|a, b| a.0 .0.total_cmp(&b.0 .0).then(a.1.cmp(&b.1)))
                .unwrap();
            let ((_, t), i) = brute;
            let got = line.project(p);
            assert!((got.s - (line.s[i] + t)).abs() < 1e-9, "{p:?}: {} vs {}", got.s, line.s[i] + t);
        }
    }

    #[test]
    fn a_line_needs_two_finite_points() {
        assert!(Polyline::new([[0.0, 0.0]]).is_none());
        assert!(Polyline::new([[0.0, 0.0], [0.0, 0.0]]).is_none());
        assert!(Polyline::new([[0.0, 0.0], [f64::NAN, 1.0]]).is_none());
    }
}
