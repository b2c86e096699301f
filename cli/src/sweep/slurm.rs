//! `durian sweep --slurm`: a job-array script with one task per unfinished
//! run (each task `durian sweep FILE --only K`), submitted with sbatch where
//! there is one; resubmitting after a partial job runs only the rest.

use super::plan::Sweep;
use anyhow::{Context, bail};
use durian_schema::executables::on_path;
use std::path::Path;
use std::process::Command;

/// Slurm's array syntax for run indices: 0-3,5,7-8.
fn array_ranges(indices: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let start = indices[k];
        while k + 1 < indices.len() && indices[k + 1] == indices[k] + 1 {
            k += 1;
        }
        parts.push(if indices[k] == start {
            start.to_string()
        } else {
            format!("{start}-{}", indices[k])
        });
        k += 1;
    }
    parts.join(",")
}

/// Writes `<sweep dir>/sweep.slurm` (a job array, one task per unfinished
/// run, so that resubmitting resumes) and submits it if asked to and
/// `sbatch` is on PATH.
pub fn write_and_submit(sweep: &Sweep, submit: bool) -> anyhow::Result<()> {
    std::fs::create_dir_all(&sweep.dir).with_context(|| sweep.dir.display().to_string())?;
    let pending: Vec<usize> = (0..sweep.runs.len())
        .filter(|&k| !sweep.finished(&sweep.runs[k]))
        .collect();
    if pending.is_empty() {
        println!(
            "every run of {} is finished: nothing to submit; `durian report {}`",
            sweep.table.name,
            sweep.dir.display()
        );
        return Ok(());
    }
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let exe = abs(&crate::consumers::durian_exe());
    let file = abs(&sweep.file);
    let dir = abs(&sweep.dir);
    let cwd = std::env::current_dir()?;
    let partition = sweep
        .table
        .slurm_partition
        .as_ref()
        .map(|p| format!("#SBATCH --partition={p}\n"))
        .unwrap_or_default();
    let script = format!(
        "#!/bin/bash\n\
         # durian sweep {name}: one array task per unfinished run (`durian sweep --list` numbers them).\n\
         #SBATCH --job-name=durian-{name}\n\
         #SBATCH --array={array}\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --mem={mem}\n\
         #SBATCH --time={time}\n\
         {partition}\
         #SBATCH --output={dir}/slurm-%A_%a.out\n\
         set -euo pipefail\n\
         cd {cwd}\n\
         exec {exe} sweep {file} --only \"$SLURM_ARRAY_TASK_ID\"\n",
        name = sweep.table.name,
        array = array_ranges(&pending),
        time = sweep.table.slurm_time,
        cpus = sweep.table.slurm_cpus,
        mem = sweep.table.slurm_mem,
        dir = dir.display(),
        cwd = cwd.display(),
        exe = exe.display(),
        file = file.display(),
    );
    let path = sweep.dir.join("sweep.slurm");
    std::fs::write(&path, script).with_context(|| path.display().to_string())?;
    if submit && on_path("sbatch") {
        let out = Command::new("sbatch")
            .arg(&path)
            .output()
            .context("running sbatch")?;
        if !out.status.success() {
            bail!(
                "sbatch {}: {}",
                path.display(),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        print!("{}", String::from_utf8_lossy(&out.stdout));
        println!(
            "{} tasks; `squeue --me` follows them, `durian sweep {} --list` shows which runs are done; then `durian report {}`",
            pending.len(),
            sweep.file.display(),
            sweep.dir.display()
        );
    } else {
        let why = if submit {
            "no sbatch here"
        } else {
            "not submitted"
        };
        println!(
            "wrote {} ({} tasks); {why}: submit it with `sbatch {}` on the cluster, then `durian report {}`",
            path.display(),
            pending.len(),
            path.display(),
            sweep.dir.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::array_ranges;

    #[test]
    fn unfinished_runs_become_slurm_array_ranges() {
        assert_eq!(array_ranges(&[0, 1, 2, 3]), "0-3");
        assert_eq!(array_ranges(&[1, 2, 5, 7, 8, 9]), "1-2,5,7-9");
        assert_eq!(array_ranges(&[4]), "4");
    }
}
