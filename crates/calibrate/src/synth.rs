//! Synthetic interaction data: the Figure 4 merge scene with randomised
//! starts, driven by known parameters, with optional measurement noise. The
//! ground truth for calibration tests.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::data::{Interaction, Sample, Vehicle};
use mrldm_model::model::decision::mix64;
use mrldm_model::model::{Kinematics, LagAction};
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

/// As [`population`], each interaction with its decisions.
pub fn population_with_decisions(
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
        let merger_s = rng.random_range(-10.0..60.0);
        scene.lag = Start { s: 0.0, v: v_lag };
        scene.merger = Start { s: merger_s, v: rng.random_range(16.0..26.0) };
        scene.leader = Some(Start { s: merger_s + rng.random_range(30.0..90.0), v: rng.random_range(22.0..28.0) });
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

#[cfg(test)]
mod tests {
    use super::*;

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
