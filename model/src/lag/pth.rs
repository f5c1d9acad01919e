//! Predictive time headway (paper, Eq. 1) and the road-aligned state it reads.
//!
//! Frame: `s` is the front-bumper position along the road, increasing in the
//! driving direction; `d` is the lateral offset of the vehicle centre. The
//! `dx` of a headway is front bumper to front bumper, as for a classic time
//! headway (car-following gaps in [`crate::dynamics`] are bumper to bumper).

use serde::{Deserialize, Serialize};

/// Floor on the follower speed in the PTH denominator, m/s.
///
/// PTH divides by the follower's speed. Below this floor (walking pace) the
/// speed is taken as the floor, so a standing lag sees a large but finite
/// headway instead of an infinity or a NaN; usmht saturates it anyway.
pub const SPEED_FLOOR_MPS: f64 = 0.5;

/// One vehicle in the road-aligned frame, as the decision model sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Kinematics {
    /// Front-bumper position along the road, m.
    pub s: f64,
    /// Lateral offset of the vehicle centre, m.
    pub d: f64,
    /// Speed along the road, m/s.
    pub v: f64,
}

impl Kinematics {
    /// True when every field is a finite number.
    pub fn is_finite(&self) -> bool {
        self.s.is_finite() && self.d.is_finite() && self.v.is_finite()
    }
}

/// `PTH = (dx + tau dv) / max(v_follower, SPEED_FLOOR_MPS)` (paper, Eq. 1),
/// with `dx = s_other - s_self`, `dv = v_other - v_self`: positive when the
/// other vehicle is, or will be after `tau`, ahead of `self`.
#[inline]
pub fn pth(this: &Kinematics, other: &Kinematics, tau_s: f64) -> f64 {
    let dx = other.s - this.s;
    let dv = other.v - this.v;
    (dx + tau_s * dv) / this.v.max(SPEED_FLOOR_MPS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(s: f64, v: f64) -> Kinematics {
        Kinematics { s, d: 0.0, v }
    }

    #[test]
    fn sign_and_prediction() {
        // Other 20 m ahead, same speed: 20 m / 10 m/s.
        assert_eq!(pth(&k(0.0, 10.0), &k(20.0, 10.0), 2.0), 2.0);
        // Other 20 m ahead but 5 m/s slower: after 2 s only 10 m ahead.
        assert_eq!(pth(&k(0.0, 10.0), &k(20.0, 5.0), 2.0), 1.0);
        // Other behind and faster: ahead after tau.
        assert!(pth(&k(0.0, 10.0), &k(-5.0, 15.0), 2.0) > 0.0);
    }

    #[test]
    fn standing_follower_is_finite() {
        let v = pth(&k(0.0, 0.0), &k(20.0, 0.0), 2.0);
        assert_eq!(v, 20.0 / SPEED_FLOOR_MPS);
        let v = pth(&k(0.0, -3.0), &k(20.0, 0.0), 2.0);
        assert!(v.is_finite());
    }
}
