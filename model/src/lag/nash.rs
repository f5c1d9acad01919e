//! All Nash equilibria of the 2x4 game, exactly, and the selection among them.
//!
//! Support enumeration specialised to a game whose row player (the merger)
//! has two actions. Let `p` be the probability that the merger changes lanes.
//! Each lag column `f` is then worth the line `Q[keep][f] + p (Q[change][f] -
//! Q[keep][f])`. A profile is an equilibrium when the lag mixes only over the
//! columns on the upper envelope at `p` and the merger's support is a best
//! response to that mix. The merger's support is `{keep}` (`p = 0`),
//! `{change}` (`p = 1`), or both, which needs the lag indifferent between two
//! columns: `p` is then a crossing of two lines. For each such `p` the lag's
//! mixes that make the merger's support optimal form a polytope cut by one
//! linear condition, whose vertices have at most two columns: pure columns
//! and two-column mixes that leave the merger indifferent.
//!
//! Enumerating those vertices returns every extreme equilibrium, also in
//! degenerate games (ties, equal columns, all-equal payoffs), where the set
//! of equilibria is a union of polytopes and the returned profiles are their
//! corners. By Nash's theorem the list is never empty.

use arrayvec::ArrayVec;
use serde::{Deserialize, Serialize};

use crate::lag::game::Game;

/// Upper bound on the extreme equilibria of a 2x4 game: at most eight merger
/// strategies (`0`, `1` and six line crossings), each with at most four pure
/// and four two-column lag vertices.
pub const MAX_EQUILIBRIA: usize = 64;

/// Relative tolerance for ties between payoffs. Each player's comparisons
/// are scaled by that player's own largest |payoff|, so that a player whose
/// payoffs are 1e-300 (or 1e300) is compared on its own scale, not the other's.
pub const TIE_TOL: f64 = 1e-12;

/// Two equilibria closer than this in every probability are one.
const SAME_PROFILE_TOL: f64 = 1e-9;

/// A mixed-strategy profile.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Equilibrium {
    /// The merger's probabilities `[change, keep]`.
    pub p: [f64; 2],
    /// The lag's probabilities `[yield behind, yield ahead, block, do nothing]`.
    pub q: [f64; 4],
}

impl Equilibrium {
    /// L1 distance between two profiles.
    pub fn distance(&self, other: &Equilibrium) -> f64 {
        let dp: f64 = self.p.iter().zip(&other.p).map(|(a, b)| (a - b).abs()).sum();
        let dq: f64 = self.q.iter().zip(&other.q).map(|(a, b)| (a - b).abs()).sum();
        dp + dq
    }
}

/// The equilibria of one game, in a fixed-capacity list (no allocation).
#[derive(Debug, Clone, Default)]
pub struct Equilibria {
    items: ArrayVec<Equilibrium, MAX_EQUILIBRIA>,
}

impl Equilibria {
    /// The equilibria found, in enumeration order: by increasing `p[change]`,
    /// then by the lag's support, lowest column first.
    pub fn as_slice(&self) -> &[Equilibrium] {
        &self.items
    }

    /// How many there are (at least one for a finite game).
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True when none were found (only for a game with non-finite payoffs).
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    fn push_unique(&mut self, e: Equilibrium) {
        let duplicate = self.as_slice().iter().any(|x| x.distance(&e) <= SAME_PROFILE_TOL);
        if !duplicate {
            // The capacity bounds every game (see MAX_EQUILIBRIA); were it ever
            // reached, further corners would be dropped, never written past.
            let _ = self.items.try_push(e);
        }
    }
}

/// The tie tolerances of a game's two players.
#[derive(Debug, Clone, Copy)]
struct Tolerance {
    /// For comparisons of the merger's payoffs.
    merger: f64,
    /// For comparisons of the lag's payoffs.
    lag: f64,
}

/// [`TIE_TOL`] times each player's largest |payoff|. No floor: payoffs of
/// 1e-300 still have their differences of 1e-300 compared (an all-zero
/// player compares exactly, where only equal values tie anyway).
fn tolerance(game: &Game) -> Tolerance {
    let scale = |m: &[[f64; 4]; 2]| m.iter().flatten().fold(0.0_f64, |acc, x| acc.max(x.abs()));
    Tolerance { merger: TIE_TOL * scale(&game.p), lag: TIE_TOL * scale(&game.q) }
}

/// Expected payoffs `(merger, lag)` of a profile.
pub fn expected_payoffs(game: &Game, e: &Equilibrium) -> (f64, f64) {
    let mut pe = 0.0;
    let mut qe = 0.0;
    for s in 0..2 {
        for f in 0..4 {
            let w = e.p[s] * e.q[f];
            pe += w * game.p[s][f];
            qe += w * game.q[s][f];
        }
    }
    (pe, qe)
}

/// All extreme Nash equilibria of `game` (see the module doc).
///
/// Empty only if a payoff is not finite; callers validate that first.
pub fn equilibria(game: &Game) -> Equilibria {
    let mut out = Equilibria::default();
    equilibria_into(game, &mut out);
    out
}

/// [`equilibria`] written into `out` (cleared first): the set is 3 kB, and
/// returning it copies it, which a caller on a hot path avoids this way.
pub fn equilibria_into(game: &Game, out: &mut Equilibria) {
    out.items.clear();
    if !game.is_finite() {
        return;
    }
    let Tolerance { merger: eps_p, lag: eps_q } = tolerance(game);
    let (change, keep) = (0, 1);
    let slope: [f64; 4] = core::array::from_fn(|f| game.q[change][f] - game.q[keep][f]);
    // The merger's gain from changing lanes against each lag column.
    let gain: [f64; 4] = core::array::from_fn(|f| game.p[change][f] - game.p[keep][f]);

    // Candidate merger strategies: pure keep, line crossings inside (0, 1),
    // pure change; sorted so the enumeration order is deterministic.
    let mut cands = [0.0_f64; 8];
    let mut n = 0;
    cands[n] = 0.0;
    n += 1;
    for f in 0..4 {
        for g in (f + 1)..4 {
            let den = slope[f] - slope[g];
            if den.abs() <= eps_q {
                continue;
            }
            let p = (game.q[keep][g] - game.q[keep][f]) / den;
            if p > 0.0 && p < 1.0 && !cands[..n].iter().any(|c| (c - p).abs() <= SAME_PROFILE_TOL) {
                cands[n] = p;
                n += 1;
            }
        }
    }
    cands[n] = 1.0;
    n += 1;
    cands[..n].sort_by(f64::total_cmp);

    for &p in &cands[..n] {
        let value: [f64; 4] = core::array::from_fn(|f| game.q[keep][f] + p * slope[f]);
        let best = value.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let on_envelope: [bool; 4] = core::array::from_fn(|f| value[f] >= best - eps_q);
        let merger = [p, 1.0 - p];
        // The merger's support is optimal when the lag's mix gives changing a
        // gain >= 0 (pure change), <= 0 (pure keep) or = 0 (mixed).
        let gain_ok = |g: f64| {
            if p == 1.0 {
                g >= -eps_p
            } else if p == 0.0 {
                g <= eps_p
            } else {
                g.abs() <= eps_p
            }
        };
        for f in 0..4 {
            if !on_envelope[f] {
                continue;
            }
            if gain_ok(gain[f]) {
                let mut q = [0.0; 4];
                q[f] = 1.0;
                out.push_unique(Equilibrium { p: merger, q });
            }
            // Two-column vertices: mixes of a column the merger gains against
            // with one it loses against, leaving it exactly indifferent.
            for g in (f + 1)..4 {
                if !on_envelope[g] {
                    continue;
                }
                let (hi, lo) = if gain[f] > eps_p && gain[g] < -eps_p {
                    (f, g)
                } else if gain[g] > eps_p && gain[f] < -eps_p {
                    (g, f)
                } else {
                    continue;
                };
                let w_hi = -gain[lo] / (gain[hi] - gain[lo]);
                let mut q = [0.0; 4];
                q[hi] = w_hi;
                q[lo] = 1.0 - w_hi;
                out.push_unique(Equilibrium { p: merger, q });
            }
        }
    }
}

/// True when both strategies are probability vectors (to `tol`) and no
/// player gains from a pure deviation more than `tol` times that player's
/// own largest |payoff| (at least 1e-300 of it), so that games whose players
/// differ in scale by many orders of magnitude are judged fairly.
pub fn is_equilibrium(game: &Game, e: &Equilibrium, tol: f64) -> bool {
    let simplex =
        |v: &[f64]| v.iter().all(|&x| (-tol..=1.0 + tol).contains(&x)) && (v.iter().sum::<f64>() - 1.0).abs() <= tol;
    if !simplex(&e.p) || !simplex(&e.q) {
        return false;
    }
    let scale = tolerance(game);
    let (tol_p, tol_q) = (tol * (scale.merger / TIE_TOL).max(1e-300), tol * (scale.lag / TIE_TOL).max(1e-300));
    let (pe, qe) = expected_payoffs(game, e);
    let lag_dev = (0..4).all(|f| e.p[0] * game.q[0][f] + e.p[1] * game.q[1][f] <= qe + tol_q);
    let merger_dev = (0..2).all(|s| (0..4).map(|f| e.q[f] * game.p[s][f]).sum::<f64>() <= pe + tol_p);
    lag_dev && merger_dev
}

/// The index of the equilibrium to play, by a deterministic rule:
///
/// 1. drop every equilibrium that another Pareto-dominates (payoff dominance:
///    no worse for both players, better for one);
/// 2. if the previous step's profile is known, keep those nearest to it (L1),
///    so that a repeated game does not jump between equivalent equilibria;
/// 3. then the highest expected payoff of the lag, then of the merger;
/// 4. then the first in enumeration order.
///
/// Returns 0 for an empty list.
pub fn select(game: &Game, eqs: &[Equilibrium], previous: Option<&Equilibrium>) -> usize {
    let tol = tolerance(game);
    let eps = Tolerance { merger: tol.merger * 1e3, lag: tol.lag * 1e3 };
    let pay: ArrayVec<(f64, f64), MAX_EQUILIBRIA> =
        eqs.iter().take(MAX_EQUILIBRIA).map(|e| expected_payoffs(game, e)).collect();
    let eqs = &eqs[..pay.len()];
    let pay = &pay[..];
    let dominated = |i: usize| {
        let (pi, qi) = pay[i];
        pay.iter()
            .any(|&(pj, qj)| pj >= pi - eps.merger && qj >= qi - eps.lag && (pj > pi + eps.merger || qj > qi + eps.lag))
    };
    let mut best: Option<usize> = None;
    for i in 0..eqs.len() {
        if dominated(i) {
            continue;
        }
        let Some(b) = best else {
            best = Some(i);
            continue;
        };
        if better(i, b, eqs, pay, previous, eps) {
            best = Some(i);
        }
    }
    best.unwrap_or(0)
}

/// Rules 2 and 3 of [`select`]: is candidate `i` strictly preferred to `b`?
fn better(
    i: usize,
    b: usize,
    eqs: &[Equilibrium],
    pay: &[(f64, f64)],
    prev: Option<&Equilibrium>,
    eps: Tolerance,
) -> bool {
    if let Some(prev) = prev {
        let (di, db) = (eqs[i].distance(prev), eqs[b].distance(prev));
        if (di - db).abs() > SAME_PROFILE_TOL {
            return di < db;
        }
    }
    let ((pi, qi), (pb, qb)) = (pay[i], pay[b]);
    if (qi - qb).abs() > eps.lag {
        return qi > qb;
    }
    pi > pb + eps.merger
}

#[cfg(test)]
mod tests {
    use super::*;

    fn game(p: [[f64; 4]; 2], q: [[f64; 4]; 2]) -> Game {
        Game { p, q }
    }

    fn check_all(g: &Game) -> Equilibria {
        let eqs = equilibria(g);
        assert!(!eqs.is_empty(), "no equilibrium for {g:?}");
        for e in eqs.as_slice() {
            assert!(is_equilibrium(g, e, 1e-9), "{e:?} is not an equilibrium of {g:?}");
        }
        eqs
    }

    #[test]
    fn matching_pennies_extended() {
        // Lag columns 0/1 are matching pennies; columns 2/3 are dominated.
        let g =
            game([[1.0, -1.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0]], [[-1.0, 1.0, -5.0, -5.0], [1.0, -1.0, -5.0, -5.0]]);
        let eqs = check_all(&g);
        assert_eq!(eqs.len(), 1);
        let e = eqs.as_slice()[0];
        assert!((e.p[0] - 0.5).abs() < 1e-12 && (e.q[0] - 0.5).abs() < 1e-12 && e.q[2] == 0.0);
    }

    #[test]
    fn dominant_strategies() {
        // Merger: change dominates. Lag: block is best against change.
        let g = game([[2.0, 2.0, 2.0, 2.0], [0.0, 0.0, 0.0, 0.0]], [[0.0, 0.1, 0.9, 0.2], [0.0, 0.0, 0.0, 1.0]]);
        let eqs = check_all(&g);
        assert_eq!(eqs.len(), 1);
        assert_eq!(eqs.as_slice()[0], Equilibrium { p: [1.0, 0.0], q: [0.0, 0.0, 1.0, 0.0] });
    }

    #[test]
    fn all_equal_payoffs() {
        let g = game([[0.5; 4]; 2], [[0.5; 4]; 2]);
        let eqs = check_all(&g);
        // Every pure profile is an extreme equilibrium: 2 x 4.
        assert_eq!(eqs.len(), 8);
        assert_eq!(select(&g, eqs.as_slice(), None), 0);
    }

    #[test]
    fn coordination_game_has_three_and_selects_payoff_dominant() {
        let g =
            game([[3.0, 0.0, -9.0, -9.0], [0.0, 1.0, -9.0, -9.0]], [[3.0, 0.0, -9.0, -9.0], [0.0, 1.0, -9.0, -9.0]]);
        let eqs = check_all(&g);
        assert_eq!(eqs.len(), 3, "{:?}", eqs.as_slice());
        let i = select(&g, eqs.as_slice(), None);
        assert_eq!(eqs.as_slice()[i], Equilibrium { p: [1.0, 0.0], q: [1.0, 0.0, 0.0, 0.0] });
    }

    #[test]
    fn continuity_breaks_payoff_ties() {
        // Merger indifferent everywhere, lag indifferent between columns 0, 1.
        let g = game([[0.0; 4]; 2], [[1.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]]);
        let eqs = check_all(&g);
        let prev = Equilibrium { p: [1.0, 0.0], q: [0.0, 1.0, 0.0, 0.0] };
        let i = select(&g, eqs.as_slice(), Some(&prev));
        assert_eq!(eqs.as_slice()[i], prev);
        let j = select(&g, eqs.as_slice(), None);
        assert_eq!(eqs.as_slice()[j].q, [1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn players_on_very_different_scales_are_each_compared_on_their_own() {
        // The lag's best column against the merger's only sensible row must
        // win, however large or small the merger's payoffs are.
        let g = game([[1e-300, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1e300]], [[1.0, 2.0, 3.0, 4.0], [4.0, 3.0, 2.0, 1.0]]);
        let eqs = check_all(&g);
        // Against keep (p = 0) the lag's columns are worth 4, 3, 2, 1: only
        // column 0 is a best reply there (the shared tolerance let all four
        // through). At p = 1/2 every column is worth 2.5, and the merger is
        // indifferent against columns 0 to 2 on its own scale: those three
        // mixed profiles are equilibria too.
        let expected = [
            Equilibrium { p: [0.0, 1.0], q: [1.0, 0.0, 0.0, 0.0] },
            Equilibrium { p: [0.5, 0.5], q: [1.0, 0.0, 0.0, 0.0] },
            Equilibrium { p: [0.5, 0.5], q: [0.0, 1.0, 0.0, 0.0] },
            Equilibrium { p: [0.5, 0.5], q: [0.0, 0.0, 1.0, 0.0] },
        ];
        assert_eq!(eqs.as_slice(), &expected[..]);
        let tiny =
            game([[3e-300, 1e-300, 0.0, 0.0], [0.0, 2e-300, 0.0, 0.0]], [[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]]);
        check_all(&tiny);
    }

    #[test]
    fn non_finite_game_gives_none() {
        let mut g = game([[0.0; 4]; 2], [[0.0; 4]; 2]);
        g.q[1][2] = f64::NAN;
        assert!(equilibria(&g).is_empty());
    }

    mod props {
        use super::*;
        use proptest::prelude::*;

        fn matrix(values: impl Strategy<Value = f64> + Clone) -> impl Strategy<Value = [[f64; 4]; 2]> {
            proptest::array::uniform2(proptest::array::uniform4(values))
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(2000))]

            #[test]
            fn random_games_have_only_true_equilibria(p in matrix(-1e3..1e3f64), q in matrix(-1e3..1e3f64)) {
                check_all(&game(p, q));
            }

            // Small integers make ties, equal columns and dominated rows common.
            #[test]
            fn degenerate_games_have_only_true_equilibria(
                p in matrix((-2i32..=2).prop_map(f64::from)),
                q in matrix((-2i32..=2).prop_map(f64::from)),
            ) {
                let g = game(p, q);
                let eqs = check_all(&g);
                let i = select(&g, eqs.as_slice(), None);
                prop_assert!(i < eqs.len());
            }

            // Each player's payoffs on its own scale, many orders of magnitude
            // apart: only true equilibria, and the selection is one of them.
            #[test]
            fn players_of_very_different_scales_have_only_true_equilibria(
                p in matrix(-1.0..1.0f64),
                q in matrix(-1.0..1.0f64),
                (ep, eq) in (-300i32..300, -300i32..300),
            ) {
                let scale = |m: [[f64; 4]; 2], e: i32| m.map(|row| row.map(|x| x * 10f64.powi(e)));
                let g = game(scale(p, ep), scale(q, eq));
                let eqs = check_all(&g);
                prop_assert!(select(&g, eqs.as_slice(), None) < eqs.len());
            }

            // Every pure equilibrium found by brute force is among the extreme ones.
            #[test]
            fn finds_every_pure_equilibrium(
                p in matrix((-3i32..=3).prop_map(f64::from)),
                q in matrix((-3i32..=3).prop_map(f64::from)),
            ) {
                let g = game(p, q);
                let eqs = equilibria(&g);
                for s in 0..2 {
                    for f in 0..4 {
                        let mut e = Equilibrium::default();
                        e.p[s] = 1.0;
                        e.q[f] = 1.0;
                        if is_equilibrium(&g, &e, 1e-12) {
                            prop_assert!(eqs.as_slice().iter().any(|x| x.distance(&e) < 1e-9), "missing {e:?}");
                        }
                    }
                }
            }
        }
    }
}
