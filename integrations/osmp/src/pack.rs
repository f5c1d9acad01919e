//! Writes `mrldm_osmp.fmu`: `modelDescription.xml`,
//! `binaries/linux64/mrldm_osmp.so` (FMI 2.0's platform folder) and
//! `resources/mrldm.toml` (the built-in driver profiles, used when the
//! `config` parameter is empty).

use std::io::Write;
use std::path::{Path, PathBuf};

use mrldm_engine::ServiceConfig;
use zip::write::SimpleFileOptions;

use crate::instance::DEFAULT_CONFIG;
use crate::variables::{self, MODEL_IDENTIFIER};

/// Why packing failed.
#[derive(Debug, thiserror::Error)]
pub enum PackError {
    /// The built-in profiles could not be written as TOML.
    #[error("the built-in profiles: {0}")]
    Profiles(#[source] mrldm_engine::ConfigError),
    /// The shared object could not be read.
    #[error("{}: {source}", path.display())]
    Library {
        /// The shared object.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The FMU could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// The FMU.
        path: PathBuf,
        /// Why.
        #[source]
        source: zip::result::ZipError,
    },
}

/// Writes the FMU to `out` with the shared object `library`.
pub fn pack(library: &Path, out: &Path) -> Result<(), PackError> {
    let so = std::fs::read(library).map_err(|source| PackError::Library { path: library.into(), source })?;
    let config = ServiceConfig::default().to_toml().map_err(PackError::Profiles)?;
    let entries = [
        ("modelDescription.xml".to_string(), variables::model_description().into_bytes()),
        (format!("resources/{DEFAULT_CONFIG}"), config.into_bytes()),
        (format!("binaries/linux64/{MODEL_IDENTIFIER}.so"), so),
    ];
    let failed = |source| PackError::Write { path: out.into(), source };
    let file = std::fs::File::create(out).map_err(|e| failed(zip::result::ZipError::Io(e)))?;
    let mut zip = zip::ZipWriter::new(file);
    let options = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in entries {
        zip.start_file(name.as_str(), options).map_err(failed)?;
        zip.write_all(&bytes).map_err(|e| failed(zip::result::ZipError::Io(e)))?;
    }
    zip.finish().map_err(failed)?;
    Ok(())
}
