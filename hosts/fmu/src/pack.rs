//! Writes `mrldm.fmu`: `modelDescription.xml` (from [`crate::variables`]),
//! `binaries/x86_64-linux/mrldm.so`, `resources/mrldm.toml` (the built-in
//! driver profiles, the configuration used when the `config` parameter is
//! empty) and `documentation/index.html` (the variables table).

use std::io::Write;
use std::path::Path;

use mrldm_service::ServiceConfig;
use zip::write::SimpleFileOptions;

use crate::instance::DEFAULT_CONFIG;
use crate::variables::{self, MODEL_IDENTIFIER};

/// Why packing failed.
#[derive(Debug)]
pub struct PackError(pub String);

impl std::fmt::Display for PackError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PackError {}

/// The files of the FMU but the binary, (path in the archive, contents).
pub fn files() -> Result<Vec<(String, Vec<u8>)>, PackError> {
    let config = ServiceConfig::default().to_toml().map_err(|e| PackError(format!("the built-in profiles: {e}")))?;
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
    let so = std::fs::read(library).map_err(|e| PackError(format!("{}: {e}", library.display())))?;
    let file = std::fs::File::create(out).map_err(|e| PackError(format!("{}: {e}", out.display())))?;
    let mut zip = zip::ZipWriter::new(file);
    // Stored, not deflated: no compression library to build, and importers
    // unpack stored entries as well.
    let options = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let mut entries = files()?;
    entries.push((format!("binaries/x86_64-linux/{MODEL_IDENTIFIER}.so"), so));
    for (name, bytes) in entries {
        let e = |e: &dyn std::fmt::Display| PackError(format!("{}: {name}: {e}", out.display()));
        zip.start_file(name.as_str(), options).map_err(|x| e(&x))?;
        zip.write_all(&bytes).map_err(|x| e(&x))?;
    }
    zip.finish().map_err(|e| PackError(format!("{}: {e}", out.display())))?;
    Ok(())
}
