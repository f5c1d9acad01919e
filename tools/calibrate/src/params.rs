//! Reading the MR-LDM parameters a calibration or an evaluation starts
//! from: a TOML table of [`MrLdmParams`] fields (as `mrldm calibrate`
//! writes), or a service configuration whose first `[[profile]]` is used.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use mrldm_model::lag::{MergerSpacing, ModelError, MrLdm, MrLdmParams};
use mrldm_model::profile::{Profile, ProfileEntry, ProfileSpecError};

/// Why a parameter file was refused; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// The file could not be read.
    #[error("reading {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or a field unknown or of the wrong type.
    #[error("{}: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The decoder's error.
        #[source]
        source: Box<toml::de::Error>,
    },
    /// A `[[profile]]` table.
    #[error("{}: {source}", path.display())]
    Profile {
        /// The file.
        path: PathBuf,
        /// Which profile and why.
        #[source]
        source: ProfileSpecError,
    },
    /// A parameter outside its domain.
    #[error("{}: {source}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Which parameter and why.
        #[source]
        source: ModelError,
    },
    /// A service configuration with `profile = []`.
    #[error("{}: the configuration has no [[profile]]", path.display())]
    NoProfile {
        /// The file.
        path: PathBuf,
    },
}

/// Only the profiles of a service configuration (its other fields are the
/// service's business).
#[derive(Deserialize)]
struct Profiles {
    #[serde(rename = "profile")]
    profiles: Vec<ProfileEntry>,
}

/// The whole driver profile in `text`: a configuration's first
/// `[[profile]]`, resolved (its base, MR-IDM and execution too), or a bare
/// parameter table on the default profile.
pub fn parse_profile(text: &str) -> Result<Profile, ParamsFault> {
    let table: toml::Table = toml::from_str(text)?;
    let profile = if table.contains_key("profile") {
        let file: Profiles = toml::from_str(text)?;
        file.profiles.first().ok_or(ParamsFault::NoProfile)?.resolve()?
    } else {
        Profile { mrldm: toml::from_str::<MrLdmParams>(text)?, ..Profile::default() }
    };
    MrLdm::new(profile.mrldm)?;
    Ok(profile)
}

/// The parameters in `text` and the merger spacing of their car-following
/// (the IDM defaults for a bare parameter table).
pub fn parse(text: &str) -> Result<(MrLdmParams, MergerSpacing), ParamsFault> {
    let p = parse_profile(text)?;
    let idm = p.mr_idm.idm;
    Ok((p.mrldm, MergerSpacing { s0_m: idm.s0_m, time_headway_s: idm.time_headway_s }))
}

/// What [`parse`] refused, before the file is named.
#[derive(Debug, thiserror::Error)]
pub enum ParamsFault {
    /// Not TOML, or a field unknown or of the wrong type.
    #[error(transparent)]
    Parse(Box<toml::de::Error>),
    /// A `[[profile]]` table.
    #[error(transparent)]
    Profile(#[from] ProfileSpecError),
    /// A parameter outside its domain.
    #[error(transparent)]
    Invalid(#[from] ModelError),
    /// `profile = []`.
    #[error("the configuration has no [[profile]]")]
    NoProfile,
}

impl From<toml::de::Error> for ParamsFault {
    fn from(e: toml::de::Error) -> Self {
        ParamsFault::Parse(Box::new(e))
    }
}

/// Reads MR-LDM parameters from `path` (either form).
pub fn read(path: &Path) -> Result<(MrLdmParams, MergerSpacing), ParamsError> {
    read_with(path, parse)
}

/// Reads a whole driver profile from `path` (either form; [`parse_profile`]).
pub fn read_profile(path: &Path) -> Result<Profile, ParamsError> {
    read_with(path, parse_profile)
}

/// Reads `path` and parses it with `parse`, the file named in every error.
fn read_with<T>(path: &Path, parse: fn(&str) -> Result<T, ParamsFault>) -> Result<T, ParamsError> {
    let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Read { path: path.into(), source })?;
    parse(&text).map_err(|fault| {
        let path = path.to_path_buf();
        match fault {
            ParamsFault::Parse(source) => ParamsError::Parse { path, source },
            ParamsFault::Profile(source) => ParamsError::Profile { path, source },
            ParamsFault::Invalid(source) => ParamsError::Invalid { path, source },
            ParamsFault::NoProfile => ParamsError::NoProfile { path },
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_forms_give_the_parameters() {
        let (p, spacing) = parse("phi1 = 1.3\n").unwrap();
        assert_eq!(p.phi1, 1.3);
        assert_eq!(spacing.s0_m, mrldm_model::dynamics::IdmParams::default().s0_m);
        let text = "capacity = 8\n[[profile]]\nname = \"a\"\nbase = \"polite\"\n[profile.mr_idm.idm]\ns0_m = 3.0\n";
        let (p, spacing) = parse(text).unwrap();
        assert_eq!(p.phi1, 1.2);
        assert_eq!(spacing.s0_m, 3.0);
    }

    #[test]
    fn a_configuration_gives_its_whole_profile() {
        let text = "[[profile]]\nname = \"a\"\nbase = \"aggressive\"\n[profile.execution]\nclosing = \"target\"\n";
        let p = parse_profile(text).unwrap();
        assert_eq!(p.mrldm, Profile::builtin("aggressive").unwrap().mrldm);
        assert_eq!(p.execution.closing, mrldm_model::dynamics::Closing::Target);
        let bare = parse_profile("phi6 = 0.3\n").unwrap();
        assert_eq!((bare.mrldm.phi6, bare.execution), (0.3, Profile::default().execution));
    }

    #[test]
    fn bad_files_say_why() {
        assert!(matches!(parse("phi1 = 0.5\n"), Err(ParamsFault::Invalid(_))));
        assert!(matches!(parse("phi99 = 1\n"), Err(ParamsFault::Parse(_))));
        assert!(matches!(parse("profile = []\n"), Err(ParamsFault::NoProfile)));
        let e = read(Path::new("/nonexistent/p.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/p.toml"), "{e}");
    }
}
