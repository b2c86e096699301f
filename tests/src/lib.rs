//! Helpers for durian's end-to-end tests: the `durian` binary, scratch
//! directories, and a Python with the independent readers the tests use.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

pub mod leftovers;

/// A fresh scratch directory under the build's temporary folder, removed
/// when the test that made it passes and kept (for a look) when it fails:
/// the e2e runs' logs add up to gigabytes.
pub struct Scratch(PathBuf);

pub fn scratch(name: &str) -> Scratch {
    let dir = target_tmp()
        .join("e2e")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    Scratch(dir)
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for a look: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

/// The `durian` binary of this build (cargo builds every workspace binary
/// before it runs any test of `cargo test --workspace`).
pub fn durian_bin() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>/durian
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .expect("target dir")
        .join("durian");
    assert!(
        bin.exists(),
        "{} is missing: run the tests with `cargo test --workspace --release`",
        bin.display()
    );
    bin
}

/// `target/tmp` of this build, found from the test executable
/// (`target/<profile>/deps/<test>`).
pub fn target_tmp() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let target = exe.ancestors().nth(3).expect("target dir");
    target.join("tmp")
}

/// A Python interpreter with `tests/python/requirements.txt` and the
/// `durian` package (`python/`) installed.
///
/// `DURIAN_PYTHON` names one explicitly; otherwise a virtual environment is
/// made (once, then reused) under the build's temporary folder, so nothing is
/// assumed about the machine's own Python packages.
pub fn python() -> PathBuf {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON
        .get_or_init(|| {
            if let Some(p) = std::env::var_os("DURIAN_PYTHON") {
                return PathBuf::from(p);
            }
            let requirements = python_dir().join("requirements.txt");
            let package = python_package_dir();
            // A new requirement or a new package definition makes a new venv.
            let wanted = std::fs::read_to_string(&requirements).expect("requirements.txt")
                + &std::fs::read_to_string(package.join("pyproject.toml"))
                    .expect("python/pyproject.toml");
            let venv = target_tmp().join("py-venv");
            let stamp = venv.join("durian-requirements.txt");
            let python = venv.join("bin").join("python");
            if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
                return python;
            }
            let _ = std::fs::remove_dir_all(&venv);
            run(Command::new("python3").args(["-m", "venv"]).arg(&venv));
            let pip_install = |args: &[&str], target: &Path| {
                run(Command::new(&python)
                    .args(PIP_INSTALL)
                    .args(args)
                    .arg(target))
            };
            pip_install(&["-r"], &requirements);
            // Editable: the package's sources are used where they are.
            pip_install(&["--no-deps", "-e"], &package);
            std::fs::write(&stamp, wanted).expect("write venv stamp");
            python
        })
        .clone()
}

/// Panics with the process's stderr unless it exited successfully.
/// `python -m pip install`, quietly.
const PIP_INSTALL: [&str; 5] = [
    "-m",
    "pip",
    "install",
    "--quiet",
    "--disable-pip-version-check",
];

/// A Python with LAMMPS (PyPI's `lammps[mpi]`, whose wheel brings `lmp`
/// and MPICH) and ASE, from `tests/python/lammps-requirements.txt`, in a
/// venv of its own (the wheels are large and only the LAMMPS tests need
/// them). None, with the reason on stderr, where they cannot be installed,
/// unless `DURIAN_REQUIRE_LAMMPS` is set (CI), which makes that a failure.
pub fn lammps_python() -> Option<PathBuf> {
    static PYTHON: OnceLock<Option<PathBuf>> = OnceLock::new();
    PYTHON
        .get_or_init(|| {
            let requirements = python_dir().join("lammps-requirements.txt");
            let wanted = std::fs::read_to_string(&requirements).expect("lammps-requirements.txt");
            let venv = target_tmp().join("lammps-venv");
            let stamp = venv.join("durian-requirements.txt");
            let python = venv.join("bin").join("python");
            if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
                return Some(python);
            }
            let _ = std::fs::remove_dir_all(&venv);
            let installed = Command::new("python3")
                .args(["-m", "venv"])
                .arg(&venv)
                .output()
                .and_then(|o| {
                    if !o.status.success() {
                        return Ok(o);
                    }
                    Command::new(&python)
                        .args(PIP_INSTALL)
                        .arg("-r")
                        .arg(&requirements)
                        .output()
                });
            match installed {
                Ok(o) if o.status.success() => {
                    std::fs::write(&stamp, wanted).expect("write venv stamp");
                    Some(python)
                }
                other => {
                    let why = match other {
                        Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
                        Err(e) => e.to_string(),
                    };
                    assert!(
                        std::env::var_os("DURIAN_REQUIRE_LAMMPS").is_none(),
                        "DURIAN_REQUIRE_LAMMPS is set but LAMMPS could not be installed: {why}"
                    );
                    eprintln!(
                        "skipped: LAMMPS and ASE could not be installed from PyPI here: {why}"
                    );
                    None
                }
            }
        })
        .clone()
}

pub fn assert_success(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The repository's root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the repository")
        .to_owned()
}

/// The `durian` Python package (`python/` of the repository).
pub fn python_package_dir() -> PathBuf {
    repo().join("python")
}

/// The folder of the Python helpers (`tests/python`).
pub fn python_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("python")
}

fn run(cmd: &mut Command) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
