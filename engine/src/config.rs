//! `mrldm serve` configuration: TOML, every field optional, validated once.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use mrldm_wire::WaitMode;

use mrldm_model::profile::{self, ProfileEntry, ProfileSpec, ProfileSpecError};

/// Most agents a service may be configured for.
pub const MAX_CAPACITY: usize = 65_536;

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not valid TOML, an unknown field, or a value of the wrong type.
    #[error(transparent)]
    Parse(Box<toml::de::Error>),
    /// A value outside its domain.
    #[error("{field}: {message}")]
    Invalid {
        /// The field, as in the file.
        field: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// The prefix is not one iceoryx2 can use.
    #[error("prefix: {0}")]
    Prefix(#[source] mrldm_wire::InvalidPrefix),
    /// The configuration could not be written as TOML.
    #[error("writing the configuration as TOML: {0}")]
    Write(#[source] toml::ser::Error),
    /// A `[[profile]]` table.
    #[error(transparent)]
    Profile(#[from] ProfileSpecError),
}

impl From<toml::de::Error> for ConfigError {
    fn from(e: toml::de::Error) -> Self {
        ConfigError::Parse(Box::new(e))
    }
}

/// The file as written: every field optional.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawConfig {
    prefix: String,
    capacity: usize,
    wait_mode: WaitMode,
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
            wait_mode: WaitMode::Spin,
            hybrid_spin_us: 200,
            seed: 0,
            log_interval_s: 10.0,
            profiles: Vec::new(),
        }
    }
}

/// A validated service configuration.
#[derive(Debug, Clone, PartialEq)]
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
    /// Driver profiles by index (an agent's `profile` field).
    pub profiles: Vec<ProfileSpec>,
}

/// Values that replace the configuration file's (the command line's
/// `--prefix`, `--wait-mode`, `--capacity`, `--seed`); validated like the
/// file's.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// The prefix.
    pub prefix: Option<String>,
    /// The wait mode.
    pub wait_mode: Option<WaitMode>,
    /// The capacity.
    pub capacity: Option<usize>,
    /// The seed.
    pub seed: Option<u64>,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self::from_raw(RawConfig::default(), ProfileSpec::builtins())
    }
}

fn invalid(field: &str, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid { field: field.into(), message: message.into() }
}

fn check_prefix(prefix: &str) -> Result<(), ConfigError> {
    mrldm_wire::check_prefix(prefix).map_err(ConfigError::Prefix)
}

fn check_capacity(capacity: usize) -> Result<(), ConfigError> {
    if capacity == 0 || capacity > MAX_CAPACITY {
        return Err(invalid("capacity", format!("{capacity} is not in 1..={MAX_CAPACITY}")));
    }
    Ok(())
}

impl ServiceConfig {
    /// Parses and validates a configuration file's text.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let raw: RawConfig = toml::from_str(text)?;
        check_prefix(&raw.prefix)?;
        check_capacity(raw.capacity)?;
        if raw.hybrid_spin_us > 1_000_000 {
            return Err(invalid("hybrid_spin_us", "must be at most 1000000"));
        }
        if !(raw.log_interval_s > 0.0 && raw.log_interval_s <= 86_400.0) {
            return Err(invalid("log_interval_s", "must be in (0, 86400] s"));
        }
        let resolved = profile::resolve_all(&raw.profiles)?;
        Ok(Self::from_raw(raw, resolved))
    }

    /// The configuration of validated `raw` fields and resolved profiles.
    fn from_raw(raw: RawConfig, profiles: Vec<ProfileSpec>) -> Self {
        Self {
            prefix: raw.prefix,
            capacity: raw.capacity,
            wait_mode: raw.wait_mode,
            hybrid_spin: Duration::from_micros(raw.hybrid_spin_us),
            seed: raw.seed,
            log_interval: Duration::from_secs_f64(raw.log_interval_s),
            profiles,
        }
    }

    /// Replaces the fields `overrides` sets, validating them as the file's.
    pub fn apply(&mut self, overrides: &Overrides) -> Result<(), ConfigError> {
        if let Some(prefix) = &overrides.prefix {
            check_prefix(prefix)?;
            self.prefix = prefix.clone();
        }
        if let Some(capacity) = overrides.capacity {
            check_capacity(capacity)?;
            self.capacity = capacity;
        }
        if let Some(w) = overrides.wait_mode {
            self.wait_mode = w;
        }
        if let Some(s) = overrides.seed {
            if i64::try_from(s).is_err() {
                // A configuration file (and so a recording) cannot hold it.
                return Err(invalid("seed", format!("{s} is above {} (TOML integers are signed)", i64::MAX)));
            }
            self.seed = s;
        }
        Ok(())
    }

    /// The effective configuration as a file: [`ServiceConfig::from_toml`]
    /// of it gives this configuration back (every profile written out in
    /// full). A recording carries it, so a replay runs what was served.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        let raw = RawConfig {
            prefix: self.prefix.clone(),
            capacity: self.capacity,
            wait_mode: self.wait_mode,
            hybrid_spin_us: self.hybrid_spin.as_micros().try_into().unwrap_or(u64::MAX),
            seed: self.seed,
            log_interval_s: self.log_interval.as_secs_f64(),
            profiles: self.profiles.iter().map(|s| ProfileEntry::of(&s.name, &s.profile, &s.members)).collect(),
        };
        toml::to_string(&raw).map_err(ConfigError::Write)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrldm_model::profile::BUILTIN;

    #[test]
    fn defaults_have_the_builtin_profiles() {
        let c = ServiceConfig::default();
        assert_eq!(c.prefix, "mrldm");
        assert_eq!(c.wait_mode, WaitMode::Spin);
        let names: Vec<_> = c.profiles.iter().map(|s| s.name.as_str()).collect();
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
        let p = &c.profiles[0].profile;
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
        // The prefix's own error stays underneath, typed.
        let e = ServiceConfig::from_toml("prefix = \"a/b\"").unwrap_err();
        assert!(matches!(e, ConfigError::Prefix(mrldm_wire::InvalidPrefix(_))), "{e:?}");
    }

    #[test]
    fn the_effective_configuration_reads_back_as_itself() {
        let mut c = ServiceConfig::from_toml(
            "capacity = 64\nseed = 9\nhybrid_spin_us = 50\n[[profile]]\nname = \"mine\"\nbase = \"polite\"\n[profile.mrldm]\nbeta = 0.3\n",
        )
        .unwrap();
        let seed = i64::MAX as u64;
        c.apply(&Overrides { prefix: Some("other".into()), seed: Some(seed), ..Default::default() }).unwrap();
        let text = c.to_toml().unwrap();
        let back = ServiceConfig::from_toml(&text).unwrap();
        assert_eq!(back, c, "{text}");
        assert_eq!(back.seed, seed);
        let d = ServiceConfig::default();
        assert_eq!(ServiceConfig::from_toml(&d.to_toml().unwrap()).unwrap(), d);
    }

    #[test]
    fn a_population_profile_loads_and_reads_back() {
        let c = ServiceConfig::from_toml(
            "[[profile]]\nname = \"one\"\n[[profile]]\nname = \"pop\"\n[[profile.population]]\nphi6 = 0.3\n[[profile.population]]\nphi6 = 0.9\n",
        )
        .unwrap();
        assert_eq!(c.profiles.len(), 2);
        assert_eq!((c.profiles[0].members.len(), c.profiles[1].members.len()), (0, 2));
        assert_eq!(c.profiles[1].members[1].phi6, 0.9);
        assert_eq!(ServiceConfig::from_toml(&c.to_toml().unwrap()).unwrap(), c);
    }

    #[test]
    fn overrides_are_validated_like_the_file() {
        let mut c = ServiceConfig::default();
        let bad = [
            Overrides { capacity: Some(0), ..Default::default() },
            Overrides { capacity: Some(MAX_CAPACITY + 1), ..Default::default() },
            Overrides { prefix: Some("a/b".into()), ..Default::default() },
            Overrides { seed: Some(u64::MAX), ..Default::default() },
        ];
        for o in bad {
            assert!(c.apply(&o).is_err(), "{o:?}");
        }
        assert_eq!(c, ServiceConfig::default(), "a refused override changes nothing");
        c.apply(&Overrides { wait_mode: Some(WaitMode::Event), capacity: Some(8), ..Default::default() }).unwrap();
        assert_eq!((c.wait_mode, c.capacity), (WaitMode::Event, 8));
    }
}

#[cfg(test)]
mod example_file {
    use super::*;

    #[test]
    fn the_shipped_example_is_the_default() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/serve.toml")).unwrap();
        let c = ServiceConfig::from_toml(&text).unwrap();
        let d = ServiceConfig::default();
        assert_eq!((c.prefix, c.capacity, c.wait_mode, c.seed), (d.prefix, d.capacity, d.wait_mode, d.seed));
        assert_eq!(c.profiles, d.profiles);
    }
}

/// The largest configuration file read, bytes: profiles and populations
/// of a few thousand lines fit many times over.
pub const MAX_CONFIG_BYTES: u64 = 16 << 20;

/// A configuration file's text, if it is a regular file of at most
/// [`MAX_CONFIG_BYTES`]: a FIFO, a device or a directory is refused before
/// it is opened, so that reading cannot block on it (the FMUs read it
/// inside an importer's initialisation).
pub fn read_text(path: &std::path::Path) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(Error::new(ErrorKind::InvalidInput, "not a regular file (a FIFO, device or directory)"));
    }
    if meta.len() > MAX_CONFIG_BYTES {
        return Err(Error::new(ErrorKind::InvalidInput, format!("{} bytes, more than {MAX_CONFIG_BYTES}", meta.len())));
    }
    let mut text = String::new();
    std::fs::File::open(path)?.take(MAX_CONFIG_BYTES).read_to_string(&mut text)?;
    Ok(text)
}
