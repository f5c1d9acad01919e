//! The Intelligent Driver Model (Treiber, Hennecke, Helbing 2000) with the
//! usual safeguards, its optional blend with the constant-acceleration
//! heuristic (the enhanced IDM of Kesting, Treiber, Helbing 2010), and the
//! ballistic position update.
//!
//! ```text
//! s*(v, dv) = s0 + max(0, v T + v dv / (2 sqrt(a b)))          dv = v - v_lead
//! a_IDM     = a [1 - (v / v0)^delta - (s* / max(s, s_min))^2]
//! a_CAH     = -max(v - v_lead, 0)^2 / (2 max(s, s_min))        the leader keeps its speed
//! a         = a_IDM                                             if c = 0 or a_IDM >= a_CAH
//!           = (1 - c) a_IDM + c [a_CAH + b tanh((a_IDM - a_CAH) / b)]   otherwise
//! ```
//!
//! bounded below by `-b_max`. `c` is the coolness: 0 (the default) is the
//! IDM exactly.

use serde::{Deserialize, Serialize};

use crate::dynamics::{CarFollowing, DynamicsError, FollowingInput, LeaderGap};

/// Smallest gap the interaction term divides by, m: a gap at or below zero
/// (touching or overlapping) still gives a finite, maximal braking demand.
pub const GAP_FLOOR_M: f64 = 0.01;

/// IDM parameters, named as in the literature.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdmParams {
    /// Desired speed `v0`, m/s.
    pub v0_mps: f64,
    /// Safe time headway `T`, s.
    pub time_headway_s: f64,
    /// Standstill distance `s0`, m.
    pub s0_m: f64,
    /// Maximum acceleration `a`, m/s^2.
    pub a_mps2: f64,
    /// Comfortable deceleration `b`, m/s^2.
    pub b_mps2: f64,
    /// Acceleration exponent `delta`.
    pub delta: f64,
    /// Largest deceleration ever commanded (physical limit), m/s^2.
    pub b_max_mps2: f64,
    /// Coolness `c` in [0, 1] of the enhanced IDM: how far a follower that
    /// finds itself closer than its desired gap, without closing in (a
    /// vehicle that cut in), trusts the situation instead of braking as
    /// IDM does. 0 is the IDM; 0.99 is the published enhanced IDM.
    pub coolness: f64,
}

impl Default for IdmParams {
    fn default() -> Self {
        Self {
            v0_mps: 30.0,
            time_headway_s: 1.5,
            s0_m: 2.0,
            a_mps2: 1.4,
            b_mps2: 2.0,
            delta: 4.0,
            b_max_mps2: 9.0,
            coolness: 0.0,
        }
    }
}

impl IdmParams {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let rules: [(&'static str, f64, bool, &'static str); 8] = [
            ("v0_mps", self.v0_mps, self.v0_mps > 0.0 && self.v0_mps <= 100.0, "must be in (0, 100] m/s"),
            (
                "time_headway_s",
                self.time_headway_s,
                (0.0..=10.0).contains(&self.time_headway_s),
                "must be in [0, 10] s",
            ),
            ("s0_m", self.s0_m, (0.0..=50.0).contains(&self.s0_m), "must be in [0, 50] m"),
            ("a_mps2", self.a_mps2, self.a_mps2 > 0.0 && self.a_mps2 <= 20.0, "must be in (0, 20] m/s^2"),
            ("b_mps2", self.b_mps2, self.b_mps2 > 0.0 && self.b_mps2 <= 20.0, "must be in (0, 20] m/s^2"),
            ("delta", self.delta, self.delta > 0.0 && self.delta <= 20.0, "must be in (0, 20]"),
            (
                "b_max_mps2",
                self.b_max_mps2,
                self.b_max_mps2 >= self.b_mps2 && self.b_max_mps2 <= 50.0,
                "must be in [b_mps2, 50] m/s^2",
            ),
            ("coolness", self.coolness, (0.0..=1.0).contains(&self.coolness), "must be in [0, 1]"),
        ];
        for (name, value, ok, rule) in rules {
            if !ok {
                return Err(DynamicsError::InvalidParam { name, value, rule });
            }
        }
        Ok(())
    }

    /// Desired gap `s*(v, dv)`, never below `s0`.
    #[inline]
    pub fn desired_gap(&self, v_mps: f64, approach_mps: f64) -> f64 {
        let v = v_mps.max(0.0);
        let dynamic = v * self.time_headway_s + v * approach_mps / (2.0 * (self.a_mps2 * self.b_mps2).sqrt());
        self.s0_m + dynamic.max(0.0)
    }

    /// The free-road term `1 - (v / v0)^delta`.
    #[inline]
    pub fn free_term(&self, v_mps: f64) -> f64 {
        let ratio = v_mps.max(0.0) / self.v0_mps;
        // delta = 4 is by far the usual value; powi is exact and faster.
        let power = if self.delta == 4.0 {
            let r2 = ratio * ratio;
            r2 * r2
        } else {
            ratio.powf(self.delta)
        };
        1.0 - power
    }

    /// IDM acceleration behind a leader `gap_m` ahead (bumper to bumper) at
    /// `v_lead_mps`, or on a free road. Bounded below by `-b_max`.
    #[inline]
    pub fn acceleration(&self, v_mps: f64, leader: Option<LeaderGap>) -> f64 {
        let Some(LeaderGap { gap_m, v_mps: v_lead_mps }) = leader else {
            return (self.a_mps2 * self.free_term(v_mps)).max(-self.b_max_mps2);
        };
        let gap = gap_m.max(GAP_FLOOR_M);
        let ratio = self.desired_gap(v_mps, v_mps - v_lead_mps) / gap;
        let idm = self.a_mps2 * (self.free_term(v_mps) - ratio * ratio);
        if self.coolness == 0.0 {
            return idm.max(-self.b_max_mps2);
        }
        // The constant-acceleration heuristic with the leader keeping its
        // speed: the deceleration that just avoids running into it.
        let closing = (v_mps.max(0.0) - v_lead_mps.max(0.0)).max(0.0);
        let cah = -closing * closing / (2.0 * gap);
        let a = if idm >= cah {
            idm
        } else {
            let b = self.b_mps2;
            (1.0 - self.coolness) * idm + self.coolness * (cah + b * ((idm - cah) / b).tanh())
        };
        a.max(-self.b_max_mps2)
    }

    /// The gap at which a follower at speed `v` behind a leader at the same
    /// speed neither accelerates nor brakes: `s*(v, 0) / sqrt(1 - (v/v0)^delta)`.
    pub fn equilibrium_gap(&self, v_mps: f64) -> f64 {
        self.desired_gap(v_mps, 0.0) / self.free_term(v_mps).max(f64::MIN_POSITIVE).sqrt()
    }
}

/// Plain IDM as a [`CarFollowing`] model: it ignores mergers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Idm(pub IdmParams);

impl CarFollowing for Idm {
    fn acceleration(&self, input: &FollowingInput) -> f64 {
        self.0.acceleration(input.v_mps, input.leader)
    }
}

/// One ballistic step of `dt_s` at constant acceleration, with an exact stop:
/// a vehicle that would reverse stops where its speed reaches zero. Returns
/// the new `(s, v)`; `v` is never negative.
#[inline]
pub fn integrate(s_m: f64, v_mps: f64, a_mps2: f64, dt_s: f64) -> (f64, f64) {
    let v = v_mps.max(0.0);
    let v_next = v + a_mps2 * dt_s;
    if v_next >= 0.0 {
        (s_m + v * dt_s + 0.5 * a_mps2 * dt_s * dt_s, v_next)
    } else {
        // Stops within the step, at t = -v / a: covers v^2 / (2 |a|).
        (s_m - v * v / (2.0 * a_mps2), 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equilibrium_gap_gives_zero_acceleration() {
        let p = IdmParams::default();
        for v in [5.0, 15.0, 25.0] {
            let gap = p.equilibrium_gap(v);
            let a = p.acceleration(v, Some(LeaderGap::new(gap, v)));
            assert!(a.abs() < 1e-12, "v={v}: a={a}");
            assert!(p.acceleration(v, Some(LeaderGap::new(gap * 1.1, v))) > 0.0);
            assert!(p.acceleration(v, Some(LeaderGap::new(gap * 0.9, v))) < 0.0);
        }
    }

    #[test]
    fn constant_speed_following_converges_to_equilibrium_gap() {
        let p = IdmParams::default();
        let (mut s, mut v) = (0.0, 20.0);
        let (mut sl, vl) = (40.0, 20.0);
        for _ in 0..20_000 {
            let a = p.acceleration(v, Some(LeaderGap::new(sl - 5.0 - s, vl)));
            (s, v) = integrate(s, v, a, 0.05);
            sl += vl * 0.05;
        }
        let gap = sl - 5.0 - s;
        assert!((gap - p.equilibrium_gap(20.0)).abs() < 1e-3, "gap {gap}");
        assert!((v - 20.0).abs() < 1e-6);
    }

    #[test]
    fn safeguards() {
        let p = IdmParams::default();
        assert!(p.desired_gap(30.0, -30.0) >= p.s0_m);
        assert!(p.desired_gap(-5.0, 0.0) == p.s0_m);
        for gap in [0.0, -3.0, 1e-300] {
            let a = p.acceleration(20.0, Some(LeaderGap::new(gap, 0.0)));
            assert_eq!(a, -p.b_max_mps2);
        }
        assert_eq!(p.acceleration(0.0, None), p.a_mps2);
    }

    #[test]
    fn exact_stop_never_reverses() {
        let (s, v) = integrate(10.0, 2.0, -4.0, 1.0);
        assert_eq!(v, 0.0);
        assert!((s - 10.5).abs() < 1e-12);
        let (s2, v2) = integrate(s, v, -4.0, 1.0);
        assert_eq!((s2, v2), (s, 0.0));
        let (s3, v3) = integrate(0.0, 2.0, 1.0, 0.5);
        assert!((s3 - 1.125).abs() < 1e-12 && (v3 - 2.5).abs() < 1e-12);
    }

    #[test]
    fn coolness_zero_is_the_idm_and_coolness_never_brakes_harder() {
        let idm = IdmParams::default();
        let cool = IdmParams { coolness: 0.99, ..idm };
        let half = IdmParams { coolness: 0.5, ..idm };
        let mut blended = 0;
        for v in [0.0, 0.5, 5.0, 15.0, 25.0, 35.0] {
            for gap in [-1.0, 0.0, 0.5, 3.0, 10.0, 30.0, 80.0, 300.0] {
                for v_lead in [0.0, 5.0, 15.0, 25.0, 40.0] {
                    let leader = Some(LeaderGap::new(gap, v_lead));
                    let a_idm = idm.acceleration(v, leader);
                    // Bit for bit the formula of the plain IDM.
                    let ratio = idm.desired_gap(v, v - v_lead) / f64::max(gap, GAP_FLOOR_M);
                    assert_eq!(a_idm, (idm.a_mps2 * (idm.free_term(v) - ratio * ratio)).max(-idm.b_max_mps2));
                    let (a_cool, a_half) = (cool.acceleration(v, leader), half.acceleration(v, leader));
                    assert!(a_cool.is_finite() && a_cool >= a_idm && a_half >= a_idm, "v {v} gap {gap} lead {v_lead}");
                    assert!(a_cool >= -cool.b_max_mps2 && a_cool <= cool.a_mps2);
                    blended += usize::from(a_cool > a_idm);
                }
            }
            assert_eq!(cool.acceleration(v, None), idm.acceleration(v, None));
        }
        assert!(blended > 20, "{blended}");
    }

    #[test]
    fn a_cool_follower_lets_a_cut_in_be_and_still_brakes_for_what_it_must() {
        let idm = IdmParams::default();
        let cool = IdmParams { coolness: 0.99, ..idm };
        // A vehicle cuts in 8 m ahead at the follower's own 25 m/s: IDM
        // brakes at its limit, the cool follower at about b.
        let cut_in = Some(LeaderGap::new(8.0, 25.0));
        assert_eq!(idm.acceleration(25.0, cut_in), -idm.b_max_mps2);
        let a = cool.acceleration(25.0, cut_in);
        assert!(a < 0.0 && a > -1.2 * cool.b_mps2, "{a}");
        // Closing at 20 m/s on a standing vehicle 30 m ahead: it brakes at
        // least as hard as stopping there needs.
        let a = cool.acceleration(20.0, Some(LeaderGap::new(30.0, 0.0)));
        assert!(a <= -20.0 * 20.0 / (2.0 * 30.0), "{a}");
        // The equilibrium is the IDM's.
        for v in [10.0, 25.0] {
            let gap = cool.equilibrium_gap(v);
            assert!(cool.acceleration(v, Some(LeaderGap::new(gap, v))).abs() < 1e-12);
        }
    }

    #[test]
    fn invalid_params_name_the_field() {
        let p = IdmParams { b_max_mps2: 1.0, ..Default::default() };
        assert!(p.validate().unwrap_err().to_string().contains("b_max_mps2"));
        let p = IdmParams { v0_mps: f64::NAN, ..Default::default() };
        assert!(p.validate().unwrap_err().to_string().contains("v0_mps"));
        for c in [-0.1, 1.5, f64::NAN] {
            let p = IdmParams { coolness: c, ..Default::default() };
            assert!(p.validate().unwrap_err().to_string().contains("coolness"), "{c}");
        }
    }
}
