//! The upper level of the bi-level calibration: minimise the paper's
//! objective `sum(1 - q_a)`, or the labels' negative log-likelihood
//! ([`Loss`]), within bounds (MR-LDM: phi1..phi8 and tau, and optionally
//! one extra parameter; the RGLC baseline: its 26 parameters) with a
//! selectable method ([`Method`]):
//! Nelder-Mead from several seeded starts on a bounded transform (the
//! default), L-BFGS on central differences from the same starts, or a
//! particle swarm over the bounds (all argmin's).
//!
//! By job: `params` (what can be fitted), `cost` (what is minimised),
//! `search` (how), `optimise` (`calibrate` and the optimisers), `anneal`,
//! `folds` (cross-validation) and `per_lag`; every public item is
//! re-exported here.

mod anneal;
mod cost;
mod folds;
mod optimise;
mod params;
mod per_lag;
mod search;

pub use anneal::*;
pub use cost::*;
pub use folds::*;
pub use optimise::*;
pub use params::*;
pub use per_lag::*;
pub use search::*;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Interaction;
    use crate::data::{Sample, Vehicle};
    use crate::labels::Label;
    use mrldm_model::lag::Kinematics;
    use mrldm_model::lag::{MergerSpacing, MrLdmParams};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn fixing_an_unknown_or_out_of_bounds_parameter_is_a_typed_error() {
        let mut search = Search::default();
        assert_eq!(search.fix::<MrLdmSetup>("tau", 1.2), Ok(()));
        match search.fix::<MrLdmSetup>("phi9", 1.0) {
            Err(FixError::Unknown { name, known }) => {
                assert!(name == "phi9" && known.starts_with("phi1, phi2"), "{known}")
            }
            other => panic!("{other:?}"),
        }
        let e = search.fix::<MrLdmSetup>("tau", 1e9).unwrap_err();
        assert!(matches!(e, FixError::OutOfBounds { value: 1e9, .. }), "{e:?}");
        assert!(e.to_string().starts_with("--fix tau=1000000000: outside its bounds ["), "{e}");
    }

    fn interaction(id: &str, n: usize) -> Interaction {
        let veh = |s: f64, d: f64, v: f64| Vehicle { kin: Kinematics { s, d, v }, len: 4.8 };
        let samples = (0..n)
            .map(|k| {
                let t = k as f64 * 0.1;
                Sample {
                    t,
                    lag: veh(25.0 * t, 0.0, 25.0),
                    merger: veh(30.0 + 22.0 * t, -3.5, 22.0),
                    leader: Some(veh(90.0 + 25.0 * t, 0.0, 25.0)),
                    ramp_end_s: 250.0,
                }
            })
            .collect();
        Interaction { id: id.into(), samples }
    }

    #[test]
    fn a_latin_hypercube_puts_one_start_in_every_stratum() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 8;
        let pts = design_points(Design::LatinHypercube, n, &LOWER, &UPPER, &mut rng);
        for d in 0..LOWER.len() {
            let mut strata: Vec<usize> =
                pts.iter().map(|p| (((p[d] - LOWER[d]) / (UPPER[d] - LOWER[d])) * n as f64).floor() as usize).collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..n).collect::<Vec<_>>(), "coordinate {d}");
        }
        // The uniform design draws the same way it always did.
        let mut a = ChaCha8Rng::seed_from_u64(3);
        let u = design_points(Design::Uniform, 2, &LOWER, &UPPER, &mut a);
        let mut b = ChaCha8Rng::seed_from_u64(3);
        let first: Vec<f64> = LOWER.iter().zip(&UPPER).map(|(lo, hi)| b.random_range(*lo..*hi)).collect();
        assert_eq!(u[0], first);
    }

    #[test]
    fn folds_split_by_interaction_evenly_and_by_seed() {
        let f = fold_of(10, 3, 7);
        assert_eq!(f, fold_of(10, 3, 7), "seeded");
        let sizes: Vec<usize> = (0..3).map(|k| f.iter().filter(|x| **x == k).count()).collect();
        assert_eq!(sizes, [4, 3, 3]);
        assert_ne!(f, fold_of(10, 3, 8), "another seed, another split");
    }

    #[test]
    fn held_out_baselines_by_hand() {
        // Two interactions of 10 do-nothing observations, two of 10 yield
        // behind; two folds of two interactions each.
        let its = [interaction("a", 10), interaction("b", 10), interaction("c", 10), interaction("d", 10)];
        let dn = vec![Label::DoNothing; 10];
        let yb = vec![Label::YieldBehind; 10];
        let data: Vec<(&Interaction, &[Label])> = vec![(&its[0], &dn), (&its[1], &dn), (&its[2], &yb), (&its[3], &yb)];
        let base = MrLdmSetup::new(MrLdmParams::default(), MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 });
        let search = Search { starts: 1, seed: 1, max_iters: 5, ..Search::default() };
        let seed = 3;
        let cv = cross_validate(&data, base, search, 2, seed, &silent()).unwrap();
        let fold = fold_of(4, 2, seed);
        assert_eq!(cv.per_fold.len(), 2);
        for f in &cv.per_fold {
            let test: Vec<usize> = (0..4).filter(|i| fold[*i] == f.fold).collect();
            let test_dn = test.iter().filter(|i| **i < 2).count();
            // Training: the other two. Both of one label -> that label is the
            // prior, and every held-out observation of the other is an error;
            // one of each -> a tie, do nothing, half wrong.
            let (want_prior, want_mae) = match test_dn {
                2 => ("yield_behind", 1.0),
                0 => ("do_nothing", 1.0),
                _ => ("do_nothing", 0.5),
            };
            assert_eq!(f.baselines.prior_label, want_prior, "fold {f:?}");
            assert!((f.baselines.prior_mae - want_mae).abs() < 1e-12, "fold {f:?}");
            // Frequencies: each label's training share; held out 1 - share.
            let train_dn = 2 - test_dn;
            let share_dn = train_dn as f64 / 2.0;
            let want_freq = (test_dn as f64 * (1.0 - share_dn) + (2 - test_dn) as f64 * share_dn) / 2.0;
            assert!((f.baselines.frequencies_mae - want_freq).abs() < 1e-12, "fold {f:?}");
            assert_eq!((f.test_interactions, f.test_observations), (2, 20));
        }
        let weighted = cv.per_fold.iter().map(|f| f.test_mae * 20.0).sum::<f64>() / 40.0;
        assert!((cv.mae - weighted).abs() < 1e-12);
        assert!(matches!(cross_validate(&data, base, search, 5, 1, &silent()), Err(FoldError::Folds { .. })));
        assert!(matches!(cross_validate(&data, base, search, 1, 1, &silent()), Err(FoldError::Folds { .. })));
    }
}
