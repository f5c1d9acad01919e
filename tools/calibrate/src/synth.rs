//! Synthetic interaction data: the Figure 4 merge scene with randomised
//! starts, driven by known parameters, with optional measurement noise. The
//! ground truth for calibration tests.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::data::{Interaction, Sample, Vehicle};
use mrldm_model::lag::decision::mix64;
use mrldm_model::lag::{Kinematics, LagAction};
use mrldm_model::profile::Profile;
use mrldm_scenario::merge::{Agent, MergeScene, SceneError, Start};

/// `n` interactions of `profile`'s lag, seeds `seed, seed + 1, ...`. `noise`
/// is the standard deviation of Gaussian noise added to every position (m)
/// and speed (m/s), 0 for none.
pub fn interactions(profile: &Profile, n: usize, seed: u64, noise: f64) -> Result<Vec<Interaction>, SceneError> {
    population(std::slice::from_ref(profile), n, seed, noise)
}

/// As [`interactions`], for a population of drivers: interaction `k`'s lag
/// drives with `profiles[k % profiles.len()]`. Empty for no profile.
pub fn population(profiles: &[Profile], n: usize, seed: u64, noise: f64) -> Result<Vec<Interaction>, SceneError> {
    Ok(population_with_decisions(profiles, n, seed, noise)?.into_iter().map(|(it, _)| it).collect())
}

/// An interaction with the lag's decision in force at each of its samples
/// (`None` before its first decision): what the labels try to recover.
pub type Decided = (Interaction, Vec<Option<LagAction>>);

/// How the starts of the synthetic scenes are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scenes {
    /// Lag 20-28 m/s, merger 10 m behind to 60 m ahead at 16-26 m/s, leader
    /// 30-90 m ahead of the merger at 22-28 m/s.
    #[default]
    Figure4,
    /// As `Figure4`, but the merger 0-6 m/s slower than the lag (still
    /// accelerating on its ramp) and the leader within 2 m/s of the lag's
    /// speed, so that the lag's time gap to its leader moves with what the
    /// lag does, not with speeds drawn apart.
    Ramp,
    /// As `Ramp`, but the merger's front 0-60 m ahead of the lag's: the lag
    /// starts behind the merger, as it does in recorded merges (a lag is the
    /// main-lane vehicle behind the merger), so yielding ahead or blocking
    /// means closing on the leader to come beside or ahead of it.
    MergerAhead,
}

/// As [`population`], each interaction with its decisions.
pub fn population_with_decisions(
    profiles: &[Profile],
    n: usize,
    seed: u64,
    noise: f64,
) -> Result<Vec<Decided>, SceneError> {
    population_in(Scenes::Figure4, profiles, n, seed, noise)
}

/// As [`population_with_decisions`], in the given scenes.
pub fn population_in(
    scenes: Scenes,
    profiles: &[Profile],
    n: usize,
    seed: u64,
    noise: f64,
) -> Result<Vec<Decided>, SceneError> {
    let mut out = Vec::with_capacity(n);
    if profiles.is_empty() {
        return Ok(out);
    }
    for k in 0..n as u64 {
        let profile = &profiles[k as usize % profiles.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(mix64(seed.wrapping_add(k)));
        let mut scene = MergeScene::default();
        let v_lag = rng.random_range(20.0..28.0);
        let merger_from_m = if scenes == Scenes::MergerAhead { 0.0 } else { -10.0 };
        let merger_s = rng.random_range(merger_from_m..60.0);
        scene.lag = Start { s: 0.0, v: v_lag };
        let (merger_v, leader_v) = match scenes {
            Scenes::Figure4 => (16.0..26.0, 22.0..28.0),
            Scenes::Ramp | Scenes::MergerAhead => (v_lag - 6.0..v_lag, v_lag - 2.0..v_lag + 2.0),
        };
        scene.merger = Start { s: merger_s, v: rng.random_range(merger_v) };
        scene.leader = Some(Start { s: merger_s + rng.random_range(30.0..90.0), v: rng.random_range(leader_v) });
        scene.gore_s = merger_s.max(0.0) + rng.random_range(20.0..80.0);
        scene.ramp_end_s = scene.gore_s + rng.random_range(150.0..300.0);
        let mut p = *profile;
        p.mr_idm.idm.v0_mps = v_lag.max(1.0);
        let run = scene.run(&p, seed.wrapping_add(k))?;
        let len = scene.vehicle_length_m;
        let mut jitter = |x: f64| if noise > 0.0 { x + noise * rng.sample::<f64, _>(StandardNormal) } else { x };
        let mut samples = Vec::new();
        let mut decisions = Vec::new();
        let mut by_t = run.samples.chunk_by(|a, b| a.t == b.t);
        for group in &mut by_t {
            let find = |agent| group.iter().find(|s| s.agent == agent);
            let (Some(l), Some(m)) = (find(Agent::Lag), find(Agent::Merger)) else { continue };
            let mut veh = |s: &mrldm_scenario::Sample| Vehicle {
                kin: Kinematics { s: jitter(s.s), d: s.d, v: jitter(s.v).max(0.0) },
                len,
            };
            let lag = veh(l);
            let merger = veh(m);
            let leader = find(Agent::Leader).map(&mut veh);
            samples.push(Sample { t: l.t, lag, merger, leader, ramp_end_s: scene.ramp_end_s });
            decisions.push(l.decision);
        }
        out.push((Interaction { id: format!("synth-{k}"), samples }, decisions));
    }
    Ok(out)
}

/// The labels of `n` interactions of `profile` against their decisions.
pub fn agreement(
    scenes: Scenes,
    profile: &Profile,
    n: usize,
    seed: u64,
) -> Result<crate::labels::Agreement, SceneError> {
    let mut agreement = crate::labels::Agreement::default();
    for (it, decisions) in population_in(scenes, std::slice::from_ref(profile), n, seed, 0.0)? {
        for (d, l) in decisions.iter().zip(crate::labels::label(&it).unwrap_or_default()) {
            agreement.add(*d, l);
        }
    }
    Ok(agreement)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_target_closing_blocking_and_yielding_ahead_show_as_gap_closing() {
        // The profiles that mostly block, yield ahead, do nothing and yield
        // behind: most of each decision's samples carry its label
        // (docs/CALIBRATION.md's table).
        let target = |name| {
            let mut p = Profile::builtin(name).unwrap();
            p.execution.closing = mrldm_model::dynamics::Closing::Target;
            p
        };
        let share = |name, d| agreement(Scenes::Ramp, &target(name), 60, 2).unwrap().share(d).unwrap();
        let block = share("aggressive", LagAction::Block);
        let ahead = share("cooperative", LagAction::YieldAhead);
        let nothing = share("passive", LagAction::DoNothing);
        let behind = share("polite", LagAction::YieldBehind);
        assert!(block >= 0.6 && ahead >= 0.6 && nothing >= 0.6 && behind >= 0.6, "{block} {ahead} {nothing} {behind}");
        // The paper's closing in the same scenes, and the target closing in
        // the Figure 4 scenes: most blocks are not seen.
        let paper = agreement(Scenes::Ramp, &Profile::builtin("aggressive").unwrap(), 60, 2).unwrap();
        assert!(paper.share(LagAction::Block).unwrap() < 0.2, "{}", paper.table());
        let figure4 = agreement(Scenes::Figure4, &target("aggressive"), 60, 2).unwrap();
        assert!(figure4.share(LagAction::Block).unwrap() < 0.5, "{}", figure4.table());
    }

    #[test]
    fn with_the_merger_ahead_every_closing_decision_shows_as_gap_closing() {
        // Every lag starts behind its merger, as in recorded merges; with the
        // hardest target closing, the closing decisions that make up most of
        // a profile's samples carry gap closing (docs/CALIBRATION.md's table).
        let hard = |name| {
            let mut p = Profile::builtin(name).unwrap();
            p.execution.closing = mrldm_model::dynamics::Closing::Target;
            p.execution.closing_accel_factor = 4.0;
            p
        };
        for (it, _) in population_in(Scenes::MergerAhead, &[hard("aggressive")], 60, 2, 0.0).unwrap() {
            assert!(it.samples[0].merger.kin.s >= it.samples[0].lag.kin.s, "{}", it.id);
        }
        let aggressive = agreement(Scenes::MergerAhead, &hard("aggressive"), 60, 2).unwrap();
        let cooperative = agreement(Scenes::MergerAhead, &hard("cooperative"), 60, 2).unwrap();
        let ramp = agreement(Scenes::Ramp, &hard("aggressive"), 60, 2).unwrap();
        let (ahead, block) =
            (aggressive.share(LagAction::YieldAhead).unwrap(), aggressive.share(LagAction::Block).unwrap());
        let cooperative_ahead = cooperative.share(LagAction::YieldAhead).unwrap();
        let ramp_ahead = ramp.share(LagAction::YieldAhead).unwrap();
        assert!(ahead >= 0.6 && block >= 0.6 && cooperative_ahead >= 0.6, "{ahead} {block} {cooperative_ahead}");
        // In ramp scenes some mergers start behind the lag: a yield ahead
        // there has nothing to close, and fewer are seen.
        assert!(ramp_ahead < ahead, "ramp {ramp_ahead}, merger ahead {ahead}");
    }

    #[test]
    fn a_population_alternates_its_profiles_with_the_same_seeds() {
        let (a, b) = (Profile::builtin("polite").unwrap(), Profile::builtin("aggressive").unwrap());
        let mixed = population(&[a, b], 4, 3, 0.0).unwrap();
        let only_a = interactions(&a, 4, 3, 0.0).unwrap();
        let only_b = interactions(&b, 4, 3, 0.0).unwrap();
        assert_eq!(mixed[0], only_a[0]);
        assert_eq!(mixed[1], only_b[1]);
        assert_eq!(mixed[2], only_a[2]);
        assert_ne!(mixed[1], only_a[1]);
        assert!(population(&[], 4, 3, 0.0).unwrap().is_empty());
    }
}
