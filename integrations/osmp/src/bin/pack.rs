//! Packs `mrldm_osmp.fmu` from the shared object built beside this program:
//!
//! ```sh
//! cargo run --release -p mrldm-osmp --bin mrldm-osmp-pack -- target/mrldm_osmp.fmu
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut args = std::env::args_os().skip(1);
    let out = PathBuf::from(args.next().unwrap_or_else(|| "mrldm_osmp.fmu".into()));
    let library = args.next().map(PathBuf::from).unwrap_or_else(|| {
        // Cargo puts the cdylib next to the binaries of the same build.
        std::env::current_exe().unwrap_or_default().with_file_name("libmrldm_osmp.so")
    });
    match mrldm_osmp::pack::pack(&library, &out) {
        Ok(()) => {
            println!("wrote {} (from {})", out.display(), library.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("mrldm-osmp-pack: {e}");
            ExitCode::FAILURE
        }
    }
}
