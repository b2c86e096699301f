//! `durian sweep`: a mini sweep end to end, resuming after an interruption,
//! and the Slurm job-array script run the way a cluster would run a task.

use durian_tests::{assert_success, durian_bin, scratch};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn sweep_file(dir: &Path, rates: &str) -> PathBuf {
    let path = dir.join("mini.toml");
    std::fs::write(
        &path,
        format!(
            "[sweep]\nname = \"mini\"\noutput_dir = \"{}\"\nrates = {rates}\nsizes = [300]\njobs = 1\n\n[sim]\nstrain = 0.2\n\n[[analyzer]]\nname = \"rheology\"\nfrom = 0.05\n\n[[analyzer]]\nname = \"dissipation\"\nfrom = 0.05\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    path
}

fn done(dir: &Path, run: &str) -> PathBuf {
    dir.join("runs/mini").join(run).join("done")
}

#[test]
fn an_interrupted_sweep_finishes_only_the_rest() {
    let dir = scratch("sweep-resume");
    let file = sweep_file(&dir, "[1e-2, 5e-3, 4e-3]");
    let runs = [
        "mean-n300-g1e-2-s1",
        "mean-n300-g5e-3-s1",
        "mean-n300-g4e-3-s1",
    ];
    let sweep = Command::new(durian_bin())
        .arg("sweep")
        .arg(&file)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !done(&dir, runs[0]).exists() {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "the first run never finished"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    Command::new("kill")
        .args(["-INT", &sweep.id().to_string()])
        .status()
        .unwrap();
    let out = sweep.wait_with_output().unwrap();
    assert!(
        !out.status.success(),
        "an interrupted sweep is not a success"
    );
    let first = std::fs::metadata(done(&dir, runs[0]))
        .unwrap()
        .modified()
        .unwrap();
    let finished_before = runs.iter().filter(|r| done(&dir, r).exists()).count();
    assert!(finished_before < 3, "the sweep was not interrupted");

    let out = Command::new(durian_bin())
        .arg("sweep")
        .arg(&file)
        .output()
        .unwrap();
    assert_success(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("({finished_before} finished before, skipped)")),
        "{stderr}"
    );
    assert!(runs.iter().all(|r| done(&dir, r).exists()));
    // The finished run was left alone, and every run has its results.
    assert_eq!(
        std::fs::metadata(done(&dir, runs[0]))
            .unwrap()
            .modified()
            .unwrap(),
        first
    );
    for r in runs {
        let json = dir.join("runs/mini").join(r).join("rheology.json");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
        assert_eq!(v["complete"], true, "{r}");
    }

    // The report of the finished sweep: every plot and the table.
    let out = Command::new(durian_bin())
        .arg("report")
        .arg(dir.join("runs/mini"))
        .output()
        .unwrap();
    assert_success(&out);
    for stem in [
        "flow_curve",
        "xi",
        "d_e",
        "t_eff",
        "collapse_xi",
        "p_gamma",
        "c_vy",
        "msd",
        "spectra",
    ] {
        for ext in ["png", "svg"] {
            let f = dir.join("runs/mini").join(format!("{stem}.{ext}"));
            assert!(
                f.metadata().is_ok_and(|m| m.len() > 1000),
                "{} missing or empty",
                f.display()
            );
        }
    }
    let md = std::fs::read_to_string(dir.join("runs/mini/report.md")).unwrap();
    assert!(
        md.contains("| 1e-2 | 1 |")
            && md.contains("| 4e-3 | 1 |")
            && md.contains("Herschel-Bulkley"),
        "{md}"
    );
}

#[test]
fn the_slurm_script_runs_one_task_per_run() {
    let dir = scratch("sweep-slurm");
    let file = sweep_file(&dir, "[1e-2, 5e-3]");
    // No sbatch here: the script is written and its path printed.
    let out = Command::new(durian_bin())
        .arg("sweep")
        .arg(&file)
        .arg("--slurm")
        .current_dir(&dir)
        .env("PATH", "/usr/bin:/bin")
        .output()
        .unwrap();
    assert_success(&out);
    let script = dir.join("runs/mini/sweep.slurm");
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(
        text.contains("#SBATCH --array=0-1") && text.contains("--only \"$SLURM_ARRAY_TASK_ID\""),
        "{text}"
    );
    assert_success(
        &Command::new("bash")
            .arg("-n")
            .arg(&script)
            .output()
            .unwrap(),
    );
    // A task as Slurm starts it: the script with its array index.
    let task = Command::new("bash")
        .arg(&script)
        .env("SLURM_ARRAY_TASK_ID", "1")
        .output()
        .unwrap();
    assert_success(&task);
    assert!(done(&dir, "mean-n300-g5e-3-s1").exists());
    assert!(
        !done(&dir, "mean-n300-g1e-2-s1").exists(),
        "task 1 ran only run 1"
    );
}

#[test]
fn a_bad_sweep_file_is_refused_before_anything_runs() {
    let dir = scratch("sweep-bad");
    let file = dir.join("bad.toml");
    // Its output folder is inside the scratch dir, so "nothing created" is checked.
    std::fs::write(
        &file,
        format!(
            "[sweep]\nname = \"x\"\noutput_dir = \"{}\"\nrates = [1e-3]\n\n[sim]\nphi = 1.5\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    let out = Command::new(durian_bin())
        .arg("sweep")
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("bad.toml") && stderr.contains("phi"),
        "{stderr}"
    );
    assert!(!dir.join("runs").exists());
}
