//! Programs found on PATH, the one lookup of the workspace: the CLI asks
//! for `sbatch`, the viewer for `rerun`, and both must agree on what "on
//! PATH" means.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

/// Whether `program` is on PATH: some directory of PATH holds a file of
/// that name (permissions aside: a program we may not run is still found,
/// so that running it says why).
pub fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|path| find_in(&path, program).is_some())
}

/// The first directory of `path` that holds a file named `program`.
fn find_in(path: &OsStr, program: &str) -> Option<PathBuf> {
    std::env::split_paths(path)
        .map(|dir| dir.join(program))
        .find(|candidate| Path::is_file(candidate))
}

#[cfg(test)]
mod tests {
    use super::find_in;

    #[test]
    fn the_first_directory_holding_the_file_wins() {
        let root = std::env::temp_dir().join(format!("durian-path-{}", std::process::id()));
        let (a, b, c) = (root.join("a"), root.join("b"), root.join("c"));
        for d in [&a, &b, &c] {
            std::fs::create_dir_all(d).unwrap();
        }
        std::fs::write(b.join("tool"), "").unwrap();
        std::fs::write(c.join("tool"), "").unwrap();
        // A directory of that name is not the program.
        std::fs::create_dir_all(a.join("tool")).unwrap();
        let path = std::env::join_paths([&a, &b, &c]).unwrap();
        assert_eq!(find_in(&path, "tool"), Some(b.join("tool")));
        assert_eq!(find_in(&path, "other"), None);
        std::fs::remove_dir_all(&root).unwrap();
    }
}
