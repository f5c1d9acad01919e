//! Packs `mrldm.fmu` from the shared object built beside this program:
//!
//! ```sh
//! cargo run --release -p mrldm-fmu --bin mrldm-fmu-pack -- target/mrldm.fmu
//! cargo run --release -p mrldm-fmu --bin mrldm-fmu-pack -- --table   # the variables, as Markdown
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut args = std::env::args_os().skip(1).peekable();
    if args.peek().is_some_and(|a| a == "--table") {
        print!("{}", mrldm_fmu::variables::markdown_table());
        return ExitCode::SUCCESS;
    }
    let out = PathBuf::from(args.next().unwrap_or_else(|| "mrldm.fmu".into()));
    let library = match args.next() {
        Some(l) => PathBuf::from(l),
        None => {
            // Cargo puts the cdylib next to the binaries of the same build.
            let exe = std::env::current_exe().unwrap_or_default();
            exe.with_file_name("libmrldm_fmu.so")
        }
    };
    match mrldm_fmu::pack::pack(&library, &out) {
        Ok(()) => {
            println!("wrote {} (from {})", out.display(), library.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("mrldm-fmu-pack: {e}");
            ExitCode::FAILURE
        }
    }
}
