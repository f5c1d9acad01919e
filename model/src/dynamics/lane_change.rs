//! How a host-driven merger changes lanes: the gap it aims for and the speed
//! that takes it there, a safety-based gap acceptance, and a smooth lateral
//! motion. Used by the scripted scenes and the mock host.

use crate::dynamics::{IdmParams, LeaderGap};

/// The gap-acceptance rule (a MOBIL-style safety criterion): the merger takes
/// the gap when the gaps to its new leader and new follower are at least
/// `s0`, and neither the merger (behind its new leader) nor the new follower
/// (behind the merger) would have to brake harder than `safe_decel_mps2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapAcceptance {
    /// The merger's car-following parameters.
    pub merger: IdmParams,
    /// The new follower's, as the merger assumes them.
    pub follower: IdmParams,
    /// Largest deceleration the change may impose, m/s^2.
    pub safe_decel_mps2: f64,
}

impl GapAcceptance {
    /// `lead`: gap from the merger's front to the new leader's rear and the
    /// leader's speed; `follower`: gap from the follower's front to the
    /// merger's rear and the follower's speed (None: no such vehicle).
    pub fn accepts(&self, merger_v_mps: f64, lead: Option<LeaderGap>, follower: Option<LeaderGap>) -> bool {
        let own_ok = lead.is_none_or(|l| l.gap_m >= self.merger.s0_m)
            && self.merger.acceleration(merger_v_mps, lead) >= -self.safe_decel_mps2;
        let follower_ok = follower.is_none_or(|f| {
            f.gap_m >= self.follower.s0_m
                && self.follower.acceleration(f.v_mps, Some(LeaderGap::new(f.gap_m, merger_v_mps)))
                    >= -self.safe_decel_mps2
        });
        own_ok && follower_ok
    }
}

/// A gap in the target lane between two consecutive vehicles (either may
/// be missing: an open end).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gap {
    /// The rear of the vehicle ahead, m, and its speed (none: open ahead).
    pub lead: Option<(f64, f64)>,
    /// The front of the vehicle behind, m, and its speed (none: open behind).
    pub follower: Option<(f64, f64)>,
}

impl Gap {
    /// Its length, m (infinite with an open end).
    pub fn length_m(&self) -> f64 {
        match (self.lead, self.follower) {
            (Some((rear, _)), Some((front, _))) => rear - front,
            _ => f64::INFINITY,
        }
    }
}

/// Gap seeking: the merger picks the nearest gap of the target lane that is
/// long enough, and drives towards its centre at its speed.
///
/// ```text
/// c      = centre of the gap (an open end: min_gap_m / 2 from the vehicle that bounds it)
/// m      = centre of the merger, s - L / 2
/// v_gap  = speed of the gap's follower (else its leader)
/// v_want = clamp(v_gap + clamp(k (c - m), -dv_max, dv_max), 0, v0)
/// ```
///
/// Among the gaps of at least `min_gap_m` the one with the smallest |c - m|
/// is taken, every step: when a lag closes the gap (a block), it stops
/// qualifying and the merger turns to the next. `min_gap_m` is what the gap
/// acceptance needs at equal speeds; a merger in the centre of such a gap at
/// its speed is accepted. The speed stays within `dv_max` of the gap's:
/// gaps move with the traffic, so a gap behind the merger arrives by itself
/// if the merger is a little slower, and a merger far below the traffic's
/// speed could not take any gap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapSeeking {
    /// Gain from the position error to the speed, 1/s (`k`).
    pub gain_per_s: f64,
    /// Shortest gap worth aiming for, m.
    pub min_gap_m: f64,
    /// Largest difference from the gap's speed, m/s (`dv_max`).
    pub max_speed_offset_mps: f64,
}

impl Default for GapSeeking {
    fn default() -> Self {
        Self { gain_per_s: 0.3, min_gap_m: 40.0, max_speed_offset_mps: 5.0 }
    }
}

impl GapSeeking {
    /// The gap to aim for and the speed that takes a merger (front `s_m`,
    /// `length_m`, desired speed `v0_mps`) there; `None` when no gap is long
    /// enough. `gaps` in any order.
    pub fn aim(&self, s_m: f64, length_m: f64, v0_mps: f64, gaps: impl IntoIterator<Item = Gap>) -> Option<(Gap, f64)> {
        let me = s_m - 0.5 * length_m;
        let centre = |g: &Gap| match (g.lead, g.follower) {
            (Some((rear, _)), Some((front, _))) => 0.5 * (rear + front),
            (Some((rear, _)), None) => rear - 0.5 * self.min_gap_m,
            (None, Some((front, _))) => front + 0.5 * self.min_gap_m,
            (None, None) => me,
        };
        let best = gaps
            .into_iter()
            .filter(|g| g.length_m() >= self.min_gap_m)
            .min_by(|a, b| (centre(a) - me).abs().total_cmp(&(centre(b) - me).abs()))?;
        let v_gap = best.follower.or(best.lead).map_or(v0_mps, |(_, v)| v);
        let dv = self.max_speed_offset_mps;
        let want = (v_gap + (self.gain_per_s * (centre(&best) - me)).clamp(-dv, dv)).clamp(0.0, v0_mps);
        Some((best, want))
    }
}

/// Lateral progress of a lane change `elapsed_s` into a change of
/// `duration_s`: a half cosine from 0 to 1 (zero lateral speed at both ends).
pub fn lateral_progress(elapsed_s: f64, duration_s: f64) -> f64 {
    let x = (elapsed_s / duration_s).clamp(0.0, 1.0);
    0.5 * (1.0 - (std::f64::consts::PI * x).cos())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule() -> GapAcceptance {
        GapAcceptance { merger: IdmParams::default(), follower: IdmParams::default(), safe_decel_mps2: 3.0 }
    }

    #[test]
    fn gap_seeking_aims_for_the_nearest_long_enough_gap_and_its_speed() {
        let seek = GapSeeking::default();
        // Main-lane vehicles (rear, front, speed): gaps 100..150 (50 m, centre
        // 125) and 155..170 (15 m: too short), then open ahead of 175.
        let gaps = [
            Gap { lead: Some((100.0, 22.0)), follower: None },
            Gap { lead: Some((150.0, 24.0)), follower: Some((100.0, 22.0)) },
            Gap { lead: Some((170.0, 25.0)), follower: Some((155.0, 24.0)) },
            Gap { lead: None, follower: Some((175.0, 25.0)) },
        ];
        // A merger centred at 160 (front 162.4) aims for 100..150 (35 m back),
        // not the short gap it sits beside, and slows below the gap's speed.
        let (g, v) = seek.aim(162.4, 4.8, 26.0, gaps).unwrap();
        assert_eq!(g.follower, Some((100.0, 22.0)));
        assert!((v - (22.0 - 5.0)).abs() < 1e-12, "{v}: at most 5 m/s below the gap's speed");
        let (_, v) = seek.aim(135.4, 4.8, 26.0, gaps).unwrap();
        assert!((v - (22.0 + 0.3 * (125.0 - 133.0))).abs() < 1e-12, "{v}");
        // In the centre of the gap it drives at the gap's speed.
        let (_, v) = seek.aim(127.4, 4.8, 26.0, gaps).unwrap();
        assert!((v - 22.0).abs() < 1e-12);
        // Far ahead, the open end ahead of the platoon; never above v0.
        let (g, v) = seek.aim(260.0, 4.8, 26.0, gaps).unwrap();
        assert_eq!(g.lead, None);
        assert_eq!(v, 25.0 - 5.0);
        assert!(seek.aim(0.0, 4.8, 26.0, [gaps[2]]).is_none(), "only a short gap");
    }

    #[test]
    fn accepts_wide_gaps_and_refuses_tight_ones() {
        let r = rule();
        let at = |gap, v| Some(LeaderGap::new(gap, v));
        assert!(r.accepts(25.0, at(80.0, 25.0), at(60.0, 25.0)));
        assert!(r.accepts(25.0, None, None));
        assert!(!r.accepts(25.0, at(1.0, 25.0), None));
        assert!(!r.accepts(20.0, None, at(5.0, 30.0)), "a fast follower close behind");
        assert!(!r.accepts(25.0, None, at(-2.0, 25.0)), "overlapping");
    }

    #[test]
    fn lateral_profile() {
        assert_eq!(lateral_progress(0.0, 3.0), 0.0);
        assert!((lateral_progress(1.5, 3.0) - 0.5).abs() < 1e-15);
        assert_eq!(lateral_progress(3.0, 3.0), 1.0);
        assert_eq!(lateral_progress(9.0, 3.0), 1.0);
    }
}
