//! `mrldm serve` configuration: TOML, every field optional, validated once.

use std::time::Duration;

use serde::Deserialize;

use mrldm_ipc::WaitMode;

use mrldm_model::profile::{Profile, ProfileError, BUILTIN};

/// Most agents a service may be configured for.
pub const MAX_CAPACITY: usize = 65_536;

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not valid TOML, an unknown field, or a value of the wrong type.
    #[error("{0}")]
    Parse(String),
    /// A value outside its domain.
    #[error("{field}: {message}")]
    Invalid {
        /// The field, as in the file.
        field: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// A profile's parameters.
    #[error("profile {name:?}: {source}")]
    Profile {
        /// The profile's name.
        name: String,
        /// Its error.
        source: ProfileError,
    },
}

/// One `[[profile]]` table as written in the file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileEntry {
    name: String,
    /// A built-in profile to start from (default: `default`).
    #[serde(default)]
    base: Option<String>,
    #[serde(default)]
    mrldm: Option<toml::Table>,
    #[serde(default)]
    mr_idm: Option<toml::Table>,
    #[serde(default)]
    execution: Option<toml::Table>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawConfig {
    prefix: String,
    capacity: usize,
    wait_mode: String,
    hybrid_spin_us: u64,
    seed: u64,
    log_interval_s: f64,
    #[serde(rename = "profile")]
    profiles: Vec<ProfileEntry>,
}

impl Default for RawConfig {
    fn default() -> Self {
        Self {
            prefix: "mrldm".into(),
            capacity: 1024,
            wait_mode: "spin".into(),
            hybrid_spin_us: 200,
            seed: 0,
            log_interval_s: 10.0,
            profiles: Vec::new(),
        }
    }
}

/// A validated service configuration.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// The iceoryx2 prefix hosts connect to.
    pub prefix: String,
    /// Most agents per snapshot; larger snapshots are served in part.
    pub capacity: usize,
    /// How the service waits for snapshots.
    pub wait_mode: WaitMode,
    /// In hybrid mode, how long it polls after a snapshot before sleeping.
    pub hybrid_spin: Duration,
    /// Seed of every agent's random decisions.
    pub seed: u64,
    /// How often the service logs its statistics.
    pub log_interval: Duration,
    /// Driver profiles by index (an agent's `profile` field), with names.
    pub profiles: Vec<(String, Profile)>,
    /// Benchmark baseline: answer with zeroed commands, run no model
    /// (`mrldm serve --echo`; not a configuration-file field).
    pub echo: bool,
    /// Record every answered step to this file (`mrldm serve --record`).
    pub record: Option<std::path::PathBuf>,
    /// What the recorder does when its writer falls behind.
    pub record_mode: crate::service::record::RecordMode,
    /// The configuration's text, as recorded in a recording's header.
    pub text: String,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self::from_toml("").expect("the built-in configuration is valid")
    }
}

fn invalid(field: &str, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid { field: field.into(), message: message.into() }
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

impl ServiceConfig {
    /// Parses and validates a configuration file's text.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let raw: RawConfig = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        mrldm_ipc::channels::config_for_prefix(&raw.prefix).map_err(|e| invalid("prefix", e.to_string()))?;
        if raw.capacity == 0 || raw.capacity > MAX_CAPACITY {
            return Err(invalid("capacity", format!("{} is not in 1..={MAX_CAPACITY}", raw.capacity)));
        }
        let wait_mode: WaitMode =
            raw.wait_mode.parse().map_err(|e: mrldm_ipc::IpcError| invalid("wait_mode", e.to_string()))?;
        if raw.hybrid_spin_us > 1_000_000 {
            return Err(invalid("hybrid_spin_us", "must be at most 1000000"));
        }
        if !(raw.log_interval_s > 0.0 && raw.log_interval_s <= 86_400.0) {
            return Err(invalid("log_interval_s", "must be in (0, 86400] s"));
        }
        let mut profiles = Vec::new();
        if raw.profiles.is_empty() {
            for name in BUILTIN {
                profiles.push((name.to_string(), Profile::builtin(name).expect("built in")));
            }
        }
        for entry in raw.profiles {
            if profiles.iter().any(|(n, _)| *n == entry.name) {
                return Err(invalid("profile.name", format!("{:?} is defined twice", entry.name)));
            }
            let base_name = entry.base.as_deref().unwrap_or("default");
            let base = Profile::builtin(base_name).ok_or_else(|| {
                invalid("profile.base", format!("{base_name:?} is not built in (use one of {})", BUILTIN.join(", ")))
            })?;
            let mut table = toml::Table::try_from(base).map_err(|e| ConfigError::Parse(e.to_string()))?;
            for (key, over) in [("mrldm", entry.mrldm), ("mr_idm", entry.mr_idm), ("execution", entry.execution)] {
                if let Some(over) = over {
                    let mut wrapped = toml::Table::new();
                    wrapped.insert(key.to_string(), toml::Value::Table(over));
                    merge(&mut table, wrapped);
                }
            }
            let profile: Profile = toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| invalid(&format!("profile {:?}", entry.name), e.to_string()))?;
            profile.prepare().map_err(|source| ConfigError::Profile { name: entry.name.clone(), source })?;
            profiles.push((entry.name, profile));
        }
        Ok(Self {
            prefix: raw.prefix,
            capacity: raw.capacity,
            wait_mode,
            hybrid_spin: Duration::from_micros(raw.hybrid_spin_us),
            seed: raw.seed,
            log_interval: Duration::from_secs_f64(raw.log_interval_s),
            profiles,
            echo: false,
            record: None,
            record_mode: Default::default(),
            text: text.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_have_the_builtin_profiles() {
        let c = ServiceConfig::default();
        assert_eq!(c.prefix, "mrldm");
        assert_eq!(c.wait_mode, WaitMode::Spin);
        let names: Vec<_> = c.profiles.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, BUILTIN);
    }

    #[test]
    fn profiles_start_from_a_base_and_override_fields() {
        let c = ServiceConfig::from_toml(
            "capacity = 64\nwait_mode = \"event\"\n[[profile]]\nname = \"mine\"\nbase = \"polite\"\n[profile.mrldm]\nbeta = 0.3\n[profile.mr_idm.idm]\nv0_mps = 22.0\n",
        )
        .unwrap();
        assert_eq!(c.capacity, 64);
        assert_eq!(c.wait_mode, WaitMode::Event);
        let p = &c.profiles[0].1;
        assert_eq!(p.mrldm.phi1, 1.2);
        assert_eq!(p.mrldm.beta, 0.3);
        assert_eq!(p.mr_idm.idm.v0_mps, 22.0);
        assert_eq!(p.mr_idm.idm.s0_m, 2.0);
    }

    #[test]
    fn errors_name_the_field() {
        for (text, needle) in [
            ("capacity = 0", "capacity"),
            ("wait_mode = \"nap\"", "wait_mode"),
            ("prefix = \"a/b\"", "prefix"),
            ("bogus = 1", "bogus"),
            ("[[profile]]\nname = \"x\"\n[profile.mrldm]\nphi1 = 0.5", "phi1"),
            ("[[profile]]\nname = \"x\"\n[profile.mrldm]\nphi99 = 2", "phi99"),
            ("[[profile]]\nname = \"x\"\nbase = \"rude\"", "rude"),
            ("[[profile]]\nname = \"x\"\n[[profile]]\nname = \"x\"", "twice"),
        ] {
            let err = ServiceConfig::from_toml(text).unwrap_err().to_string();
            assert!(err.contains(needle), "{text}: {err}");
        }
    }
}

#[cfg(test)]
mod example_file {
    use super::*;

    #[test]
    fn the_shipped_example_is_the_default() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/serve.toml")).unwrap();
        let c = ServiceConfig::from_toml(&text).unwrap();
        let d = ServiceConfig::default();
        assert_eq!((c.prefix, c.capacity, c.wait_mode, c.seed), (d.prefix, d.capacity, d.wait_mode, d.seed));
        assert_eq!(c.profiles, d.profiles);
    }
}
