//! durian's end-to-end tests: real processes, real shared memory, real logs.
//!
//! One test binary with a module per area, not a binary per file: each test
//! binary is linked (with the release profile's LTO) against the whole
//! workspace, and ten of them cost minutes of every test build. Run one area
//! with `cargo test --release -p durian-tests --test e2e sweep::`.

mod analyze;
mod bus;
mod guide;
mod lammps_interop;
mod launch;
mod python_package;
mod python_reader;
mod random_kills;
mod sim_cli;
mod sweep;
mod viewer_screenshot;
