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
use crate::model::{ModelError, MrLdm, MrLdmParams};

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
    }
}
