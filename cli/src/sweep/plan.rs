//! The plan of a sweep: the runs of its `[sweep]` table (the product of
//! drag laws, sizes, rates and seeds), each a launch file checked when the
//! sweep is loaded, and where each run's directory, launch file and output
//! go.

use crate::launch_file::Launch;
use anyhow::{Context, anyhow, bail};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepTable {
    pub name: String,
    #[serde(default = "default_output")]
    output_dir: PathBuf,
    rates: Vec<f64>,
    /// Rates for one drag law instead of `rates` (pair drag is slower).
    #[serde(default)]
    rates_by_drag: std::collections::BTreeMap<String, Vec<f64>>,
    #[serde(default)]
    sizes: Vec<u64>,
    #[serde(default = "default_drags")]
    drags: Vec<String>,
    #[serde(default = "default_seeds")]
    seeds: Vec<u64>,
    jobs: Option<usize>,
    /// Strain per rate ("1e-5" = 1.0), else [sim].strain.
    #[serde(default)]
    strain: std::collections::BTreeMap<String, f64>,
    /// Frame interval per rate (slow rates need fewer frames per strain).
    #[serde(default)]
    frame_strain: std::collections::BTreeMap<String, f64>,
    /// Slurm, per task (one run): time limit, cores, memory and partition.
    #[serde(default = "default_time")]
    pub slurm_time: String,
    #[serde(default = "default_cpus")]
    pub slurm_cpus: u32,
    #[serde(default = "default_mem")]
    pub slurm_mem: String,
    pub slurm_partition: Option<String>,
}

fn default_output() -> PathBuf {
    "runs".into()
}
fn default_drags() -> Vec<String> {
    vec!["mean".into()]
}
fn default_seeds() -> Vec<u64> {
    vec![1]
}
fn default_time() -> String {
    "02:00:00".into()
}
// A run is a simulator and its analyzers: two cores keep both busy.
fn default_cpus() -> u32 {
    2
}
fn default_mem() -> String {
    "4G".into()
}

/// One run of the sweep.
#[derive(Clone, Debug)]
pub struct Run {
    pub name: String,
    pub launch: String,
}

pub struct Sweep {
    pub dir: PathBuf,
    pub runs: Vec<Run>,
    /// Runs at once: the file's `jobs`, else one per two cores.
    pub jobs: usize,
    pub table: SweepTable,
    pub file: PathBuf,
}

/// A rate as a short, exact key: 1e-2, 5e-3.
fn rate_key(rate: f64) -> String {
    format!("{rate:e}")
}

impl Sweep {
    pub fn load(file: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("sweep file {}", file.display()))?;
        let mut doc: toml::Table =
            toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", file.display()))?;
        let table: SweepTable = doc
            .remove("sweep")
            .ok_or_else(|| anyhow!("{}: no [sweep] table", file.display()))?
            .try_into()
            .map_err(|e| anyhow!("{}: [sweep]: {e}", file.display()))?;
        if table.rates.is_empty()
            || table
                .rates
                .iter()
                .any(|r| r.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
        {
            bail!(
                "{}: sweep.rates = {:?}: need positive shear rates",
                file.display(),
                table.rates
            );
        }
        if table.name.is_empty() || table.name.contains(['/', ' ']) {
            bail!(
                "{}: sweep.name = {:?}: a name without '/' or spaces",
                file.display(),
                table.name
            );
        }
        let sim = doc
            .get("sim")
            .and_then(|s| s.as_table())
            .cloned()
            .unwrap_or_default();
        let sizes = if table.sizes.is_empty() {
            vec![sim.get("n").and_then(|v| v.as_integer()).unwrap_or(1240) as u64]
        } else {
            table.sizes.clone()
        };
        let dir = table.output_dir.join(&table.name);
        let mut runs = Vec::new();
        for drag in &table.drags {
            for &n in &sizes {
                // Fast rates first: their results come soonest.
                let mut rates = table
                    .rates_by_drag
                    .get(drag)
                    .unwrap_or(&table.rates)
                    .clone();
                rates.sort_by(|a, b| b.total_cmp(a));
                for rate in rates {
                    for &seed in &table.seeds {
                        let name = format!("{drag}-n{n}-g{}-s{seed}", rate_key(rate));
                        let mut d = doc.clone();
                        let mut s = sim.clone();
                        s.remove("l");
                        s.insert("n".into(), (n as i64).into());
                        s.insert("shear_rate".into(), rate.into());
                        s.insert("drag".into(), drag.clone().into());
                        s.insert("seed".into(), (seed as i64).into());
                        if let Some(&strain) = table.strain.get(&rate_key(rate)) {
                            s.insert("strain".into(), strain.into());
                        }
                        if let Some(&f) = table.frame_strain.get(&rate_key(rate)) {
                            s.insert("frame_strain".into(), f.into());
                        }
                        d.insert("sim".into(), s.into());
                        let mut run = toml::Table::new();
                        run.insert("name".into(), name.clone().into());
                        run.insert("output_dir".into(), dir.display().to_string().into());
                        d.insert("run".into(), run.into());
                        let mut viewer = toml::Table::new();
                        viewer.insert("mode".into(), "off".into());
                        d.insert("viewer".into(), viewer.into());
                        let launch = toml::to_string(&d).expect("a TOML table serialises");
                        // Every run checked now, not when its turn comes.
                        Launch::parse(&dir.join(format!("{name}.toml")), launch.clone())
                            .with_context(|| format!("{}: run {name}", file.display()))?;
                        runs.push(Run { name, launch });
                    }
                }
            }
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let jobs = table.jobs.unwrap_or((cores / 2).max(1));
        Ok(Self {
            dir,
            runs,
            jobs,
            table,
            file: file.into(),
        })
    }

    pub fn run_dir(&self, run: &Run) -> PathBuf {
        self.dir.join(&run.name)
    }

    /// A run's generated launch file (`toml`) or its pipeline's output
    /// (`log`), beside its run directory.
    pub fn run_file(&self, run: &Run, ext: &str) -> PathBuf {
        self.dir.join(format!("{}.{ext}", run.name))
    }

    /// The run's log, which its simulator writes as it goes.
    pub fn run_log(&self, run: &Run) -> PathBuf {
        self.run_dir(run).join(durian_sim::run_dir::LOG)
    }

    pub fn finished(&self, run: &Run) -> bool {
        self.run_dir(run).join("done").exists()
    }
}
