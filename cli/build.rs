//! `DURIAN_VERSION` for `durian`, which hands it to the libraries at start
//! (`durian_schema::set_software_version`). Only this crate follows HEAD, so
//! a commit relinks the binary instead of rebuilding the workspace.

use std::env;

fn main() {
    software_version();
}

/// `DURIAN_VERSION`: the crate version, plus `+<git revision>` of the
/// commit checked out when built from a git checkout with git on the PATH
/// (uncommitted changes are not marked: watching the index would rebuild
/// `durian` at every `git add`); the crate version alone otherwise.
fn software_version() {
    let version = env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let full = match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(rev) if !rev.is_empty() => format!("{version}+{rev}"),
        _ => version,
    };
    println!("cargo:rustc-env=DURIAN_VERSION={full}");
    // A new commit or checkout moves HEAD or the branch it names. Each path
    // is git's own (`--git-path`): in a worktree HEAD is the worktree's but
    // the branch lives in the repository's common folder. A path that does
    // not exist would rebuild everything at every build, so a branch that
    // is only in packed-refs (or has no commit yet) is watched there.
    let path = |p: &str| git(&["rev-parse", "--path-format=absolute", "--git-path", p]);
    if let Some(head) = path("HEAD") {
        println!("cargo:rerun-if-changed={head}");
    }
    if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
        let watched = path(&branch)
            .filter(|p| std::path::Path::new(p).exists())
            .or_else(|| path("packed-refs").filter(|p| std::path::Path::new(p).exists()));
        if let Some(p) = watched {
            println!("cargo:rerun-if-changed={p}");
        }
    }
}
