//! What a road description may say, and why one is refused.
//!
//! The rules (wire/README.md, "Lane"), checked in this order, lane by lane
//! in the order sent:
//!
//! 1. 1 to [`MAX_LANES`] lanes;
//! 2. each lane: `reserved` 0, a known kind, a finite centre, a finite
//!    positive width, an id no earlier lane has;
//! 3. a main lane: `merges_into` -1; a ramp or auxiliary lane: a finite
//!    extent (`start_s_m <= end_s_m`), and `merges_into` a main lane of the
//!    road (sound itself), whose centre it is beside, not on;
//! 4. two ramps or auxiliary lanes beside the same main lane on the same
//!    side do not overlap along the road (they may touch).
//!
//! A lane that breaks a rule is left out of the road (its agents are then
//! `UNKNOWN_LANE`); the first broken rule is the road's error. Checking
//! allocates nothing.

use mrldm_wire::{Lane, LaneKind, SnapshotHeader, MAX_LANES};

/// The first rule a road description breaks. `index` is the lane's place
/// in the description, `id` its id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RoadError {
    /// No lane at all.
    #[error("the road has no lanes (lane_count 0)")]
    NoLanes,
    /// More lanes than the wire carries; the first [`MAX_LANES`] are used.
    #[error("lane_count {count}: the wire carries at most {MAX_LANES} lanes")]
    TooManyLanes {
        /// The count sent.
        count: u32,
    },
    /// `reserved` is not 0.
    #[error("lane {index} (id {id}): reserved is not 0")]
    Reserved {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
    },
    /// `kind` is not a lane kind.
    #[error("lane {index} (id {id}): kind {kind} is not 0 (main), 1 (ramp) or 2 (auxiliary)")]
    UnknownKind {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
        /// The kind sent.
        kind: u32,
    },
    /// The centre is not finite, or the width not finite and positive.
    #[error("lane {index} (id {id}): its centre must be finite and its width finite and positive")]
    Geometry {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
    },
    /// An earlier lane has this id.
    #[error("lane {index}: id {id} is already taken by an earlier lane")]
    DuplicateId {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
    },
    /// A main lane whose `merges_into` is not -1.
    #[error("lane {index} (id {id}) is a main lane: merges_into must be -1, not {merges_into}")]
    MainMergesInto {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
        /// The value sent.
        merges_into: i32,
    },
    /// A ramp or auxiliary lane whose start or end is not finite, or that
    /// ends before it starts.
    #[error("lane {index} (id {id}): start_s_m and end_s_m must be finite, with start_s_m <= end_s_m")]
    Extent {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
    },
    /// A ramp or auxiliary lane whose `merges_into` is not a sound main
    /// lane of the road (itself, a ramp, a missing or a refused lane).
    #[error("lane {index} (id {id}) merges into lane {merges_into}, which is not a main lane of the road")]
    NoMainLane {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
        /// The lane it names.
        merges_into: i32,
    },
    /// A ramp or auxiliary lane centred on its main lane's centre: it must
    /// lie on one side of it.
    #[error("lane {index} (id {id}) lies on the centre of lane {merges_into}, which it merges into; put it beside it")]
    NoSide {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
        /// Its main lane.
        merges_into: i32,
    },
    /// Two ramps or auxiliary lanes beside the same main lane, on the same
    /// side, overlap along the road; the later one is left out.
    #[error("lane {index} (id {id}) overlaps lane {other} along the road, beside the same main lane on the same side")]
    Overlap {
        /// Place in the description.
        index: usize,
        /// Its id.
        id: i32,
        /// The id of the earlier lane it overlaps.
        other: i32,
    },
}

/// The sound lanes of a road description, and the first rule it breaks.
#[derive(Debug, Clone, Copy)]
pub struct SoundRoad {
    lanes: [Lane; MAX_LANES],
    count: usize,
    error: Option<RoadError>,
}

/// The lane's kind when it merges into a main lane (ramp or auxiliary).
fn merging_kind(l: &Lane) -> bool {
    l.lane_kind().is_some_and(LaneKind::merges)
}

/// Rule 2 and the lane's own part of rule 3.
fn own_fault(index: usize, l: &Lane, earlier: &[Lane]) -> Option<RoadError> {
    let id = l.id;
    let kind = l.lane_kind();
    if l.reserved != 0 {
        Some(RoadError::Reserved { index, id })
    } else if kind.is_none() {
        Some(RoadError::UnknownKind { index, id, kind: l.kind })
    } else if !(l.center_d_m.is_finite() && l.width_m.is_finite() && l.width_m > 0.0) {
        Some(RoadError::Geometry { index, id })
    } else if earlier.iter().any(|e| e.id == id) {
        Some(RoadError::DuplicateId { index, id })
    } else if kind == Some(LaneKind::Main) && l.merges_into != -1 {
        Some(RoadError::MainMergesInto { index, id, merges_into: l.merges_into })
    } else if kind != Some(LaneKind::Main)
        && !(l.start_s_m.is_finite() && l.end_s_m.is_finite() && l.start_s_m <= l.end_s_m)
    {
        Some(RoadError::Extent { index, id })
    } else {
        None
    }
}

/// Whether two merging lanes' extents overlap: an open overlap, or a point
/// (a junction's merge) inside or at the end of the other.
fn extents_overlap(a: &Lane, b: &Lane) -> bool {
    let lo = a.start_s_m.max(b.start_s_m);
    let hi = a.end_s_m.min(b.end_s_m);
    lo < hi || (lo == hi && (a.start_s_m == a.end_s_m || b.start_s_m == b.end_s_m))
}

impl SoundRoad {
    /// Checks the first `declared` lanes of `lanes` (at most
    /// [`MAX_LANES`], and at most as many as `lanes` has).
    pub fn new(lanes: &[Lane], declared: u32) -> Self {
        let mut out = Self { lanes: [Lane::default(); MAX_LANES], count: 0, error: None };
        let note = |e: RoadError, error: &mut Option<RoadError>| {
            error.get_or_insert(e);
        };
        if declared == 0 {
            note(RoadError::NoLanes, &mut out.error);
        } else if declared as usize > MAX_LANES {
            note(RoadError::TooManyLanes { count: declared }, &mut out.error);
        }
        let n = (declared as usize).min(MAX_LANES).min(lanes.len());
        // Place in the description of each kept lane, for the later rules.
        let mut index = [0usize; MAX_LANES];
        let mut own = [Lane::default(); MAX_LANES];
        let mut own_count = 0;
        for (i, l) in lanes[..n].iter().enumerate() {
            match own_fault(i, l, &lanes[..i]) {
                Some(e) => note(e, &mut out.error),
                None => {
                    own[own_count] = *l;
                    index[own_count] = i;
                    own_count += 1;
                }
            }
        }
        // Rule 3: each merging lane's main lane; rule 4: no overlap with an
        // earlier kept merging lane on the same side of the same main lane.
        for k in 0..own_count {
            let l = own[k];
            let (i, id) = (index[k], l.id);
            if merging_kind(&l) {
                let target =
                    own[..own_count].iter().find(|m| m.id == l.merges_into && m.lane_kind() == Some(LaneKind::Main));
                let Some(target) = target else {
                    note(RoadError::NoMainLane { index: i, id, merges_into: l.merges_into }, &mut out.error);
                    continue;
                };
                let side = (l.center_d_m - target.center_d_m).signum();
                if l.center_d_m == target.center_d_m {
                    note(RoadError::NoSide { index: i, id, merges_into: l.merges_into }, &mut out.error);
                    continue;
                }
                let overlapped = out.lanes[..out.count].iter().find(|o| {
                    merging_kind(o)
                        && o.merges_into == l.merges_into
                        && (o.center_d_m - target.center_d_m).signum() == side
                        && extents_overlap(o, &l)
                });
                if let Some(o) = overlapped {
                    note(RoadError::Overlap { index: i, id, other: o.id }, &mut out.error);
                    continue;
                }
            }
            out.lanes[out.count] = l;
            out.count += 1;
        }
        out
    }

    /// Checks a snapshot header's road.
    pub fn of_header(header: &SnapshotHeader) -> Self {
        Self::new(&header.lanes, header.lane_count)
    }

    /// The sound lanes, in the order sent.
    pub fn lanes(&self) -> &[Lane] {
        &self.lanes[..self.count]
    }

    /// The first rule the description breaks, if any.
    pub fn error(&self) -> Option<RoadError> {
        self.error
    }
}

/// Checks a whole road description (every lane of `lanes`): `Ok` when the
/// service will take it as it is, else the first rule it breaks.
pub fn check_road(lanes: &[Lane]) -> Result<(), RoadError> {
    let count = u32::try_from(lanes.len()).unwrap_or(u32::MAX);
    match SoundRoad::new(lanes, count).error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corridor() -> Vec<Lane> {
        vec![
            Lane::main(0, 0.0, 3.5),
            Lane::main(1, 3.5, 3.5),
            Lane::ramp(100, 0, -3.5, 3.5, 100.0, 300.0),
            Lane::auxiliary(101, 0, -3.5, 3.5, 800.0, 1400.0),
            Lane::ramp(102, 0, -3.5, 3.5, 2000.0, 2000.0),
            Lane::ramp(103, 1, 7.0, 3.5, 200.0, 450.0),
        ]
    }

    #[test]
    fn a_corridor_of_ramps_on_both_sides_is_sound() {
        let lanes = corridor();
        assert_eq!(check_road(&lanes), Ok(()));
        assert_eq!(SoundRoad::new(&lanes, lanes.len() as u32).lanes(), &lanes[..]);
    }

    #[test]
    fn the_most_lanes_the_wire_carries_are_sound() {
        let mut lanes: Vec<Lane> = (0..8).map(|i| Lane::main(i, 3.5 * f64::from(i), 3.5)).collect();
        for k in 0..24 {
            let s = 500.0 * f64::from(k);
            lanes.push(Lane::ramp(100 + k, 0, -3.5, 3.5, s, s + 250.0));
        }
        assert_eq!(lanes.len(), MAX_LANES);
        assert_eq!(check_road(&lanes), Ok(()));
    }

    #[test]
    fn each_broken_rule_is_named_and_its_lane_left_out() {
        type Edit = fn(&mut Vec<Lane>);
        let cases: [(Edit, RoadError); 12] = [
            (|l| l.clear(), RoadError::NoLanes),
            (|l| l.resize(MAX_LANES + 1, Lane::main(9, 0.0, 3.5)), RoadError::TooManyLanes { count: 33 }),
            (|l| l[1].reserved = 1, RoadError::Reserved { index: 1, id: 1 }),
            (|l| l[2].kind = 9, RoadError::UnknownKind { index: 2, id: 100, kind: 9 }),
            (|l| l[1].width_m = 0.0, RoadError::Geometry { index: 1, id: 1 }),
            (|l| l[0].center_d_m = f64::NAN, RoadError::Geometry { index: 0, id: 0 }),
            (|l| l[3].id = 100, RoadError::DuplicateId { index: 3, id: 100 }),
            (|l| l[1].merges_into = 0, RoadError::MainMergesInto { index: 1, id: 1, merges_into: 0 }),
            (|l| l[2].end_s_m = 50.0, RoadError::Extent { index: 2, id: 100 }),
            (|l| l[3].merges_into = 102, RoadError::NoMainLane { index: 3, id: 101, merges_into: 102 }),
            (|l| l[5].center_d_m = 3.5, RoadError::NoSide { index: 5, id: 103, merges_into: 1 }),
            (|l| l[4].start_s_m = 1300.0, RoadError::Overlap { index: 4, id: 102, other: 101 }),
        ];
        for (edit, want) in cases {
            let mut lanes = corridor();
            edit(&mut lanes);
            let road = SoundRoad::new(&lanes, lanes.len() as u32);
            assert_eq!(road.error(), Some(want), "{want}");
            if let Some(i) = match want {
                RoadError::NoLanes | RoadError::TooManyLanes { .. } => None,
                RoadError::Reserved { index, .. }
                | RoadError::UnknownKind { index, .. }
                | RoadError::Geometry { index, .. }
                | RoadError::DuplicateId { index, .. }
                | RoadError::MainMergesInto { index, .. }
                | RoadError::Extent { index, .. }
                | RoadError::NoMainLane { index, .. }
                | RoadError::NoSide { index, .. }
                | RoadError::Overlap { index, .. } => Some(index),
            } {
                assert!(road.lanes().len() < lanes.len(), "{want}: lane {i} is left out");
                assert!(!road.lanes().contains(&lanes[i]) || lanes[..i].contains(&lanes[i]), "{want}");
            }
            if !matches!(want, RoadError::NoLanes) {
                assert_eq!(check_road(road.lanes()), Ok(()), "{want}: what is kept is sound");
            }
        }
    }

    #[test]
    fn a_ramp_into_a_refused_main_lane_is_refused_too() {
        let mut lanes = corridor();
        lanes[0].width_m = -1.0;
        let road = SoundRoad::new(&lanes, lanes.len() as u32);
        assert_eq!(road.error(), Some(RoadError::Geometry { index: 0, id: 0 }));
        assert_eq!(road.lanes().iter().map(|l| l.id).collect::<Vec<_>>(), [1, 103]);
    }

    #[test]
    fn lanes_may_touch_and_sides_are_apart() {
        let mut lanes = corridor();
        lanes[3].start_s_m = 300.0; // the auxiliary lane begins where the ramp ends
        lanes.push(Lane::ramp(104, 1, 7.0, 3.5, 500.0, 700.0)); // after 103 on the left
        assert_eq!(check_road(&lanes), Ok(()));
        let point = Lane::ramp(105, 0, -3.5, 3.5, 1400.0, 1400.0); // at the auxiliary lane's end
        lanes.push(point);
        assert_eq!(check_road(&lanes), Err(RoadError::Overlap { index: 7, id: 105, other: 101 }));
    }

    #[test]
    fn a_description_shorter_than_its_count_is_read_as_far_as_it_goes() {
        let lanes = corridor();
        let road = SoundRoad::new(&lanes[..2], 6);
        assert_eq!(road.lanes().len(), 2);
        assert_eq!(road.error(), None);
    }
}
