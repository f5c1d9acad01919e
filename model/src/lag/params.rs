//! MR-LDM parameters: one serde struct, loadable from TOML, validated once.

use serde::{Deserialize, Serialize};

use crate::lag::game::Composition;
use crate::lag::ModelError;

/// The MR-LDM parameter set: the paper's nine calibrated parameters
/// (`phi1..phi8`, `tau`), bounded rationality `beta`, and the decision window.
///
/// Every field has a default, so a TOML table may name only what it changes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MrLdmParams {
    /// usmht curvature of the yield-behind payoff, Eq. (2); also of the
    /// merger's lead term, Eq. (8). Lower -> more yield behind. `> 1`.
    pub phi1: f64,
    /// usmht curvature of the yield-ahead payoff, Eq. (3). Lower -> more
    /// yield ahead. `> 1`.
    pub phi2: f64,
    /// usmht curvature of the leader-dissuasion term of yield ahead, Eq. (3).
    /// `> 1`.
    pub phi3: f64,
    /// usmht curvature of the lateral urgency factor `s_lat`, Eq. (6). `> 1`.
    pub phi4: f64,
    /// usmht curvature of the ramp-end urgency factor `s_ramp`, Eq. (7). `> 1`.
    pub phi5: f64,
    /// Constant do-nothing payoff, Eq. (4). Higher -> more do nothing.
    pub phi6: f64,
    /// usmht curvature of the block payoff, Eq. (5). Lower -> more block. `> 1`.
    pub phi7: f64,
    /// usmht curvature of the merger's lag term, Eq. (8). `> 1`.
    pub phi8: f64,
    /// PTH prediction horizon, s (Eq. 1). `>= 0`.
    pub tau: f64,
    /// Bounded-rationality coefficient of the QRE, Eq. (11). `> 0`; small is
    /// rational, large is close to uniform.
    pub beta: f64,
    /// Decision window: how long a sampled decision is held, s (Eq. 10). `>= 0`.
    pub window_s: f64,
    /// Standard deviation of the Gaussian perturbation of the window, s. `>= 0`.
    pub sigma_s: f64,
    /// How the per-action payoffs fill the 2x4 game (docs/MODEL.md).
    pub composition: Composition,
    /// **Extension, not in the paper** (0, the default, is the paper's
    /// model): weight of the ramp-yield term added to the yield-behind
    /// payoff, `ramp_yield * exp(-t_ramp / 2 s)` with `t_ramp` the merger's
    /// remaining ramp in seconds (docs/MODEL.md, "Extension: ramp yield").
    /// `0 <= ramp_yield <= 10`.
    pub ramp_yield: f64,
    /// **Extension, not in the paper** (0, the default, is the paper's
    /// model): weight of the leader-rate terms. With `r = (v_Lead - v_Lag) /
    /// v_Lag`, the rate at which the lag's time gap to its leader opens, and
    /// `x = tanh(r / 0.1)`: `leader_rate * max(x, 0)` is added to the
    /// yield-behind payoff and `leader_rate * max(-x, 0)` to the yield-ahead
    /// payoff (docs/MODEL.md, "Extension: leader rate").
    /// `0 <= leader_rate <= 10`.
    pub leader_rate: f64,
}

impl Default for MrLdmParams {
    fn default() -> Self {
        Self {
            phi1: 2.0,
            phi2: 2.0,
            phi3: 2.0,
            phi4: 2.0,
            phi5: 2.0,
            phi6: 0.1,
            phi7: 3.0,
            phi8: 2.0,
            tau: 2.0,
            beta: 0.02,
            window_s: 2.0,
            sigma_s: 0.0,
            composition: Composition::default(),
            ramp_yield: 0.0,
            leader_rate: 0.0,
        }
    }
}

/// Largest accepted `|phi6|`, `tau`, window and sigma: beyond these a value is
/// a unit mistake, not a driver.
const MAX_PHI6: f64 = 1e3;
const MAX_TAU_S: f64 = 60.0;
const MAX_WINDOW_S: f64 = 3600.0;
/// Accepted range of `beta` (the QRE is tested over it).
pub const BETA_RANGE: (f64, f64) = (1e-6, 1e6);

impl MrLdmParams {
    /// Checks every field; the error names the field and the rule it broke.
    pub fn validate(&self) -> Result<(), ModelError> {
        for (name, value) in [
            ("phi1", self.phi1),
            ("phi2", self.phi2),
            ("phi3", self.phi3),
            ("phi4", self.phi4),
            ("phi5", self.phi5),
            ("phi7", self.phi7),
            ("phi8", self.phi8),
        ] {
            if !value.is_finite() || value <= 1.0 {
                return Err(ModelError::param(name, value, "must be finite and > 1 (usmht curvature c)"));
            }
        }
        let checks: [(&'static str, f64, bool, &'static str); 7] = [
            ("phi6", self.phi6, self.phi6.abs() <= MAX_PHI6, "must be finite, |phi6| <= 1000"),
            ("tau", self.tau, (0.0..=MAX_TAU_S).contains(&self.tau), "must be in [0, 60] s"),
            ("beta", self.beta, (BETA_RANGE.0..=BETA_RANGE.1).contains(&self.beta), "must be in [1e-6, 1e6]"),
            ("window_s", self.window_s, (0.0..=MAX_WINDOW_S).contains(&self.window_s), "must be in [0, 3600] s"),
            ("sigma_s", self.sigma_s, (0.0..=MAX_WINDOW_S).contains(&self.sigma_s), "must be in [0, 3600] s"),
            ("ramp_yield", self.ramp_yield, (0.0..=10.0).contains(&self.ramp_yield), "must be in [0, 10]"),
            ("leader_rate", self.leader_rate, (0.0..=10.0).contains(&self.leader_rate), "must be in [0, 10]"),
        ];
        for (name, value, ok, rule) in checks {
            // A NaN fails every range test above, so `ok` is false for it.
            if !ok {
                return Err(ModelError::param(name, value, rule));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_toml_round_trips() {
        let p = MrLdmParams::default();
        p.validate().unwrap();
        let text = toml::to_string(&p).unwrap();
        let back: MrLdmParams = toml::from_str(&text).unwrap();
        assert_eq!(p, back);
    }

    #[test]
    fn partial_toml_keeps_defaults() {
        let p: MrLdmParams = toml::from_str("phi6 = 0.4\nbeta = 0.2").unwrap();
        assert_eq!(p.phi6, 0.4);
        assert_eq!(p.beta, 0.2);
        assert_eq!(p.phi1, MrLdmParams::default().phi1);
    }

    #[test]
    fn unknown_field_is_rejected() {
        let err = toml::from_str::<MrLdmParams>("phi9 = 1.0").unwrap_err();
        assert!(err.to_string().contains("phi9"), "{err}");
    }

    #[test]
    fn each_bad_value_names_its_field() {
        type Setter = fn(&mut MrLdmParams);
        let cases: [(&str, Setter); 8] = [
            ("phi1", |p| p.phi1 = 1.0),
            ("phi4", |p| p.phi4 = f64::NAN),
            ("phi7", |p| p.phi7 = 0.3),
            ("phi6", |p| p.phi6 = f64::INFINITY),
            ("tau", |p| p.tau = -1.0),
            ("beta", |p| p.beta = 0.0),
            ("window_s", |p| p.window_s = f64::NAN),
            ("sigma_s", |p| p.sigma_s = -0.1),
        ];
        for (field, set) in cases {
            let mut p = MrLdmParams::default();
            set(&mut p);
            let msg = p.validate().unwrap_err().to_string();
            assert!(msg.contains(field), "{field}: {msg}");
        }
    }
}
