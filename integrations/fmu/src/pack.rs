//! Writes `mrldm.fmu`: `modelDescription.xml` (from [`crate::variables`]),
//! `binaries/x86_64-linux/mrldm.so`, `resources/mrldm.toml` (the built-in
//! driver profiles, the configuration used when the `config` parameter is
//! empty) and `documentation/index.html` (the variables table).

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
    /// The FMU could not be created.
    #[error("{}: {source}", path.display())]
    Create {
        /// The FMU.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// An entry of the archive, or its directory at the end, could not be
    /// written.
    #[error("{}: {entry}: {source}", path.display())]
    Archive {
        /// The FMU being written.
        path: PathBuf,
        /// The entry being written (`the zip directory` at the end).
        entry: String,
        /// Why.
        #[source]
        source: zip::result::ZipError,
    },
}

/// The files of the FMU but the binary, (path in the archive, contents).
pub fn files() -> Result<Vec<(String, Vec<u8>)>, PackError> {
    let config = ServiceConfig::default().to_toml().map_err(PackError::Profiles)?;
    let config = format!(
        "# The driver profiles the FMU decides with when its `config` parameter is\n# empty: mrldm's built-in profiles (a service configuration file).\n{config}"
    );
    let table = variables::markdown_table();
    let html = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>mrldm FMU</title></head><body>\n<h1>mrldm FMU {}</h1>\n<p>MR-LDM lag-vehicle decisions and MR-IDM accelerations for the cars around a merging vehicle, as an FMI 3.0 co-simulation FMU. Mode <code>embedded</code> runs the model inside the FMU; mode <code>service</code> makes each step one round trip to a running <code>mrldm serve</code> (deadline-bounded; IDM fallbacks on timeout). The project's docs/FMU.md has the details.</p>\n<h2>Variables</h2>\n<pre>\n{}</pre>\n</body></html>\n",
        env!("CARGO_PKG_VERSION"),
        table.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
    );
    Ok(vec![
        ("modelDescription.xml".into(), variables::model_description(variables::DEFAULT_CAPACITY).into_bytes()),
        (format!("resources/{DEFAULT_CONFIG}"), config.into_bytes()),
        ("documentation/index.html".into(), html.into_bytes()),
    ])
}

/// Writes the FMU to `out` with the shared object `library`.
pub fn pack(library: &Path, out: &Path) -> Result<(), PackError> {
    let so = std::fs::read(library).map_err(|source| PackError::Library { path: library.into(), source })?;
    let archive = |entry: &str| {
        let entry = entry.to_string();
        move |source| PackError::Archive { path: out.into(), entry, source }
    };
    let file = std::fs::File::create(out).map_err(|source| PackError::Create { path: out.into(), source })?;
    let mut zip = zip::ZipWriter::new(file);
    // Stored, not deflated: no compression library to build, and importers
    // unpack stored entries as well.
    let options = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let mut entries = files()?;
    entries.push((format!("binaries/x86_64-linux/{MODEL_IDENTIFIER}.so"), so));
    for (name, bytes) in entries {
        zip.start_file(name.as_str(), options).map_err(archive(&name))?;
        zip.write_all(&bytes).map_err(|e| archive(&name)(zip::result::ZipError::Io(e)))?;
    }
    zip.finish().map_err(archive("the zip directory"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_library_or_folder_is_named_with_its_cause() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("libnothing.so");
        let e = pack(&missing, &dir.path().join("m.fmu")).unwrap_err();
        assert!(
            matches!(&e, PackError::Library { path, source } if *path == missing && source.kind() == std::io::ErrorKind::NotFound),
            "{e}"
        );
        let so = dir.path().join("lib.so");
        std::fs::write(&so, b"\x7fELF").unwrap();
        let e = pack(&so, &dir.path().join("no/such/folder/m.fmu")).unwrap_err();
        assert!(matches!(e, PackError::Create { .. }), "{e}");
        assert!(pack(&so, &dir.path().join("m.fmu")).is_ok());
    }
}
