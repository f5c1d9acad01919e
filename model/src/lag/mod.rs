//! MR-LDM, the merge-reactive longitudinal decision model: payoffs, the 2x4
//! game, its equilibria, the quantal response and the decision window.
//!
//! Pure functions of a state and parameters: no I/O, no clocks, no globals and
//! no heap allocation, so that simulation, calibration, the service and the
//! benchmarks all run the same code.

pub mod decision;
pub mod game;
pub mod nash;
pub mod params;
pub mod payoffs;
pub mod pth;
pub mod qre;
pub mod usmht;

pub use decision::LagDecision;

/// The most frequent of `options` by `count`, the earliest in `options` on a
/// tie; `None` when there are no options. One rule for every "dominant
/// decision" and "dominant label" in the crate.
pub fn most_frequent<T: Copy>(options: impl IntoIterator<Item = T>, count: impl Fn(T) -> usize) -> Option<T> {
    let mut best: Option<(T, usize)> = None;
    for o in options {
        let c = count(o);
        if best.is_none_or(|(_, b)| c > b) {
            best = Some((o, c));
        }
    }
    best.map(|(o, _)| o)
}
pub use game::{Composition, Game, LagAction, MergerAction};
pub use nash::{Equilibria, Equilibrium};
pub use params::MrLdmParams;
pub use payoffs::{ActionPayoffs, GameState, MergerSpacing, PayoffTrace};
pub use pth::Kinematics;

use thiserror::Error;

/// Why a parameter set or a state was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// A usmht shape parameter outside its domain.
    #[error("usmht shape parameter {name} = {value}: {reason}")]
    InvalidShape {
        /// `c` or `d`.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The rule it broke.
        reason: &'static str,
    },
    /// A model parameter outside its domain.
    #[error("parameter {name} = {value}: {rule}")]
    InvalidParam {
        /// The parameter's name as in files.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The rule it broke.
        rule: &'static str,
    },
    /// A non-finite field in a state.
    #[error("state field {vehicle}.{field} = {value}: must be finite")]
    State {
        /// Which vehicle (or `road`).
        vehicle: &'static str,
        /// Which field.
        field: &'static str,
        /// The value given.
        value: f64,
    },
}

impl ModelError {
    pub(crate) fn param(name: &'static str, value: f64, rule: &'static str) -> Self {
        ModelError::InvalidParam { name, value, rule }
    }
}

/// One lag decision solved in full: every intermediate value, the game, all
/// equilibria, the selected one and the lag's quantal response.
#[derive(Debug, Clone)]
pub struct Solution {
    /// PTH, Psi, urgency factors and per-action payoffs.
    pub trace: PayoffTrace,
    /// The composed 2x4 game.
    pub game: Game,
    /// All extreme equilibria.
    pub equilibria: Equilibria,
    /// Index of the selected equilibrium in `equilibria`.
    pub selected: usize,
    /// QRE probabilities `[yield behind, yield ahead, block, do nothing]`.
    pub qre: [f64; 4],
}

impl Solution {
    /// The selected equilibrium.
    pub fn selected_equilibrium(&self) -> Equilibrium {
        self.equilibria.as_slice().get(self.selected).copied().unwrap_or_default()
    }
}

/// A validated MR-LDM parameter set with its usmht shifts precomputed.
#[derive(Debug, Clone, Copy)]
pub struct MrLdm {
    params: MrLdmParams,
    payoffs: payoffs::PayoffModel,
}

impl MrLdm {
    /// Validates `params` and solves every usmht shift once.
    pub fn new(params: MrLdmParams) -> Result<Self, ModelError> {
        Ok(Self { payoffs: payoffs::PayoffModel::new(&params)?, params })
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &MrLdmParams {
        &self.params
    }

    /// The payoff functions (for inspection and calibration).
    pub fn payoff_model(&self) -> &payoffs::PayoffModel {
        &self.payoffs
    }

    /// The decision pipeline, once: payoffs, game, equilibria, selection,
    /// QRE; `take` picks what the caller keeps (so the hot path never copies
    /// the list of equilibria out).
    #[inline]
    fn pipeline<R>(
        &self,
        state: &GameState,
        spacing: &MergerSpacing,
        previous: Option<&Equilibrium>,
        take: impl FnOnce(PayoffTrace, Game, &Equilibria, usize, [f64; 4]) -> R,
    ) -> R {
        let trace = self.payoffs.evaluate(state, spacing);
        let game = self.params.composition.compose(&trace.payoffs);
        let mut equilibria = Equilibria::default();
        nash::equilibria_into(&game, &mut equilibria);
        let selected = nash::select(&game, equilibria.as_slice(), previous);
        let eq = equilibria.as_slice().get(selected).copied().unwrap_or_default();
        let qre = qre::quantal_response(&game, &eq, self.params.beta);
        take(trace, game, &equilibria, selected, qre)
    }

    /// The selected equilibrium and the QRE probabilities for one state: what
    /// a decision needs, without handing back every intermediate value (the
    /// hot path; [`MrLdm::solve`] gives them all).
    pub fn respond(
        &self,
        state: &GameState,
        spacing: &MergerSpacing,
        previous: Option<&Equilibrium>,
    ) -> (Equilibrium, [f64; 4]) {
        self.pipeline(state, spacing, previous, |_, _, eqs, selected, qre| {
            (eqs.as_slice().get(selected).copied().unwrap_or_default(), qre)
        })
    }

    /// Payoffs, game, equilibria, selection and QRE for one state.
    ///
    /// `previous` is the equilibrium selected at the previous step of the same
    /// lag, used to break ties by continuity. The state must be finite
    /// ([`GameState::validate`]); every output is then finite.
    pub fn solve(&self, state: &GameState, spacing: &MergerSpacing, previous: Option<&Equilibrium>) -> Solution {
        self.pipeline(state, spacing, previous, |trace, game, eqs, selected, qre| Solution {
            trace,
            game,
            equilibria: eqs.clone(),
            selected,
            qre,
        })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn most_frequent_takes_the_earliest_on_a_tie() {
        let counts = [2, 5, 5, 1];
        assert_eq!(super::most_frequent(0..4, |i| counts[i]), Some(1));
        assert_eq!(super::most_frequent(0..4, |_| 0), Some(0));
        assert_eq!(super::most_frequent(0..0, |_| 1), None);
    }
}
