//! The stress of a LAMMPS run from a table: a `fix ave/time` file
//! (`# TimeStep c_p[1] c_p[2] c_p[4]` then one row per sample) or the
//! thermo output of a log (`Step ... Pxx Pyy Pxy ...` blocks up to
//! `Loop time`).
//!
//! LAMMPS's pressure tensor is positive under compression,
//! `P_ab = (1/A) sum_pairs (r_i - r_j)_a f_ij,b` (area in 2D), so durian's
//! stress is its negative: `sigma_ab = -P_ab`.

use crate::lammps_dump::at_line;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[error("{}{}: {message}", path.display(), at_line(*line))]
pub struct TableError {
    pub path: PathBuf,
    pub line: usize,
    pub message: String,
}

/// One sample: LAMMPS's pressure components and, where the table has it,
/// its potential energy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StressRow {
    pub timestep: u64,
    pub pxx: f64,
    pub pyy: f64,
    pub pxy: f64,
    pub pe: Option<f64>,
    pub line: usize,
}

/// Which columns hold the pressure: by name (`Pxx`, thermo's keywords) or as
/// the elements 1, 2 and 4 of one `compute pressure` (`c_ID[1]` ...).
fn stress_columns(names: &[String]) -> Option<(usize, usize, usize, Option<usize>)> {
    let lower: Vec<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
    let find = |n: &str| lower.iter().position(|c| c == n);
    let pe = find("pe").or_else(|| find("poteng"));
    if let (Some(a), Some(b), Some(c)) = (find("pxx"), find("pyy"), find("pxy")) {
        return Some((a, b, c, pe));
    }
    for (k, name) in lower.iter().enumerate() {
        if let Some(id) = name.strip_suffix("[1]").filter(|s| s.starts_with("c_")) {
            let (b, c) = (find(&format!("{id}[2]")), find(&format!("{id}[4]")));
            if let (Some(b), Some(c)) = (b, c) {
                return Some((k, b, c, pe));
            }
        }
    }
    None
}

/// Reads every stress sample of a table, in file order.
pub fn read(path: impl AsRef<Path>) -> Result<Vec<StressRow>, TableError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| TableError {
        path: path.into(),
        line: 0,
        message: format!("cannot read it: {e}"),
    })?;
    parse(path, &text)
}

pub fn parse(path: &Path, text: &str) -> Result<Vec<StressRow>, TableError> {
    let fail = |line: usize, message: String| TableError {
        path: path.into(),
        line,
        message,
    };
    let mut rows = Vec::new();
    let mut header: Option<(Vec<String>, usize)> = None;
    let mut columns = None;
    let mut seen_header = false;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let t = raw.trim();
        // fix ave/time: the last comment line before the rows names them.
        if let Some(c) = t.strip_prefix('#') {
            let names: Vec<String> = c.split_whitespace().map(str::to_owned).collect();
            if names
                .first()
                .is_some_and(|n| n.eq_ignore_ascii_case("timestep"))
            {
                header = Some((names, line));
                columns = None;
            }
            continue;
        }
        let first = t.split_whitespace().next().unwrap_or("");
        // A thermo block starts with its header ...
        if first == "Step" {
            header = Some((t.split_whitespace().map(str::to_owned).collect(), line));
            columns = None;
            continue;
        }
        // ... and ends at anything that is not a row of numbers.
        let Some((names, at)) = &header else { continue };
        if first.parse::<u64>().is_err() {
            if t.starts_with("Loop time") || first.parse::<f64>().is_err() {
                header = None;
            }
            continue;
        }
        let cols = match columns {
            Some(c) => c,
            None => {
                let c = stress_columns(names).ok_or_else(|| {
                    fail(
                        *at,
                        format!(
                            "no stress columns here (want Pxx Pyy Pxy, or c_ID[1] c_ID[2] c_ID[4] of a \
                             compute pressure; found: {})",
                            names.join(" ")
                        ),
                    )
                })?;
                seen_header = true;
                columns = Some(c);
                c
            }
        };
        let v: Vec<&str> = t.split_whitespace().collect();
        if v.len() != names.len() {
            return Err(fail(
                line,
                format!(
                    "want {} values as line {at} names, found {}",
                    names.len(),
                    v.len()
                ),
            ));
        }
        let num = |i: usize| {
            v[i].parse::<f64>()
                .map_err(|_| fail(line, format!("{:?} ({}) is not a number", v[i], names[i])))
        };
        rows.push(StressRow {
            timestep: first.parse().expect("checked above"),
            pxx: num(cols.0)?,
            pyy: num(cols.1)?,
            pxy: num(cols.2)?,
            pe: cols.3.map(num).transpose()?,
            line,
        });
    }
    if !seen_header {
        return Err(fail(
            0,
            "no table found: want a fix ave/time file (`# TimeStep ...` then rows) or a LAMMPS log \
             with thermo output (`Step ... Pxx Pyy Pxy`)"
                .into(),
        ));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fix_ave_time_file_gives_its_compute_pressure_elements() {
        let text = "# Time-averaged data for fix stress\n# TimeStep c_p[1] c_p[2] c_p[4]\n0 0.1 0.2 -0.01\n1 0.11 0.21 -0.02\n";
        let rows = parse(Path::new("s.txt"), text).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(
            (rows[1].timestep, rows[1].pxx, rows[1].pxy, rows[1].pe),
            (1, 0.11, -0.02, None)
        );
    }

    #[test]
    fn a_log_gives_the_rows_of_its_thermo_blocks() {
        let text = "LAMMPS (22 Jul 2025)\nStep PotEng Pxx Pyy Pxy\n0 1.5 0.1 0.2 -0.01\n10 1.6 0.1 0.2 -0.02\nLoop time of 0.1 on 1 procs\nStep PotEng Pxx Pyy Pxy\n10 1.6 0.1 0.2 -0.02\n20 1.7 0.1 0.2 -0.03\nWARNING: x\n";
        let rows = parse(Path::new("log.lammps"), text).unwrap();
        assert_eq!(
            rows.iter().map(|r| r.timestep).collect::<Vec<_>>(),
            [0, 10, 10, 20]
        );
        assert_eq!(rows[3].pe, Some(1.7));
    }

    #[test]
    fn a_table_without_stress_or_with_a_short_row_names_the_line() {
        let e = parse(Path::new("t"), "Step Temp\n0 1.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t:1:") && e.contains("no stress columns"),
            "{e}"
        );
        let e = parse(Path::new("t"), "# TimeStep c_p[1] c_p[2] c_p[4]\n0 1 2\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t:2:") && e.contains("want 4 values"), "{e}");
        let e = parse(Path::new("t"), "nothing here\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no table found"), "{e}");
    }
}
