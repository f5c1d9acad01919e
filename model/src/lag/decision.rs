//! The repeated game of one lag: solve, respond, sample, hold for a window
//! (paper, Eq. 10 and Section II-F).

use rand::{Rng, RngCore};
use rand_distr::StandardNormal;

use crate::lag::game::LagAction;
use crate::lag::nash::Equilibrium;
use crate::lag::payoffs::{GameState, MergerSpacing};
use crate::lag::{ModelError, MrLdm};

/// A window shorter than this fraction of a step counts as expired, so that
/// float round-off in `window - n dt` does not hold a decision one step long.
const WINDOW_ROUNDING: f64 = 1e-6;

/// Whether a window with `remaining_s` left has expired at a step of
/// `dt_s`: the rule [`LagDecision::step`] resamples by, and that a scorer
/// holding decisions the same way (the calibration's held-window scoring)
/// must follow.
pub fn window_expired(remaining_s: f64, dt_s: f64) -> bool {
    remaining_s <= WINDOW_ROUNDING * dt_s
}

/// Mixes a 64-bit value (SplitMix64 finaliser): decorrelates nearby seeds.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random generator of one agent: a function of the run seed and the
/// agent id only, so that adding or removing other agents changes nothing.
pub fn agent_rng(seed: u64, agent_id: u64) -> AgentRng {
    AgentRng { key: mix64(seed ^ mix64(agent_id)), draws: 0 }
}

/// A counter-based generator: draw `n` of the agent keyed `key` is
/// `mix64(key ^ mix64(n))`, a function of the seed, the agent and the
/// draw's number only. Sixteen bytes and `Copy`, so a lag's state is
/// copied cheaply; streams of different agents never run into each other
/// (each is its own key, not a place in one shared sequence).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AgentRng {
    key: u64,
    draws: u64,
}

impl AgentRng {
    /// Draws taken so far.
    pub fn draws(&self) -> u64 {
        self.draws
    }
}

impl RngCore for AgentRng {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        let x = mix64(self.key ^ mix64(self.draws));
        self.draws = self.draws.wrapping_add(1);
        x
    }

    fn fill_bytes(&mut self, dest: &mut [u8]) {
        for chunk in dest.chunks_mut(8) {
            let bytes = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
    }
}

/// What one decision step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecisionStep {
    /// The decision in force for this step.
    pub action: LagAction,
    /// The QRE probabilities of this step, column order.
    pub probabilities: [f64; 4],
    /// True when this step sampled a new decision (the window had expired).
    pub resampled: bool,
    /// The equilibrium selected this step.
    pub equilibrium: Equilibrium,
}

/// The per-lag state of the repeated game: the held decision, the time left
/// in its window, the last selected equilibrium (for continuity) and the
/// agent's own random generator. Small and `Copy` (about 90 bytes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagDecision {
    rng: AgentRng,
    held: Option<LagAction>,
    remaining_s: f64,
    previous: Option<Equilibrium>,
}

impl LagDecision {
    /// A lag with no decision yet; `seed` and `agent_id` fix its randomness.
    pub fn new(seed: u64, agent_id: u64) -> Self {
        Self { rng: agent_rng(seed, agent_id), held: None, remaining_s: 0.0, previous: None }
    }

    /// Forgets the held decision, its window and the previous equilibrium (a
    /// new interaction begins); the random stream continues.
    pub fn reset(&mut self) {
        self.held = None;
        self.remaining_s = 0.0;
        self.previous = None;
    }

    /// The decision currently held, if any.
    pub fn held(&self) -> Option<LagAction> {
        self.held
    }

    /// Seconds left in the current window.
    pub fn remaining_s(&self) -> f64 {
        self.remaining_s
    }

    /// One step of `dt_s`: solves the game (every step, so probabilities and
    /// equilibrium continuity stay current), and when the window has expired
    /// samples a new decision from the QRE and draws the next window
    /// `max(window + N(0, sigma^2), dt)`, so a decision lasts at least a step.
    pub fn step(
        &mut self,
        model: &MrLdm,
        state: &GameState,
        spacing: &MergerSpacing,
        dt_s: f64,
    ) -> Result<DecisionStep, ModelError> {
        if !dt_s.is_finite() || dt_s <= 0.0 {
            return Err(ModelError::param("dt", dt_s, "must be finite and > 0 s"));
        }
        state.validate()?;
        let (equilibrium, probabilities) = model.respond(state, spacing, self.previous.as_ref());
        self.previous = Some(equilibrium);

        let expired = self.held.is_none() || window_expired(self.remaining_s, dt_s);
        if expired {
            let u: f64 = self.rng.random();
            self.held = Some(sample(&probabilities, u));
            let params = model.params();
            let noise =
                if params.sigma_s > 0.0 { params.sigma_s * self.rng.sample::<f64, _>(StandardNormal) } else { 0.0 };
            self.remaining_s = (params.window_s + noise).max(dt_s);
        }
        self.remaining_s -= dt_s;
        Ok(DecisionStep {
            action: self.held.unwrap_or(LagAction::DoNothing),
            probabilities,
            resampled: expired,
            equilibrium,
        })
    }
}

/// Inverse-CDF sampling of a column for `u` in `[0, 1)`. If rounding leaves
/// the cumulative sum below `u`, the last column with positive probability is
/// taken, never one with probability zero.
pub fn sample(probabilities: &[f64; 4], u: f64) -> LagAction {
    let mut acc = 0.0;
    let mut last = LagAction::DoNothing;
    for (i, &w) in probabilities.iter().enumerate() {
        if w > 0.0 {
            last = LagAction::ALL[i];
            acc += w;
            if u < acc {
                return last;
            }
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lag::pth::Kinematics;
    use crate::lag::MrLdmParams;

    fn state() -> GameState {
        GameState {
            lag: Kinematics { s: 0.0, d: 0.0, v: 25.0 },
            merger: Kinematics { s: 20.0, d: 3.5, v: 22.0 },
            leader: Some(Kinematics { s: 90.0, d: 0.0, v: 25.0 }),
            ramp_end_s: 250.0,
        }
    }
    const SPACING: MergerSpacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };

    #[test]
    fn sample_respects_zero_probabilities() {
        let p = [0.0, 0.5, 0.0, 0.5];
        assert_eq!(sample(&p, 0.0), LagAction::YieldAhead);
        assert_eq!(sample(&p, 0.7), LagAction::DoNothing);
        assert_eq!(sample(&[0.0, 1.0, 0.0, 0.0], 0.999_999_999), LagAction::YieldAhead);
        // Sum slightly below one by rounding.
        assert_eq!(sample(&[0.3, 0.0, 0.7 - 1e-15, 0.0], 0.999_999_999_999_9), LagAction::Block);
    }

    #[test]
    fn an_agents_draws_depend_on_seed_agent_and_draw_only() {
        let draws = |seed, id, n: usize| {
            let mut r = agent_rng(seed, id);
            (0..n).map(|_| r.next_u64()).collect::<Vec<_>>()
        };
        assert_eq!(draws(1, 7, 100), draws(1, 7, 100));
        // Draw k of an agent is the same however many came before in a copy.
        let mut r = agent_rng(1, 7);
        let mut copy = r;
        let first = r.next_u64();
        assert_eq!((copy.next_u64(), r.draws(), copy.draws()), (first, 1, 1));
        // Other seeds and agents give unrelated streams.
        let base = draws(1, 7, 1000);
        for other in [draws(2, 7, 1000), draws(1, 8, 1000)] {
            assert_eq!(base.iter().zip(&other).filter(|(a, b)| a == b).count(), 0);
        }
        // Uniform draws of [0, 1): mean and the share below 0.1.
        let mut r = agent_rng(3, 42);
        let u: Vec<f64> = (0..200_000).map(|_| r.random::<f64>()).collect();
        let mean = u.iter().sum::<f64>() / u.len() as f64;
        let low = u.iter().filter(|&&x| x < 0.1).count() as f64 / u.len() as f64;
        assert!((mean - 0.5).abs() < 0.003 && (low - 0.1).abs() < 0.003, "mean {mean}, below 0.1: {low}");
        // A lag's whole state stays small enough to copy freely.
        assert!(std::mem::size_of::<LagDecision>() <= 96, "{}", std::mem::size_of::<LagDecision>());
    }

    #[test]
    fn window_holds_for_its_length() {
        let params = MrLdmParams { beta: 1e3, window_s: 2.0, ..Default::default() };
        let model = MrLdm::new(params).unwrap();
        let mut d = LagDecision::new(7, 1);
        let resampled: Vec<bool> =
            (0..61).map(|_| d.step(&model, &state(), &SPACING, 0.1).unwrap().resampled).collect();
        let at: Vec<usize> = resampled.iter().enumerate().filter(|(_, r)| **r).map(|(i, _)| i).collect();
        assert_eq!(at, vec![0, 20, 40, 60]);
    }

    #[test]
    fn zero_window_resamples_every_step() {
        let params = MrLdmParams { window_s: 0.0, ..Default::default() };
        let model = MrLdm::new(params).unwrap();
        let mut d = LagDecision::new(7, 1);
        for _ in 0..5 {
            assert!(d.step(&model, &state(), &SPACING, 0.05).unwrap().resampled);
        }
    }

    #[test]
    fn noisy_windows_are_reproducible_and_at_least_a_step() {
        let params = MrLdmParams { beta: 1.0, window_s: 0.3, sigma_s: 1.0, ..Default::default() };
        let model = MrLdm::new(params).unwrap();
        let run = |seed| {
            let mut d = LagDecision::new(seed, 42);
            (0..200)
                .map(|_| {
                    let s = d.step(&model, &state(), &SPACING, 0.1).unwrap();
                    (s.action, s.resampled)
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
        assert!(run(3).iter().filter(|(_, r)| *r).count() > 20);
    }

    #[test]
    fn bad_dt_and_state_are_errors() {
        let model = MrLdm::new(MrLdmParams::default()).unwrap();
        let mut d = LagDecision::new(1, 1);
        assert!(d.step(&model, &state(), &SPACING, 0.0).is_err());
        assert!(d.step(&model, &state(), &SPACING, f64::NAN).is_err());
        let mut st = state();
        st.merger.v = f64::INFINITY;
        let err = d.step(&model, &st, &SPACING, 0.1).unwrap_err().to_string();
        assert!(err.contains("merger") && err.contains('v'), "{err}");
        assert!(d.held().is_none());
    }
}
