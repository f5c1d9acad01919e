//! The merging driver: when a vehicle on an acceleration lane takes a gap,
//! and how it drives until it has changed lanes. One rule for every place
//! that drives a merger: the mock host, the scripted scenes, and the
//! service for a merger a host hands it.
//!
//! - Gap acceptance ([`GapAcceptance`]) from the gore on; in the last
//!   [`Urgency::within_m`] of the ramp the merger accepts harder braking
//!   behind it, and squeezes into a gap whose new follower can still brake
//!   to its speed ([`Urgency::forced_fits`]), as drivers who run out of ramp
//!   do.
//! - On the ramp: IDM at a desired speed (the host's gap seeking, or its own
//!   `v0`), behind the ramp's leader, and a late, firm stop before the end
//!   of the ramp ([`ramp_end_accel`]).
//! - Changing lanes: IDM behind its new leader and behind the old one until
//!   it has left the ramp.
//!
//! Also here: [`Body`], a vehicle's extent on the road, with the one
//! overlap (collision) rule and the [`MergerView`] a lag's car-following
//! reads.

use crate::dynamics::{GapAcceptance, IdmParams, LeaderGap, MergerView};

/// A merger does not brake for the end of its ramp until stopping there
/// needs this deceleration, m/s^2: late and firm, as drivers do, rather
/// than creeping along the whole ramp.
pub const RAMP_END_DECEL_MPS2: f64 = 3.5;
/// The hardest a merger brakes for the end of its ramp, m/s^2.
pub const RAMP_END_HARD_DECEL_MPS2: f64 = 8.0;

/// The acceleration that stops a vehicle (speed `v_mps`) `s0_m` before the
/// end of its ramp, `to_end_m` ahead: none (infinite) while a stop there
/// needs less than [`RAMP_END_DECEL_MPS2`], then the deceleration it needs
/// (at most [`RAMP_END_HARD_DECEL_MPS2`]); at or past the stop line, the
/// hardest braking (integration stops a vehicle, it never reverses).
pub fn ramp_end_accel(v_mps: f64, to_end_m: f64, s0_m: f64) -> f64 {
    let room = to_end_m - s0_m;
    // NaN room (an unknown end) stops too.
    if room.is_nan() || room <= 0.0 {
        return -RAMP_END_HARD_DECEL_MPS2;
    }
    let needed = v_mps * v_mps / (2.0 * room);
    if needed < RAMP_END_DECEL_MPS2 {
        f64::INFINITY
    } else {
        -needed.min(RAMP_END_HARD_DECEL_MPS2)
    }
}

/// How a merger near the end of its ramp lowers its demands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Urgency {
    /// The last stretch of the ramp where it applies, m.
    pub within_m: f64,
    /// The braking the merger may then impose behind it, m/s^2.
    pub safe_decel_mps2: f64,
    /// A forced merge: the braking the new follower would need to slow to
    /// the merger's speed, m/s^2.
    pub forced_decel_mps2: f64,
    /// The new follower's reaction time a forced merge assumes, s.
    pub reaction_s: f64,
}

impl Default for Urgency {
    fn default() -> Self {
        Self { within_m: 120.0, safe_decel_mps2: 5.0, forced_decel_mps2: 4.0, reaction_s: 0.5 }
    }
}

impl Urgency {
    /// A forced merge fits: the new leader is at least `s0_m` ahead, and the
    /// new follower, after its reaction time, can brake to the merger's
    /// speed at [`Urgency::forced_decel_mps2`] without closing the gap below
    /// `s0_m`. IDM's own acceptance asks much more of a gap when the merger
    /// is slow (its desired gap grows with the square of the speed
    /// difference), so without this rule a merger that reached the end of
    /// the ramp slowly waits for a gap of 100 m or more.
    pub fn forced_fits(&self, v_mps: f64, lead: Option<LeaderGap>, follower: Option<LeaderGap>, s0_m: f64) -> bool {
        let lead_ok = lead.is_none_or(|l| l.gap_m >= s0_m);
        let follower_ok = follower.is_none_or(|f| {
            let closing = (f.v_mps * f.v_mps - v_mps * v_mps).max(0.0) / (2.0 * self.forced_decel_mps2);
            f.gap_m >= s0_m + f.v_mps * self.reaction_s + closing
        });
        lead_ok && follower_ok
    }
}

/// What a merger sees at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergerSituation {
    /// Its speed, m/s.
    pub v_mps: f64,
    /// Distance from its front to the end of the ramp, m.
    pub to_ramp_end_m: f64,
    /// Whether it is past the gore (lane changes are allowed).
    pub past_gore: bool,
    /// The target lane's vehicle ahead of it.
    pub main_lead: Option<LeaderGap>,
    /// The target lane's vehicle behind it: the gap from its front to the
    /// merger's rear, and its speed.
    pub main_follower: Option<LeaderGap>,
    /// The vehicle ahead on the ramp (or whatever it must not overrun).
    pub ramp_lead: Option<LeaderGap>,
}

/// The merging driver ([module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergerDriver {
    /// The merger's car-following.
    pub idm: IdmParams,
    /// The gap-acceptance rule away from the end of the ramp.
    pub gap_rule: GapAcceptance,
    /// How it lowers its demands near the end of the ramp.
    pub urgency: Urgency,
}

impl MergerDriver {
    /// Whether it starts its lane change now.
    pub fn takes_gap(&self, s: &MergerSituation) -> bool {
        if !s.past_gore {
            return false;
        }
        let urgent = s.to_ramp_end_m < self.urgency.within_m;
        let rule = if urgent {
            GapAcceptance { safe_decel_mps2: self.urgency.safe_decel_mps2, ..self.gap_rule }
        } else {
            self.gap_rule
        };
        rule.accepts(s.v_mps, s.main_lead, s.main_follower)
            || (urgent && self.urgency.forced_fits(s.v_mps, s.main_lead, s.main_follower, self.gap_rule.follower.s0_m))
    }

    /// Its acceleration on the ramp, aiming for `desired_v_mps`.
    pub fn on_ramp(&self, s: &MergerSituation, desired_v_mps: f64) -> f64 {
        let aiming = IdmParams { v0_mps: desired_v_mps, ..self.idm };
        aiming.acceleration(s.v_mps, s.ramp_lead).min(ramp_end_accel(s.v_mps, s.to_ramp_end_m, self.idm.s0_m))
    }

    /// Its acceleration while changing lanes.
    pub fn changing(&self, s: &MergerSituation) -> f64 {
        self.idm.acceleration(s.v_mps, s.main_lead).min(self.idm.acceleration(s.v_mps, s.ramp_lead))
    }
}

/// A vehicle's extent on the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Front-bumper position along the road, m.
    pub s_m: f64,
    /// Lateral centre, m.
    pub d_m: f64,
    /// Speed, m/s.
    pub v_mps: f64,
    /// Length, m.
    pub length_m: f64,
    /// Width, m.
    pub width_m: f64,
}

impl Body {
    /// `ahead` as this vehicle's leader: the gap from this front to its rear.
    pub fn gap_to(&self, ahead: &Body) -> LeaderGap {
        LeaderGap::new(ahead.s_m - ahead.length_m - self.s_m, ahead.v_mps)
    }

    /// Two vehicles collide: they overlap laterally and along the road.
    pub fn overlaps(&self, other: &Body) -> bool {
        let lateral = (self.d_m - other.d_m).abs() < 0.5 * (self.width_m + other.width_m);
        let longitudinal = self.s_m - self.length_m < other.s_m && other.s_m - other.length_m < self.s_m;
        lateral && longitudinal
    }
}

impl MergerView {
    /// The merger as lag `lag` sees it, on a ramp ending at `ramp_end_s`,
    /// with `lag_leader` the lag's leader other than the merger.
    pub fn of(lag: &Body, merger: &Body, ramp_end_s: f64, lag_leader: Option<&Body>) -> Self {
        MergerView {
            gap_m: lag.gap_to(merger).gap_m,
            v_mps: merger.v_mps,
            dy_m: (merger.d_m - lag.d_m).abs(),
            dx_ramp_m: (ramp_end_s - merger.s_m).max(0.0),
            room_ahead_m: lag_leader.map(|l| merger.gap_to(l).gap_m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn driver() -> MergerDriver {
        let idm = IdmParams::default();
        MergerDriver {
            idm,
            gap_rule: GapAcceptance { merger: idm, follower: idm, safe_decel_mps2: 3.0 },
            urgency: Urgency::default(),
        }
    }

    fn situation(to_end: f64) -> MergerSituation {
        MergerSituation {
            v_mps: 20.0,
            to_ramp_end_m: to_end,
            past_gore: true,
            main_lead: Some(LeaderGap::new(30.0, 20.0)),
            main_follower: Some(LeaderGap::new(25.0, 22.0)),
            ramp_lead: None,
        }
    }

    #[test]
    fn a_tight_gap_is_taken_only_near_the_end_of_the_ramp() {
        let d = driver();
        assert!(!d.takes_gap(&situation(300.0)), "far from the end the rule wants more room");
        assert!(d.takes_gap(&situation(50.0)), "near the end the merger squeezes in");
        assert!(!d.takes_gap(&MergerSituation { past_gore: false, ..situation(50.0) }), "not before the gore");
        let closing = MergerSituation { main_follower: Some(LeaderGap::new(3.0, 30.0)), ..situation(50.0) };
        assert!(!d.takes_gap(&closing), "not in front of a fast follower 3 m behind");
    }

    #[test]
    fn the_ramp_end_stop_is_late_firm_and_never_passes_the_line() {
        assert_eq!(ramp_end_accel(20.0, 300.0, 2.0), f64::INFINITY, "no braking while a stop is easy");
        let a = ramp_end_accel(20.0, 50.0, 2.0);
        assert!((-RAMP_END_HARD_DECEL_MPS2..=-RAMP_END_DECEL_MPS2).contains(&a), "{a}");
        assert_eq!(ramp_end_accel(5.0, 1.0, 2.0), -RAMP_END_HARD_DECEL_MPS2, "at the stop line");
        assert_eq!(ramp_end_accel(5.0, f64::NAN, 2.0), -RAMP_END_HARD_DECEL_MPS2, "unknown room: stop");
        // Driven by it, a merger stops before the line from any speed.
        for v0 in [5.0, 15.0, 25.0, 33.0] {
            let (mut s, mut v) = (0.0, v0);
            let end = 200.0;
            for _ in 0..2000 {
                let a = driver().on_ramp(&MergerSituation { v_mps: v, to_ramp_end_m: end - s, ..situation(0.0) }, v0);
                (s, v) = crate::dynamics::integrate(s, v, a.min(2.0), 0.05);
            }
            assert!(s <= end && v < 0.5, "v0 {v0}: s {s}, v {v}");
        }
    }

    #[test]
    fn overlap_is_symmetric_and_needs_both_directions() {
        let a = Body { s_m: 10.0, d_m: 0.0, v_mps: 20.0, length_m: 5.0, width_m: 2.0 };
        for (b, expected) in [
            (Body { s_m: 14.0, ..a }, true),
            (Body { s_m: 15.0, ..a }, false),
            (Body { s_m: 12.0, d_m: 1.9, ..a }, true),
            (Body { s_m: 12.0, d_m: 2.0, ..a }, false),
            (Body { s_m: 6.0, length_m: 30.0, ..a }, true),
        ] {
            assert_eq!(a.overlaps(&b), expected, "{b:?}");
            assert_eq!(b.overlaps(&a), expected, "{b:?}");
        }
    }

    #[test]
    fn the_merger_view_measures_from_the_lag() {
        let lag = Body { s_m: 0.0, d_m: 0.0, v_mps: 25.0, length_m: 5.0, width_m: 2.0 };
        let merger = Body { s_m: 30.0, d_m: -3.5, v_mps: 22.0, ..lag };
        let leader = Body { s_m: 80.0, d_m: 0.0, ..lag };
        let view = MergerView::of(&lag, &merger, 200.0, Some(&leader));
        assert_eq!((view.gap_m, view.dy_m, view.dx_ramp_m, view.room_ahead_m), (25.0, 3.5, 170.0, Some(45.0)));
    }
}
