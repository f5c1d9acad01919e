//! Driver profiles: a named MR-LDM parameter set with the MR-IDM parameters
//! that execute its decisions, and the built-in profiles.
//!
//! The built-ins differ from `default` in the parameters the paper's Results
//! section ties to each driver type (docs/MODEL.md, "Profiles"):
//! `polite` lowers phi1 (more yield behind), `cooperative` lowers phi2 (more
//! yield ahead), `aggressive` lowers phi7 and phi2 and raises phi3 (more
//! block), `passive` raises phi6 (more do nothing).

use serde::{Deserialize, Serialize};

use crate::dynamics::{DynamicsError, ExecutionParams, Executor, MrIdmParams};
use crate::lag::{ModelError, MrLdm, MrLdmParams};

/// One driver profile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Profile {
    /// MR-LDM decision parameters.
    pub mrldm: MrLdmParams,
    /// MR-IDM car-following parameters.
    pub mr_idm: MrIdmParams,
    /// How yield ahead and block adjust the car-following parameters.
    pub execution: ExecutionParams,
}

/// Why a profile was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// A decision parameter.
    #[error("mrldm: {0}")]
    Model(#[from] ModelError),
    /// A dynamics parameter.
    #[error("dynamics: {0}")]
    Dynamics(#[from] DynamicsError),
}

/// One `[[profile]]` table of a configuration file: a name, the built-in
/// profile it starts from (`default` when absent) and the fields it
/// overrides, table by table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileEntry {
    /// The profile's name.
    pub name: String,
    /// The built-in profile to start from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    /// Overrides of [`Profile::mrldm`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mrldm: Option<toml::Table>,
    /// Overrides of [`Profile::mr_idm`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mr_idm: Option<toml::Table>,
    /// Overrides of [`Profile::execution`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub execution: Option<toml::Table>,
    /// A **population**: MR-LDM parameter sets (each a table of overrides of
    /// this profile's `mrldm`), one of which each agent of the profile
    /// drives with, chosen by its id ([`member_of`]). Empty: one set for
    /// all.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub population: Vec<toml::Table>,
}

/// Which member of a population of `size` the agent `id` drives with,
/// under the service's `seed`: a hash of both, so a run is reproducible and
/// an agent keeps its member for as long as it exists.
pub fn member_of(seed: u64, id: u64, size: usize) -> usize {
    if size == 0 {
        return 0;
    }
    (crate::lag::decision::mix64(seed ^ crate::lag::decision::mix64(id ^ 0x706f_7075_6c61_7465)) % size as u64) as usize
}

/// Why a `[[profile]]` table was refused; each names the profile.
#[derive(Debug, thiserror::Error)]
pub enum ProfileSpecError {
    /// Two tables share a name.
    #[error("profile.name: {0:?} is defined twice")]
    Duplicate(String),
    /// The base is not a built-in profile.
    #[error("profile.base: {base:?} of profile {name:?} is not built in (use one of {})", BUILTIN.join(", "))]
    UnknownBase {
        /// The profile.
        name: String,
        /// Its base.
        base: String,
    },
    /// A field is unknown or of the wrong type.
    #[error("profile {name:?}: {source}")]
    Field {
        /// The profile.
        name: String,
        /// The TOML decoder's error.
        #[source]
        source: Box<toml::de::Error>,
    },
    /// A parameter is outside its domain.
    #[error("profile {name:?}: {source}")]
    Invalid {
        /// The profile.
        name: String,
        /// Which parameter and why.
        #[source]
        source: ProfileError,
    },
}

/// Merges `over` into `base`, table by table (values in `over` win).
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

impl ProfileEntry {
    /// The entry that reproduces `profile` (and its `population`) exactly
    /// under `name` (every field written out), for writing an effective
    /// configuration.
    pub fn of(name: &str, profile: &Profile, population: &[MrLdmParams]) -> Self {
        let table = |v: Result<toml::Table, toml::ser::Error>| v.ok();
        Self {
            name: name.into(),
            base: None,
            mrldm: table(toml::Table::try_from(profile.mrldm)),
            mr_idm: table(toml::Table::try_from(profile.mr_idm)),
            execution: table(toml::Table::try_from(profile.execution)),
            population: population.iter().filter_map(|m| table(toml::Table::try_from(m))).collect(),
        }
    }

    /// The population's parameter sets, each validated: this profile's
    /// `mrldm` with the member's overrides. Empty when there is none.
    pub fn resolve_population(&self, profile: &Profile) -> Result<Vec<MrLdmParams>, ProfileSpecError> {
        let field = |e| ProfileSpecError::Field { name: self.name.clone(), source: Box::new(e) };
        let base = toml::Table::try_from(profile.mrldm).unwrap_or_default();
        let mut out = Vec::with_capacity(self.population.len());
        for member in &self.population {
            let mut table = base.clone();
            merge(&mut table, member.clone());
            let params: MrLdmParams = table.try_into().map_err(field)?;
            let invalid = |e| ProfileSpecError::Invalid { name: self.name.clone(), source: ProfileError::Model(e) };
            MrLdm::new(params).map_err(invalid)?;
            out.push(params);
        }
        Ok(out)
    }

    /// The validated profile: the base with the overrides applied.
    pub fn resolve(&self) -> Result<Profile, ProfileSpecError> {
        let base_name = self.base.as_deref().unwrap_or("default");
        let unknown = || ProfileSpecError::UnknownBase { name: self.name.clone(), base: base_name.into() };
        let base = Profile::builtin(base_name).ok_or_else(unknown)?;
        let field = |e| ProfileSpecError::Field { name: self.name.clone(), source: Box::new(e) };
        let section = |mut table: toml::Table, over: &Option<toml::Table>| {
            if let Some(over) = over {
                merge(&mut table, over.clone());
            }
            table
        };
        // A parameter struct always serialises to a table.
        let as_table = |v: Result<toml::Table, toml::ser::Error>| v.unwrap_or_default();
        let profile = Profile {
            mrldm: section(as_table(toml::Table::try_from(base.mrldm)), &self.mrldm).try_into().map_err(field)?,
            mr_idm: section(as_table(toml::Table::try_from(base.mr_idm)), &self.mr_idm).try_into().map_err(field)?,
            execution: section(as_table(toml::Table::try_from(base.execution)), &self.execution)
                .try_into()
                .map_err(field)?,
        };
        profile.prepare().map_err(|source| ProfileSpecError::Invalid { name: self.name.clone(), source })?;
        Ok(profile)
    }
}

/// A configuration's profile, resolved: its name, its parameters and, for a
/// population, its members' decision parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileSpec {
    /// The name agents' profiles are configured by.
    pub name: String,
    /// Decision, car-following and execution parameters.
    pub profile: Profile,
    /// A population's members: each agent of the profile decides with the
    /// one its id picks, executing with `profile`'s MR-IDM. Empty (most
    /// profiles): every agent decides with `profile.mrldm`.
    pub members: Vec<MrLdmParams>,
}

impl ProfileSpec {
    /// A profile that is not a population.
    pub fn new(name: impl Into<String>, profile: Profile) -> Self {
        Self { name: name.into(), profile, members: Vec::new() }
    }

    /// The built-in profiles, in [`BUILTIN`] order.
    pub fn builtins() -> Vec<ProfileSpec> {
        BUILTIN.iter().filter_map(|n| Some(ProfileSpec::new(*n, Profile::builtin(n)?))).collect()
    }
}

/// The profiles of a configuration's `[[profile]]` tables, by index; the
/// built-ins, in [`BUILTIN`] order, when there are none.
pub fn resolve_all(entries: &[ProfileEntry]) -> Result<Vec<ProfileSpec>, ProfileSpecError> {
    if entries.is_empty() {
        return Ok(ProfileSpec::builtins());
    }
    let mut out: Vec<ProfileSpec> = Vec::with_capacity(entries.len());
    for entry in entries {
        if out.iter().any(|s| s.name == entry.name) {
            return Err(ProfileSpecError::Duplicate(entry.name.clone()));
        }
        let profile = entry.resolve()?;
        let members = entry.resolve_population(&profile)?;
        out.push(ProfileSpec { name: entry.name.clone(), profile, members });
    }
    Ok(out)
}

/// The names of the built-in profiles, in a fixed order.
pub const BUILTIN: [&str; 5] = ["default", "polite", "cooperative", "aggressive", "passive"];

impl Profile {
    /// A built-in profile by name.
    pub fn builtin(name: &str) -> Option<Profile> {
        let base = MrLdmParams::default();
        let mrldm = match name {
            "default" => base,
            "polite" => MrLdmParams { phi1: 1.2, ..base },
            "cooperative" => MrLdmParams { phi2: 1.05, ..base },
            "aggressive" => MrLdmParams { phi2: 1.5, phi3: 3.0, phi7: 1.2, ..base },
            "passive" => MrLdmParams { phi6: 0.4, ..base },
            _ => return None,
        };
        Some(Profile { mrldm, ..Profile::default() })
    }

    /// Validates every parameter and prepares the model and the executor.
    pub fn prepare(&self) -> Result<(MrLdm, Executor), ProfileError> {
        Ok((MrLdm::new(self.mrldm)?, Executor::new(self.mr_idm, self.execution)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_are_valid_and_distinct() {
        let all: Vec<Profile> = BUILTIN.iter().map(|n| Profile::builtin(n).unwrap()).collect();
        for (i, p) in all.iter().enumerate() {
            p.prepare().unwrap();
            for q in &all[i + 1..] {
                assert_ne!(p, q);
            }
        }
        assert!(Profile::builtin("reckless").is_none());
    }

    #[test]
    fn toml_profile_with_nested_tables() {
        let text = "[mrldm]\nphi6 = 0.3\n[mr_idm.idm]\nv0_mps = 25.0\n[execution]\nv0_boost_mps = 3.0\n";
        let p: Profile = toml::from_str(text).unwrap();
        assert_eq!(p.mrldm.phi6, 0.3);
        assert_eq!(p.mr_idm.idm.v0_mps, 25.0);
        assert_eq!(p.execution.v0_boost_mps, 3.0);
        p.prepare().unwrap();
        let bad: Profile = toml::from_str("[mr_idm.idm]\nb_mps2 = -1.0\n").unwrap();
        assert!(bad.prepare().unwrap_err().to_string().contains("b_mps2"));
        // The enhanced IDM's coolness: off unless given, refused outside [0, 1].
        assert_eq!(p.mr_idm.idm.coolness, 0.0);
        let cool: Profile = toml::from_str("[mr_idm.idm]\ncoolness = 0.99\n").unwrap();
        assert_eq!(cool.mr_idm.idm.coolness, 0.99);
        cool.prepare().unwrap();
        let bad: Profile = toml::from_str("[mr_idm.idm]\ncoolness = 1.5\n").unwrap();
        assert!(bad.prepare().unwrap_err().to_string().contains("coolness"));
    }

    #[test]
    fn an_entry_starts_from_its_base_and_overrides_fields() {
        let entry: ProfileEntry =
            toml::from_str("name = \"mine\"\nbase = \"polite\"\n[mrldm]\nbeta = 0.3\n[mr_idm.idm]\nv0_mps = 22.0\n")
                .unwrap();
        let p = entry.resolve().unwrap();
        assert_eq!(p.mrldm.phi1, 1.2);
        assert_eq!(p.mrldm.beta, 0.3);
        assert_eq!(p.mr_idm.idm.v0_mps, 22.0);
        assert_eq!(p.mr_idm.idm.s0_m, 2.0);
    }

    #[test]
    fn an_entry_written_out_resolves_to_the_same_profile() {
        for name in BUILTIN {
            let p = Profile::builtin(name).unwrap();
            let entry = ProfileEntry::of(name, &p, &[]);
            let text = toml::to_string(&entry).unwrap();
            let back: ProfileEntry = toml::from_str(&text).unwrap();
            assert_eq!(back.resolve().unwrap(), p, "{text}");
        }
    }

    #[test]
    fn a_population_resolves_its_members_and_writes_back() {
        let text =
            "name = \"pop\"\nbase = \"polite\"\n[[population]]\nphi6 = 0.3\n[[population]]\nphi6 = 0.9\ntau = 2.0\n";
        let entry: ProfileEntry = toml::from_str(text).unwrap();
        let p = entry.resolve().unwrap();
        let members = entry.resolve_population(&p).unwrap();
        assert_eq!(members.len(), 2);
        assert_eq!((members[0].phi6, members[0].phi1), (0.3, 1.2), "the base's other fields");
        assert_eq!((members[1].phi6, members[1].tau), (0.9, 2.0));
        let back: ProfileEntry =
            toml::from_str(&toml::to_string(&ProfileEntry::of("pop", &p, &members)).unwrap()).unwrap();
        assert_eq!(back.resolve_population(&back.resolve().unwrap()).unwrap(), members);
        let bad: ProfileEntry = toml::from_str("name = \"pop\"\n[[population]]\nphi1 = 0.5\n").unwrap();
        assert!(bad.resolve_population(&bad.resolve().unwrap()).unwrap_err().to_string().contains("phi1"));
    }

    #[test]
    fn members_are_spread_by_id_and_fixed_per_id() {
        let n = 5;
        let mut counts = [0usize; 5];
        for id in 0..5000u64 {
            let m = member_of(7, id, n);
            assert_eq!(m, member_of(7, id, n));
            counts[m] += 1;
        }
        assert!(counts.iter().all(|&c| (800..1200).contains(&c)), "{counts:?}");
        let moved = (0..1000u64).filter(|&id| member_of(7, id, n) != member_of(8, id, n)).count();
        assert!(moved > 600, "another seed, another draw: {moved}");
        assert_eq!(member_of(1, 3, 0), 0);
    }

    #[test]
    fn entry_errors_name_the_profile_and_the_field() {
        for (text, needle) in [
            ("name = \"x\"\n[mrldm]\nphi1 = 0.5", "phi1"),
            ("name = \"x\"\n[mrldm]\nphi99 = 2", "phi99"),
            ("name = \"x\"\nbase = \"rude\"", "rude"),
        ] {
            let entry: ProfileEntry = toml::from_str(text).unwrap();
            let err = entry.resolve().unwrap_err().to_string();
            assert!(err.contains(needle) && err.contains("\"x\""), "{text}: {err}");
        }
        let twice = vec![ProfileEntry { name: "a".into(), ..Default::default() }; 2];
        assert!(resolve_all(&twice).unwrap_err().to_string().contains("twice"));
        assert_eq!(resolve_all(&[]).unwrap().len(), BUILTIN.len());
    }
}
