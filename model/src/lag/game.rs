//! The 2x4 normal-form game of MR-LDM (paper, Table I) and how the
//! per-action payoffs compose its eight cells (docs/MODEL.md, "Composition").

use serde::{Deserialize, Serialize};

use crate::lag::payoffs::ActionPayoffs;

/// Lower bound of every usmht payoff with `d >= 1`: `usmht` lies in `(-1, 1)`.
pub const PAYOFF_FLOOR: f64 = -1.0;

/// The merger's actions, in row order of the game.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MergerAction {
    /// Change lanes into the main lane (row 0).
    Change,
    /// Keep straight on the ramp (row 1).
    Keep,
}

/// The lag's longitudinal decisions, in column order of the game.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, strum::IntoStaticStr)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum LagAction {
    /// Decelerate so the merger enters ahead (column 0).
    YieldBehind,
    /// Close up to the leader so the merger enters behind (column 1).
    YieldAhead,
    /// Stay beside the merger so it cannot enter (column 2).
    Block,
    /// No strategic adjustment (column 3).
    DoNothing,
}

impl LagAction {
    /// All four, in column order.
    pub const ALL: [LagAction; 4] =
        [LagAction::YieldBehind, LagAction::YieldAhead, LagAction::Block, LagAction::DoNothing];

    /// Column index in the game.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The action of a column index (`0..4`).
    pub fn from_index(i: usize) -> Option<LagAction> {
        Self::ALL.get(i).copied()
    }

    /// The snake_case name used in files, the same as the wire decision's.
    pub fn name(self) -> &'static str {
        self.into()
    }
}

/// A bimatrix game: rows are the merger's actions (change, keep), columns the
/// lag's (yield behind, yield ahead, block, do nothing).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Game {
    /// The merger's payoffs `P[row][column]`.
    #[serde(rename = "P")]
    pub p: [[f64; 4]; 2],
    /// The lag's payoffs `Q[row][column]`.
    #[serde(rename = "Q")]
    pub q: [[f64; 4]; 2],
}

impl Game {
    /// True when all sixteen payoffs are finite.
    pub fn is_finite(&self) -> bool {
        self.p.iter().chain(self.q.iter()).flatten().all(|x| x.is_finite())
    }
}

/// How the six per-action payoffs fill the eight cells of the game.
///
/// The paper gives one payoff per own action; a game in which every cell
/// copies its own action's payoff has a dominant action for each player and
/// nothing for the equilibrium to do. Each variant below makes each player's
/// payoff depend on the other's action without adding a parameter;
/// docs/MODEL.md compares them on the paper's findings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Composition {
    /// Every cell is the action's own paper payoff, except the one outcome
    /// that hinges on both choices: a block against a merger that changes
    /// lanes anyway is the conflict the paper wants simultaneity to expose,
    /// worth the payoff floor to both players. Block thus pays only if the
    /// merger keeps straight, and the merger keeps straight against a block.
    #[default]
    Outcome,
    /// `Q(change, f) = Q*_f`, `Q(keep, f) = Q*_DN`: a reaction to a merge
    /// that does not happen is worth no more than doing nothing.
    Conflict,
    /// `Q(change, f) = Q*_f`, `Q(keep, f) = -Q*_f` for the active actions,
    /// `Q(keep, DN) = Q*_DN`: what would pay against a merge is a loss when
    /// the merger keeps straight.
    Sign,
}

impl Composition {
    /// All variants, for comparisons.
    pub const ALL: [Composition; 3] = [Composition::Outcome, Composition::Conflict, Composition::Sign];

    /// Fills the 2x4 game from the per-action payoffs.
    pub fn compose(self, a: &ActionPayoffs) -> Game {
        const CHANGE: usize = 0;
        const KEEP: usize = 1;
        let dn = a.do_nothing;
        // The merger's rows is the same for every variant: keeping straight is
        // worth P*_Keep whatever the lag does; changing lanes is worth
        // P*_Change against a yield, the floor against a block (the conflict
        // the paper wants simultaneity to expose), and the mean of the two
        // against a lag that does nothing.
        let mut p = [[0.0; 4]; 2];
        p[CHANGE] = [a.change, a.change, PAYOFF_FLOOR, 0.5 * (a.change + PAYOFF_FLOOR)];
        p[KEEP] = [a.keep; 4];

        let mut q = [[0.0; 4]; 2];
        match self {
            Composition::Outcome => {
                q[CHANGE] = [a.yield_behind, a.yield_ahead, PAYOFF_FLOOR, dn];
                q[KEEP] = [a.yield_behind, a.yield_ahead, a.block, dn];
            }
            Composition::Conflict => {
                q[CHANGE] = [a.yield_behind, a.yield_ahead, a.block, dn];
                q[KEEP] = [dn; 4];
            }
            Composition::Sign => {
                q[CHANGE] = [a.yield_behind, a.yield_ahead, a.block, dn];
                q[KEEP] = [-a.yield_behind, -a.yield_ahead, -a.block, dn];
            }
        }
        Game { p, q }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: ActionPayoffs =
        ActionPayoffs { yield_behind: 0.3, yield_ahead: -0.2, block: 0.1, do_nothing: 0.05, change: 0.4, keep: 0.2 };

    #[test]
    fn every_composition_couples_the_players() {
        for c in Composition::ALL {
            let g = c.compose(&A);
            // The merger's payoff for changing depends on the lag's column...
            assert_ne!(g.p[0][0], g.p[0][2], "{c:?}");
            // ...and the lag's payoff for some column depends on the row.
            assert!((0..4).any(|f| g.q[0][f] != g.q[1][f]), "{c:?}");
        }
    }

    #[test]
    fn outcome_cells() {
        let g = Composition::Outcome.compose(&A);
        assert_eq!(g.q[0], [0.3, -0.2, PAYOFF_FLOOR, 0.05]);
        assert_eq!(g.q[1], [0.3, -0.2, 0.1, 0.05]);
        assert_eq!(g.p[0], [0.4, 0.4, -1.0, -0.3]);
        assert_eq!(g.p[1], [0.2; 4]);
    }

    #[test]
    fn action_names_and_indices_round_trip() {
        for (i, a) in LagAction::ALL.iter().enumerate() {
            assert_eq!(a.index(), i);
            assert_eq!(LagAction::from_index(i), Some(*a));
            assert_eq!(serde_json::to_string(a).unwrap(), format!("\"{}\"", a.name()));
        }
        assert_eq!(LagAction::from_index(4), None);
    }
}
