//! The updated Soboleva modified hyperbolic tangent (usmht), the bounded
//! payoff shape of MR-LDM (paper, Section II-C).
//!
//! ```text
//! smht(u; c, d)      = (e^u - e^-u) / (e^(c u) + e^(-d u))
//! shift(c, d)        = argmax_u smht(u; c, d)
//! usmht(x, c, d, r)  = smht(r x + shift(c, d); c, d)
//! ```
//!
//! The shift is solved once, when a [`Usmht`] is built from its shape
//! parameters, and never again per step.

use crate::lag::ModelError;

/// Relative tolerance to which [`shift`] is solved.
pub const SHIFT_REL_TOL: f64 = 1e-12;

/// A usmht shape `(c, d)` with its precomputed shift.
///
/// Valid shapes have `c > 1` (the function tapers to zero as `x -> +inf` and
/// has a maximum) and `d >= 1` (the function stays bounded as `x -> -inf`:
/// for `d < 1` it grows without bound like `-e^((1-d)|u|)`, which defeats the
/// purpose of a bounded payoff). Both must be finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Usmht {
    c: f64,
    d: f64,
    shift: f64,
}

impl Usmht {
    /// Validates the shape and solves its shift.
    pub fn new(c: f64, d: f64) -> Result<Self, ModelError> {
        if !c.is_finite() || c <= 1.0 {
            return Err(ModelError::InvalidShape {
                name: "c",
                value: c,
                reason: "must be finite and > 1 (for c <= 1 usmht has no maximum to shift to)",
            });
        }
        if !d.is_finite() || d < 1.0 {
            return Err(ModelError::InvalidShape {
                name: "d",
                value: d,
                reason: "must be finite and >= 1 (for d < 1 usmht is unbounded below)",
            });
        }
        Ok(Self { c, d, shift: shift(c, d) })
    }

    /// The curvature parameter `c`.
    pub fn c(&self) -> f64 {
        self.c
    }

    /// The tail parameter `d`.
    pub fn d(&self) -> f64 {
        self.d
    }

    /// The precomputed `shift(c, d)`.
    pub fn shift(&self) -> f64 {
        self.shift
    }

    /// `usmht(x, c, d, r)`; `r = +1` or `-1` sets the direction.
    ///
    /// Finite for every finite `x` (and for `x = +-inf`, where it returns the
    /// limits); NaN only for a NaN input.
    #[inline]
    pub fn eval(&self, x: f64, r: f64) -> f64 {
        smht(r * x + self.shift, self.c, self.d)
    }
}

/// The unshifted Soboleva shape `(e^u - e^-u) / (e^(c u) + e^(-d u))`.
///
/// Evaluated with every exponent non-positive, so that no term overflows: for
/// `u >= 0` numerator and denominator are divided by `e^(c u)`, for `u < 0`
/// by `e^(-d u)`. Requires `c > 1`, `d >= 1` (see [`Usmht`]).
#[inline]
pub fn smht(u: f64, c: f64, d: f64) -> f64 {
    if u >= 0.0 {
        let second = exp_nonpositive(-(c + 1.0) * u);
        // For d = 1 the denominator's exponent is the numerator's second
        // one, the same operations on the same values: computed once.
        let tail = if d == 1.0 { second } else { exp_nonpositive(-(c + d) * u) };
        let num = exp_nonpositive(-(c - 1.0) * u) - second;
        let den = 1.0 + tail;
        num / den
    } else {
        // For d = 1 the second exponent is exactly 0 (and 0 * -inf is NaN).
        let tail = if d == 1.0 { 1.0 } else { exp_nonpositive((d - 1.0) * u) };
        let num = exp_nonpositive((1.0 + d) * u) - tail;
        let den = exp_nonpositive((c + d) * u) + 1.0;
        num / den
    }
}

/// `e^x`, with the arguments whose exponential rounds to zero (below -746)
/// answered without calling `exp`: the urgency terms (`d` = 1000) and a
/// sharp quantal response land
/// there on most calls, and the library's underflow path is slow. The same
/// value bit for bit (NaN stays NaN).
#[inline]
pub(crate) fn exp_nonpositive(x: f64) -> f64 {
    if x < -746.0 {
        0.0
    } else {
        x.exp()
    }
}

/// `shift(c, d) = argmax_u smht(u; c, d)`, solved to [`SHIFT_REL_TOL`].
///
/// `smht` is negative for `u < 0`, zero at 0 and positive for `u > 0`, so the
/// maximum lies at `u > 0`, where the derivative's numerator scaled by
/// `e^(-(1+c) u)`,
///
/// ```text
/// M(u) = (1 - c) + (1 + d) e^(-(c+d) u) + (1 + c) e^(-2u) + (1 - d) e^(-(2+c+d) u),
/// ```
///
/// falls strictly from `M(0) = 4` to `1 - c < 0` (its derivative is negative
/// for `c > 1`, `d >= 1`), so the root is unique and bisection finds it.
pub fn shift(c: f64, d: f64) -> f64 {
    let m = |u: f64| {
        (1.0 - c)
            + (1.0 + d) * (-(c + d) * u).exp()
            + (1.0 + c) * (-2.0 * u).exp()
            + (1.0 - d) * (-(2.0 + c + d) * u).exp()
    };
    let mut lo = 0.0_f64;
    let mut hi = 1.0_f64;
    while m(hi) > 0.0 {
        lo = hi;
        hi *= 2.0;
    }
    // Bisection halves the bracket each step; 200 steps are far more than the
    // 53 bits of a double need, the tolerance test ends it much earlier.
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if m(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= SHIFT_REL_TOL * hi * 0.5 {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_underflow_shortcut_is_exp_itself() {
        for x in [-745.0, -745.13, -745.14, -745.2, -746.0, -746.5, -800.0, -1e6, f64::NEG_INFINITY, -0.0, 0.0] {
            assert_eq!(exp_nonpositive(x).to_bits(), x.exp().to_bits(), "{x}");
        }
        assert!(exp_nonpositive(f64::NAN).is_nan());
    }

    /// The formula as written first, with an exponential per term.
    fn smht_reference(u: f64, c: f64, d: f64) -> f64 {
        if u >= 0.0 {
            let num = exp_nonpositive(-(c - 1.0) * u) - exp_nonpositive(-(c + 1.0) * u);
            let den = 1.0 + exp_nonpositive(-(c + d) * u);
            num / den
        } else {
            let tail = if d == 1.0 { 1.0 } else { exp_nonpositive((d - 1.0) * u) };
            let num = exp_nonpositive((1.0 + d) * u) - tail;
            let den = exp_nonpositive((c + d) * u) + 1.0;
            num / den
        }
    }

    #[test]
    fn smht_is_the_reference_formula_bit_for_bit() {
        let mut seed = 11u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for &(c, d) in &[(1.0001, 1.0), (2.0, 1.0), (3.7, 1.0), (1.5, 1000.0), (2.0, 2.0), (50.0, 1.0)] {
            for k in 0..20_000 {
                let u = match k {
                    0 => 0.0,
                    1 => f64::INFINITY,
                    2 => f64::NEG_INFINITY,
                    _ => (next() - 0.5) * 10f64.powf(6.0 * next() - 3.0),
                };
                assert_eq!(smht(u, c, d).to_bits(), smht_reference(u, c, d).to_bits(), "u {u} c {c} d {d}");
            }
        }
    }

    #[test]
    fn analytic_peak_c2_d1() {
        // smht(u; 2, 1) = (y - 1) / (y^2 - y + 1) with y = e^u: peak at y = 2.
        let s = shift(2.0, 1.0);
        assert!((s - 2f64.ln()).abs() <= 1e-12 * 2f64.ln(), "shift {s}");
        assert!((smht(s, 2.0, 1.0) - 1.0 / 3.0).abs() < 1e-15);
        let f = Usmht::new(2.0, 1.0).unwrap();
        // After the shift the peak is at x = 0 for r = +1.
        let at0 = f.eval(0.0, 1.0);
        assert!((at0 - 1.0 / 3.0).abs() < 1e-15);
        for x in [-1e-3, 1e-3, -0.1, 0.1, 1.0, -1.0] {
            assert!(f.eval(x, 1.0) < at0, "x = {x}");
        }
    }

    #[test]
    fn limits_at_infinity() {
        let f = Usmht::new(2.0, 1.0).unwrap();
        assert_eq!(f.eval(f64::INFINITY, 1.0), 0.0);
        assert_eq!(f.eval(f64::NEG_INFINITY, 1.0), -1.0);
        assert!(f.eval(1e6, 1.0).abs() < 1e-300);
        assert_eq!(f.eval(-1e6, 1.0), -1.0);
        // d = 1000: tends to zero on both sides.
        let g = Usmht::new(1.5, 1000.0).unwrap();
        for x in [-1e6, -1e3, -1.0, 1e3, 1e6] {
            let v = g.eval(x, 1.0);
            assert!(v.is_finite() && v.abs() < 1e-3, "x = {x}: {v}");
        }
        assert_eq!(g.eval(f64::NEG_INFINITY, 1.0), 0.0);
    }

    #[test]
    fn mirror_for_negative_r() {
        let f = Usmht::new(3.0, 1.0).unwrap();
        for x in [-50.0, -2.0, -0.3, 0.0, 0.7, 4.0, 1e5] {
            assert_eq!(f.eval(x, -1.0), f.eval(-x, 1.0));
        }
        assert!(f.eval(1e6, -1.0) == -1.0 && f.eval(-1e6, -1.0).abs() < 1e-300);
    }

    #[test]
    fn shift_solves_derivative_root_for_many_shapes() {
        for &c in &[1.0001, 1.01, 1.5, 2.0, 5.0, 50.0, 1e3] {
            for &d in &[1.0, 2.0, 10.0, 1000.0] {
                let f = Usmht::new(c, d).unwrap();
                let peak = f.eval(0.0, 1.0);
                assert!(peak.is_finite() && peak > 0.0 && peak <= 1.0);
                let h = 1e-4 * (1.0 + f.shift());
                assert!(f.eval(h, 1.0) <= peak && f.eval(-h, 1.0) <= peak, "c={c} d={d}");
            }
        }
    }

    #[test]
    fn finite_everywhere_for_valid_shapes() {
        for &c in &[1.0001, 2.0, 1e3] {
            for &d in &[1.0, 1000.0] {
                let f = Usmht::new(c, d).unwrap();
                let mut x = -1e6;
                while x <= 1e6 {
                    for r in [1.0, -1.0] {
                        let v = f.eval(x, r);
                        assert!(v.is_finite() && v.abs() <= 1.0, "c={c} d={d} x={x}: {v}");
                    }
                    x += 997.3;
                }
            }
        }
    }

    #[test]
    fn invalid_shapes_are_errors() {
        for (c, d) in [
            (1.0, 1.0),
            (0.5, 1.0),
            (-2.0, 1.0),
            (f64::NAN, 1.0),
            (f64::INFINITY, 1.0),
            (2.0, 0.0),
            (2.0, 0.5),
            (2.0, -1.0),
            (2.0, f64::NAN),
        ] {
            assert!(Usmht::new(c, d).is_err(), "c={c} d={d}");
        }
    }
}
