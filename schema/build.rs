//! Compiles the .proto files with protox (pure Rust, so no `protoc` is needed
//! on a fresh machine), generates the prost types from the resulting
//! descriptor set, and keeps the set's bytes for the MCAP schemas.

use prost::Message;
use std::{env, fs, path::PathBuf};

const PROTOS: &[&str] = &[
    "durian/v1/run.proto",
    "durian/v1/observables.proto",
    "durian/v1/frame.proto",
    "durian/v1/results.proto",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    let fds = protox::compile(PROTOS, ["proto"])?;
    let out = PathBuf::from(env::var("OUT_DIR")?);
    fs::write(out.join("durian_v1.fds.bin"), fds.encode_to_vec())?;
    prost_build::Config::new()
        .out_dir(&out)
        // `prost::Name` gives every message its full name (durian.v1.Frame),
        // which is also its MCAP schema name.
        .enable_type_names()
        .compile_fds(fds)?;
    Ok(())
}
