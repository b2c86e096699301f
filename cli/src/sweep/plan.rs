//! The plan of a sweep: the runs of its `[sweep]` table (the product of
//! drag laws, sizes, rates and seeds), each a launch file checked when the
//! sweep is loaded, and where each run's directory, launch file and output
//! go.

use crate::launch_file::{At, Launch, Locator, Origin};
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
    /// Seeds for one drag law at one rate instead of `seeds`
    /// (`[sweep.seeds_by_rate.mean]`, `"1e-5" = [1, 2, 3, 4]`): more seeds
    /// where the statistics are thin.
    #[serde(default)]
    seeds_by_rate: std::collections::BTreeMap<String, std::collections::BTreeMap<String, Vec<u64>>>,
    jobs: Option<usize>,
    /// Strain per rate ("1e-5" = 1.0), else [sim].strain.
    #[serde(default)]
    strain: std::collections::BTreeMap<String, f64>,
    /// Frame interval per rate (slow rates need fewer frames per strain).
    #[serde(default)]
    frame_strain: std::collections::BTreeMap<String, f64>,
    /// `[sim]` keys for one drag law's runs only (e.g. mean drag's
    /// adaptive integrator, which pair drag does not have).
    #[serde(default)]
    sim_by_drag: std::collections::BTreeMap<String, toml::Table>,
    /// Slurm, per task (one run): time limit, cores, memory and partition.
    #[serde(default = "default_time")]
    pub slurm_time: String,
    #[serde(default = "default_cpus")]
    pub slurm_cpus: u32,
    #[serde(default = "default_mem")]
    pub slurm_mem: String,
    pub slurm_partition: Option<String>,
    /// Keep each finished run's frames. With false, a run's log is
    /// rewritten without them once its analyses are done (the run info,
    /// observables and end record stay; the results are in the analyzers'
    /// own logs), for studies whose frames would fill the disk.
    #[serde(default = "default_keep_frames")]
    pub keep_frames: bool,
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
fn default_keep_frames() -> bool {
    true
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

/// Where a run's `[sim]` values come from in the sweep file: the keys the
/// sweep sets per run are its own lists (see [`Origin`]), and any `[sim]`
/// key may be set for one drag law in `[sweep.sim_by_drag.<drag>]` (a key
/// set there for both laws is found at the mean-drag entry).
fn sources<'p>(path: &[At<'p>]) -> Vec<Vec<At<'p>>> {
    use At::Key;
    let [Key("sim"), Key(k)] = path else {
        return Vec::new();
    };
    let own: &[&str] = match *k {
        "n" => &["sizes"],
        "shear_rate" => &["rates_by_drag", "rates"],
        "drag" => &["drags"],
        "seed" => &["seeds_by_rate", "seeds"],
        "strain" => &["strain"],
        "frame_strain" => &["frame_strain"],
        _ => &[],
    };
    let key: &'p str = k;
    let by_drag =
        ["mean", "pair"].map(|drag| vec![Key("sweep"), Key("sim_by_drag"), Key(drag), Key(key)]);
    own.iter()
        .map(|list| vec![Key("sweep"), Key(list)])
        .chain(by_drag)
        .collect()
}

/// The file's `[sweep]` table (read with the file's spans, so its errors
/// name their line).
#[derive(Deserialize)]
struct SweepFile {
    sweep: Option<SweepTable>,
}

/// The cores of each of `jobs` runs at once on `cores` cores: the cores
/// shared out, so that a sweep never puts more busy simulator threads on
/// the machine than it has cores (two runs of two threads on two cores
/// each did 0.55 of their work alone; docs/src/study.md). A run takes as
/// many simulator threads as its size pays for within its share
/// ([`durian_sim::params::default_threads`]), and its analyzers the share.
pub fn threads_per_run(cores: usize, jobs: usize) -> usize {
    (cores / jobs.max(1)).max(1)
}

impl Sweep {
    /// The sweep of `file`, its runs made for `jobs` at once (`None`: the
    /// file's `jobs`, else one per two cores).
    pub fn load(file: &Path, jobs: Option<usize>) -> anyhow::Result<Self> {
        use At::Key;
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("sweep file {}", file.display()))?;
        let loc = Locator::new(file, &text);
        let mut doc: toml::Table = toml::from_str(&text).map_err(|e| loc.syntax(&e))?;
        doc.remove("sweep");
        let table: SweepTable = toml::from_str::<SweepFile>(&text)
            .map_err(|e| loc.syntax(&e))?
            .sweep
            .ok_or_else(|| anyhow!("{}: no [sweep] table", file.display()))?;
        crate::launch_file::check_sweep_tables(file, &text)?;
        let at = |key: &str| loc.at(&[Key("sweep"), Key(key)]);
        let positive = |rates: &[f64]| {
            !rates.is_empty()
                && rates
                    .iter()
                    .all(|r| r.partial_cmp(&0.0) == Some(std::cmp::Ordering::Greater))
        };
        if !positive(&table.rates) {
            bail!(
                "{}: sweep.rates = {:?}: need positive shear rates",
                at("rates"),
                table.rates
            );
        }
        for (drag, rates) in &table.rates_by_drag {
            if !positive(rates) {
                bail!(
                    "{}: sweep.rates_by_drag.{drag} = {rates:?}: need positive shear rates",
                    loc.at(&[Key("sweep"), Key("rates_by_drag"), Key(drag)])
                );
            }
        }
        if table.name.is_empty() || table.name.contains(['/', ' ']) {
            bail!(
                "{}: sweep.name = {:?}: a name without '/' or spaces",
                at("name"),
                table.name
            );
        }
        let is_drag = |drag: &str| {
            toml::Value::from(drag)
                .try_into::<durian_schema::choices::Drag>()
                .is_ok()
        };
        for drag in &table.drags {
            if !is_drag(drag) {
                bail!(
                    "{}: sweep.drags: {drag:?} is no drag law (mean or pair)",
                    at("drags")
                );
            }
        }
        for drag in table.sim_by_drag.keys() {
            if !is_drag(drag) {
                bail!(
                    "{}: sweep.sim_by_drag.{drag}: {drag:?} is no drag law (mean or pair)",
                    loc.at(&[Key("sweep"), Key("sim_by_drag"), Key(drag)])
                );
            }
        }
        for (drag, by_rate) in &table.seeds_by_rate {
            let at = |rate: &str| {
                let mut path = vec![Key("sweep"), Key("seeds_by_rate"), Key(drag.as_str())];
                if !rate.is_empty() {
                    path.push(Key(rate));
                }
                loc.at(&path)
            };
            if !table.drags.contains(drag) {
                bail!(
                    "{}: sweep.seeds_by_rate.{drag}: the sweep has no {drag:?} runs (drags = {:?})",
                    at(""),
                    table.drags
                );
            }
            let rates = table.rates_by_drag.get(drag).unwrap_or(&table.rates);
            for (rate, seeds) in by_rate {
                if !rates.iter().any(|&r| rate_key(r) == *rate) {
                    let keys: Vec<String> = rates.iter().map(|&r| rate_key(r)).collect();
                    bail!(
                        "{}: sweep.seeds_by_rate.{drag}.{rate:?}: no such rate of {drag} drag (its rates, so written: {})",
                        at(rate),
                        keys.join(", ")
                    );
                }
                if seeds.is_empty() {
                    bail!(
                        "{}: sweep.seeds_by_rate.{drag}.{rate:?} = []: need at least one seed",
                        at(rate)
                    );
                }
            }
        }
        let origin = Origin {
            loc: Locator::new(file, &text),
            sources,
            fallback: &[Key("sweep")],
        };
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
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let jobs = jobs.or(table.jobs).unwrap_or((cores / 2).max(1)).max(1);
        let share = threads_per_run(cores, jobs);
        let run_table = doc
            .get("run")
            .and_then(|r| r.as_table())
            .cloned()
            .unwrap_or_default();
        let mut runs = Vec::new();
        // Small sizes first, then fast rates: the results come soonest, and a
        // study interrupted after a sitting has whole sizes done.
        for &n in &sizes {
            for drag in &table.drags {
                // Fast rates first: their results come soonest.
                let mut rates = table
                    .rates_by_drag
                    .get(drag)
                    .unwrap_or(&table.rates)
                    .clone();
                rates.sort_by(|a, b| b.total_cmp(a));
                for rate in rates {
                    let seeds = table
                        .seeds_by_rate
                        .get(drag)
                        .and_then(|by_rate| by_rate.get(&rate_key(rate)))
                        .unwrap_or(&table.seeds);
                    for &seed in seeds {
                        let name = format!("{drag}-n{n}-g{}-s{seed}", rate_key(rate));
                        let mut d = doc.clone();
                        let mut s = sim.clone();
                        s.remove("l");
                        if let Some(own) = table.sim_by_drag.get(drag) {
                            s.extend(own.clone());
                        }
                        s.insert("n".into(), (n as i64).into());
                        s.insert("shear_rate".into(), rate.into());
                        s.insert("drag".into(), drag.clone().into());
                        s.insert("seed".into(), (seed as i64).into());
                        let threads = durian_sim::params::default_threads(n as usize, share) as i64;
                        s.entry("threads").or_insert(threads.into());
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
                        let own = run_table.get("analyzer_threads").cloned();
                        run.insert(
                            "analyzer_threads".into(),
                            own.unwrap_or((share as i64).into()),
                        );
                        d.insert("run".into(), run.into());
                        let mut viewer = toml::Table::new();
                        viewer.insert("mode".into(), "off".into());
                        d.insert("viewer".into(), viewer.into());
                        let launch = toml::to_string(&d).expect("a TOML table serialises");
                        // Every run checked now, not when its turn comes;
                        // its errors point into the sweep file.
                        Launch::parse_made_from(
                            &dir.join(format!("{name}.toml")),
                            launch.clone(),
                            &origin,
                        )
                        .map_err(|e| anyhow!("{e:#} (run {name})"))?;
                        runs.push(Run { name, launch });
                    }
                }
            }
        }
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

#[cfg(test)]
mod tests {
    use crate::fuzz_tests::{self, fuzz_toml};
    use std::path::Path;

    /// What a sweep file's errors may leave without a line: the things it lacks.
    const ABSENT: &[&str] = &["no [sweep] table"];

    /// The error of a sweep file of `text` (written as `t.toml` in a scratch dir).
    fn error(text: &str) -> String {
        let dir = std::env::temp_dir().join(format!("durian-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("t.toml");
        std::fs::write(&file, text).unwrap();
        let e = format!(
            "{:#}",
            super::Sweep::load(&file, None).err().expect("an error")
        );
        e.replace(&file.display().to_string(), "t.toml")
    }

    #[test]
    fn errors_name_the_line_of_the_sweep_file() {
        let head = "[sweep]\nname = \"s\"\nrates = [1e-2]\n";
        let e = error(&format!("{head}\n[sim]\nn = 300\nphi = 1.5\n"));
        assert!(
            e.starts_with("t.toml:7: sim.phi = 1.5: ") && e.ends_with("(run mean-n300-g1e-2-s1)"),
            "{e}"
        );
        let e = error(&format!("{head}sizes = [1]\n"));
        assert!(e.starts_with("t.toml:4: sim.n = 1: "), "{e}");
        let e = error(&format!("{head}drags = [\"fast\"]\n"));
        assert!(e.starts_with("t.toml:4: sweep.drags: \"fast\""), "{e}");
        let e = error(&format!("{head}\n[sim]\nstrian = 1\n"));
        assert!(e.starts_with("t.toml:6: ") && e.contains("strian"), "{e}");
        let e = error(&format!(
            "{head}\n[[analyzer]]\nname = \"rheology\"\nfrom = 2.0\nto = 1.0\n"
        ));
        assert!(
            e.starts_with("t.toml:7: analyzer \"rheology\" (key from)"),
            "{e}"
        );
        let e = error("[sweep]\nname = \"s\"\nrates = [-1e-2]\n");
        assert!(e.starts_with("t.toml:3: sweep.rates = [-0.01]"), "{e}");
        let e = error("# a sweep\n[sweep]\nname = \"s\"\n");
        assert!(e.starts_with("t.toml:2: ") && e.contains("rates"), "{e}");
        let e = error("[sweep]\nname = \"s\"\nrates = [1e-2]\nsizes = \"big\"\n");
        assert!(e.starts_with("t.toml:4: ") && e.contains("sizes"), "{e}");
        let e = error("[sweep\n");
        assert!(e.starts_with("t.toml:1: "), "{e}");
    }

    #[test]
    fn the_cores_are_shared_out_between_the_runs_at_once() {
        use super::threads_per_run;
        assert_eq!(threads_per_run(2, 2), 1);
        assert_eq!(threads_per_run(2, 1), 2);
        assert_eq!(threads_per_run(8, 3), 2);
        assert_eq!(threads_per_run(1, 4), 1);
        let dir = std::env::temp_dir().join(format!("durian-plan-th-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("t.toml");
        let head =
            "[sweep]\nname = \"s\"\nrates = [1e-2]\nseeds = [1, 2]\ndrags = [\"mean\", \"pair\"]\n";
        let cores = std::thread::available_parallelism().unwrap().get();
        // Each launch file the sweep writes, as `durian launch` reads it.
        let launches = |text: &str, jobs: Option<usize>| {
            std::fs::write(&file, text).unwrap();
            let sweep = super::Sweep::load(&file, jobs).unwrap();
            assert_eq!(sweep.runs.len(), 4);
            sweep
                .runs
                .iter()
                .map(|r| {
                    crate::launch_file::Launch::parse(&dir.join("run.toml"), r.launch.clone())
                        .unwrap()
                })
                .collect::<Vec<_>>()
        };
        for jobs in [1, 2, 3] {
            let each = threads_per_run(cores, jobs);
            // A large run takes its share; a small one the one thread its
            // size pays for.
            for (n, threads) in [(19840, each.min(7)), (300, 1)] {
                for l in launches(&format!("{head}\n[sim]\nn = {n}\n"), Some(jobs)) {
                    assert_eq!(
                        l.sim.threads, threads,
                        "N = {n}, {jobs} jobs on {cores} cores"
                    );
                    assert_eq!(l.run.analyzer_threads, Some(each as u16));
                }
            }
        }
        // The file's `jobs` when the command line gives none.
        for l in launches(&format!("{head}jobs = 2\n\n[sim]\nn = 19840\n"), None) {
            assert_eq!(l.sim.threads, threads_per_run(cores, 2).min(7));
        }
        // Thread counts the file sets are kept, per drag law too.
        let own = format!(
            "{head}jobs = 2\n[sweep.sim_by_drag.pair]\nthreads = 3\n\n[run]\nanalyzer_threads = 5\n\n[sim]\nn = 19840\n"
        );
        for l in launches(&own, None) {
            let want = match l.sim.params.drag {
                durian_schema::choices::Drag::Pair => 3,
                _ => threads_per_run(cores, 2).min(7),
            };
            assert_eq!(l.sim.threads, want);
            assert_eq!(l.run.analyzer_threads, Some(5));
        }
    }

    #[test]
    fn seeds_by_rate_gives_one_drag_law_more_seeds_at_one_rate() {
        let dir = std::env::temp_dir().join(format!("durian-plan-sr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("t.toml");
        let head = "[sweep]\nname = \"s\"\nrates = [1e-2, 1e-5]\ndrags = [\"mean\", \"pair\"]\nseeds = [1, 2]\n";
        std::fs::write(
            &file,
            format!(
                "{head}[sweep.seeds_by_rate.mean]\n\"1e-5\" = [1, 2, 3, 4]\n\n[sim]\nn = 300\n"
            ),
        )
        .unwrap();
        let sweep = super::Sweep::load(&file, None).unwrap();
        let names: Vec<&str> = sweep.runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "mean-n300-g1e-2-s1",
                "mean-n300-g1e-2-s2",
                "mean-n300-g1e-5-s1",
                "mean-n300-g1e-5-s2",
                "mean-n300-g1e-5-s3",
                "mean-n300-g1e-5-s4",
                "pair-n300-g1e-2-s1",
                "pair-n300-g1e-2-s2",
                "pair-n300-g1e-5-s1",
                "pair-n300-g1e-5-s2",
            ]
        );
        let e = error(&format!(
            "{head}[sweep.seeds_by_rate.mean]\n\"1e-4\" = [3]\n"
        ));
        assert!(
            e.starts_with("t.toml:7: sweep.seeds_by_rate.mean.\"1e-4\": no such rate")
                && e.ends_with("1e-2, 1e-5)"),
            "{e}"
        );
        let e = error(&format!(
            "{head}[sweep.seeds_by_rate.slow]\n\"1e-5\" = [3]\n"
        ));
        assert!(e.starts_with("t.toml:6: sweep.seeds_by_rate.slow"), "{e}");
        let e = error(&format!(
            "{head}[sweep.seeds_by_rate.mean]\n\"1e-5\" = []\n"
        ));
        assert!(
            e.starts_with("t.toml:7: ") && e.contains("at least one seed"),
            "{e}"
        );
        // A bad seed there is found at its line.
        let e = error(&format!(
            "{head}[sweep.seeds_by_rate.mean]\n\"1e-5\" = [-1]\n"
        ));
        assert!(e.starts_with("t.toml:7: "), "{e}");
    }

    #[test]
    fn sim_by_drag_sets_keys_for_one_drag_law_only() {
        let dir = std::env::temp_dir().join(format!("durian-plan-bd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("t.toml");
        std::fs::write(
            &file,
            "[sweep]\nname = \"s\"\nrates = [1e-5]\ndrags = [\"mean\", \"pair\"]\n\
             [sweep.sim_by_drag.mean]\nintegrator = \"rkc\"\n\n[sim]\nn = 300\n",
        )
        .unwrap();
        let sweep = super::Sweep::load(&file, None).unwrap();
        let sim = |name: &str| {
            let run = sweep
                .runs
                .iter()
                .find(|r| r.name.starts_with(name))
                .unwrap();
            let doc: toml::Table = toml::from_str(&run.launch).unwrap();
            doc["sim"].as_table().unwrap().clone()
        };
        assert_eq!(sim("mean")["integrator"].as_str(), Some("rkc"));
        // The key set for mean drag does not reach pair drag's runs.
        assert!(!sim("pair").contains_key("integrator"));
        // Beside [sim], a per-drag key that does not fit its law is refused
        // with the sweep file's line.
        let e = error(
            "[sweep]\nname = \"s\"\nrates = [1e-5]\ndrags = [\"pair\"]\n\
             [sweep.sim_by_drag.pair]\nintegrator = \"heun\"\n",
        );
        assert!(
            e.starts_with("t.toml:6: ") && e.contains("integrator"),
            "{e}"
        );
        // Any [sim] key may be set per drag law, and is found there.
        let e = error(
            "[sweep]\nname = \"s\"\nrates = [1e-5]\ndrags = [\"pair\"]\n\
             [sweep.sim_by_drag.pair]\nn = 300\nphi = 1.5\n",
        );
        assert!(e.starts_with("t.toml:7: ") && e.contains("phi"), "{e}");
        let e = error("[sweep]\nname = \"s\"\nrates = [1e-5]\n[sweep.sim_by_drag.slow]\ndt = 1\n");
        assert!(e.starts_with("t.toml:4: sweep.sim_by_drag.slow"), "{e}");
    }

    #[test]
    fn fuzz_sweep_files() {
        let study = Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/thesis-l40.toml");
        let mut seeds = vec![(
            "thesis-l40".to_string(),
            std::fs::read_to_string(study).unwrap(),
        )];
        seeds.push((
            "small".into(),
            "[sweep]\nname = \"s\"\noutput_dir = \"runs\"\nrates = [1e-2, 5e-3]\nsizes = [300]\ndrags = [\"mean\"]\nseeds = [1, 2]\nstrain = { \"1e-2\" = 0.2 }\nframe_strain = { \"5e-3\" = 2e-3 }\nslurm_time = \"00:10:00\"\n\n[sim]\nphi = 0.9\n\n[[analyzer]]\nname = \"rheology\"\nfrom = 0.05\n".into(),
        ));
        // The launch files' seeds with a [sweep] table on top.
        for (name, text) in fuzz_tests::launch_seeds() {
            let body = text
                .replace("[run]", "[sweep]")
                .replace("name = \"x\"", "name = \"x\"\nrates = [1e-2]");
            seeds.push((
                format!("{name} as a sweep"),
                format!("[sweep]\nname = \"l\"\nrates = [1e-2]\n\n{body}"),
            ));
        }
        fuzz_toml("sweep-files", 30_000, seeds, ABSENT, |path, text| {
            std::fs::write(path, text)?;
            super::Sweep::load(path, None).map(|_| ())
        });
    }
}
