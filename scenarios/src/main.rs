//! `tandem-scenarios`: runs simulated scenarios (the runner arrives with the simulator issue).

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!(
        "tandem-scenarios {}: the scenario runner (run, validate, list) is not built yet; \
         see the README for what works today",
        env!("CARGO_PKG_VERSION")
    );
    ExitCode::from(2)
}
