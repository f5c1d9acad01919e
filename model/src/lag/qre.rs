//! Bounded rationality: the quantal response of the lag (paper, Eqs. 11-12).
//!
//! `Q^E(f) = sum_s p_s Q(s, f)` with `p` the merger's strategy in the selected
//! equilibrium (the lag's belief), then `q(f) = softmax(Q^E(f) / beta)`.

use crate::lag::game::Game;
use crate::lag::nash::Equilibrium;

/// The lag's expected payoff of each column against the merger's mix `p`,
/// Eq. (12).
pub fn expected_lag_payoffs(game: &Game, merger: &[f64; 2]) -> [f64; 4] {
    core::array::from_fn(|f| merger[0] * game.q[0][f] + merger[1] * game.q[1][f])
}

/// `softmax(x / beta)`, computed with the largest term factored out so that
/// no exponent is positive: finite for every finite `x` and `beta > 0`, exact
/// ties get exactly equal probabilities, and the result sums to 1.
pub fn softmax(x: &[f64; 4], beta: f64) -> [f64; 4] {
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w: [f64; 4] = core::array::from_fn(|i| crate::lag::usmht::exp_nonpositive((x[i] - max) / beta));
    // The largest term is exp(0) = 1, so the sum is in [1, 4].
    let sum: f64 = w.iter().sum();
    core::array::from_fn(|i| w[i] / sum)
}

/// The lag's quantal response to the merger's strategy of `eq`, Eq. (11).
pub fn quantal_response(game: &Game, eq: &Equilibrium, beta: f64) -> [f64; 4] {
    softmax(&expected_lag_payoffs(game, &eq.p), beta)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_beta_is_best_response() {
        let q = softmax(&[0.1, 0.3, 0.2, 0.0], 1e-6);
        assert_eq!(q, [0.0, 1.0, 0.0, 0.0]);
        let q = softmax(&[0.1, 0.3, 0.29, 0.0], 1e-6);
        assert!(q[1] > 0.99999);
    }

    #[test]
    fn large_beta_tends_to_uniform() {
        let q = softmax(&[1.0, -1.0, 0.5, 0.0], 1e6);
        for x in q {
            assert!((x - 0.25).abs() < 1e-6, "{q:?}");
        }
    }

    #[test]
    fn ties_split_evenly_and_extremes_stay_finite() {
        let q = softmax(&[0.2, 0.2, -0.5, 0.2], 1e-6);
        for i in [0, 1, 3] {
            assert!((q[i] - 1.0 / 3.0).abs() < 1e-15);
        }
        assert_eq!(q[2], 0.0);
        for beta in [1e-6, 1e-3, 1.0, 1e3, 1e6] {
            let q = softmax(&[1e3, -1e3, 0.0, 999.0], beta);
            assert!(q.iter().all(|x| x.is_finite()));
            assert!((q.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn monotone_in_beta() {
        let x = [0.4, 0.1, 0.0, 0.2];
        let mut last = 1.0;
        for beta in [1e-3, 1e-2, 1e-1, 1.0, 10.0] {
            let q = softmax(&x, beta);
            assert!(q[0] <= last);
            last = q[0];
        }
    }
}
