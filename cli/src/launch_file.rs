//! `launch.toml`: the process graph of one pipeline. `[run]` names the run
//! and its output folder, `[sim]` is the simulator's table (see
//! `durian_sim::params`), each `[[analyzer]]` is a built-in analyzer by name
//! with its parameters or any executable (`command`, `env`), and `[viewer]`
//! says how results are shown. Every mistake is reported with the file,
//! line and key.

use anyhow::{Context, anyhow, bail};
use durian_analyzers::framework::params;
use durian_schema::viewer_options::ColorBy;
pub use durian_schema::viewer_options::ViewerMode;
use durian_sim::params::{Resolved, SimParams};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    #[serde(default)]
    run: RunTable,
    #[serde(default)]
    sim: SimParams,
    #[serde(default)]
    analyzer: Vec<toml::Table>,
    #[serde(default)]
    viewer: ViewerTable,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunTable {
    pub name: String,
    /// Each launch makes `<output_dir>/<name>-<timestamp>/`.
    pub output_dir: PathBuf,
    /// Threads of each analyzer's parallel transforms (`durian analyze
    /// --threads`; `RAYON_NUM_THREADS` and `DURIAN_THREADS` for a plug-in).
    /// Default: the machine's cores. A sweep sets it to share the cores
    /// between its runs.
    pub analyzer_threads: Option<u16>,
}

impl Default for RunTable {
    fn default() -> Self {
        Self {
            name: "run".into(),
            output_dir: "runs".into(),
            analyzer_threads: None,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewerTable {
    pub mode: ViewerMode,
    /// The viewer's gRPC address for `connect`.
    pub url: String,
    /// The particle quantity that sets the colour.
    pub color_by: ColorBy,
    /// At most this many particle snapshots per second of wall time.
    pub max_fps: f64,
    /// The simulator publishes every Nth frame on the preview feed.
    pub preview_every: u64,
    /// Result paths (prefixes) to show; plug-in analyzers' results are
    /// always shown. Empty: the default selection.
    pub show: Vec<String>,
}

impl Default for ViewerTable {
    fn default() -> Self {
        Self {
            mode: ViewerMode::Auto,
            url: "rerun+http://127.0.0.1:9876/proxy".into(),
            color_by: ColorBy::Vy,
            max_fps: 10.0,
            preview_every: 1,
            show: Vec::new(),
        }
    }
}

/// One `[[analyzer]]` entry.
#[derive(Clone, Debug)]
pub struct AnalyzerEntry {
    pub name: String,
    pub kind: AnalyzerKind,
}

#[derive(Clone, Debug)]
pub enum AnalyzerKind {
    /// A registered analyzer; its parameters (checked here) are read from
    /// the launch file by the analyzer process itself (`--config`).
    Builtin,
    /// Any executable. `{run_id}`, `{run_dir}`, `{log}` and `{bin_dir}` in
    /// its arguments are replaced; the same values are in its environment as
    /// DURIAN_RUN_ID, DURIAN_RUN_DIR, DURIAN_LOG, DURIAN_BIN_DIR.
    External {
        command: Vec<String>,
        env: BTreeMap<String, String>,
        /// It subscribes to the lossless frames / observables (the
        /// simulator waits for it before it shears).
        frames: bool,
        observables: bool,
    },
}

/// A checked launch file.
#[derive(Clone, Debug)]
pub struct Launch {
    pub text: String,
    pub run: RunTable,
    /// The `[sim]` table, resolved once when the file is read.
    pub sim: Resolved,
    pub analyzers: Vec<AnalyzerEntry>,
    pub viewer: ViewerTable,
}

/// A step into a TOML document: a table's key or an array's item.
#[derive(Clone, Copy, Debug)]
pub enum At<'a> {
    Key(&'a str),
    Item(usize),
}

/// Where things are in a TOML file, from the parser's spans (so dotted keys
/// and inline tables are found as well as `[table]` headers): every error
/// about it starts `file:line:`.
pub struct Locator<'t> {
    file: String,
    text: &'t str,
    doc: toml::de::DeTable<'t>,
    /// The file this text was made from, if it was (a sweep's runs are
    /// made from the sweep file): errors point there instead.
    origin: Option<&'t Origin<'t>>,
}

/// The file a launch text was made from, and where in it each key of the
/// made text came from.
pub struct Origin<'t> {
    pub loc: Locator<'t>,
    /// The places in the origin a value at `path` of the made text may have
    /// come from, tried in order before the same path (keys the origin
    /// sets under other names).
    pub sources: for<'p> fn(&[At<'p>]) -> Vec<Vec<At<'p>>>,
    /// Where an error that none of those find points: the table that made the text.
    pub fallback: &'static [At<'static>],
}

impl<'t> Locator<'t> {
    pub fn new(path: &Path, text: &'t str) -> Self {
        Self {
            file: path.display().to_string(),
            text,
            // A file that does not parse has its error from toml itself.
            doc: toml::de::DeTable::parse(text)
                .map_or_else(|_| Default::default(), |d| d.into_inner()),
            origin: None,
        }
    }

    /// Errors about this text point into `origin` instead.
    pub fn made_from(mut self, origin: &'t Origin<'t>) -> Self {
        self.origin = Some(origin);
        self
    }

    /// The 1-based line of byte offset `at`.
    fn line_of(&self, at: usize) -> usize {
        self.text[..at.min(self.text.len())].matches('\n').count() + 1
    }

    /// The line of the value at `path` and whether all of `path` was found;
    /// where it is absent (a default), the line of the deepest enclosing
    /// table in the file.
    fn find(&self, path: &[At]) -> (Option<usize>, bool) {
        let mut here: Option<&toml::Spanned<toml::de::DeValue>> = None;
        let mut line = None;
        for step in path {
            let next = match (step, here) {
                (At::Key(k), None) => self.doc.get(*k),
                (At::Key(k), Some(v)) => v.get_ref().get(*k),
                (At::Item(i), Some(v)) => v.get_ref().get(*i),
                (At::Item(_), None) => None,
            };
            let Some(v) = next else {
                return (line, false);
            };
            line = Some(self.line_of(v.span().start));
            here = Some(v);
        }
        (line, true)
    }

    /// The line of the value at `path`; where that key is absent (a
    /// default), the line of the deepest enclosing table in the file.
    pub fn line(&self, path: &[At]) -> Option<usize> {
        self.find(path).0
    }

    /// `file:line` of the value at `path` (just `file` if nothing of it is
    /// in the file); in the origin, if there is one.
    pub fn at(&self, path: &[At]) -> String {
        let Some(o) = self.origin else {
            return self.own_at(path);
        };
        let sources = (o.sources)(path);
        let exact = sources
            .iter()
            .map(Vec::as_slice)
            .chain([path])
            .find_map(|p| match o.loc.find(p) {
                (Some(line), true) => Some(line),
                _ => None,
            });
        match exact.or_else(|| o.loc.line(o.fallback)) {
            Some(line) => format!("{}:{line}", o.loc.file),
            None => o.loc.file.clone(),
        }
    }

    fn own_at(&self, path: &[At]) -> String {
        match self.line(path) {
            Some(line) => format!("{}:{line}", self.file),
            None => self.file.clone(),
        }
    }

    /// A parse error of toml's (its message shows the line and the text
    /// around it) after `file:line:`. In a text made from another file, the
    /// error points at the table that made it, with toml's bare message.
    pub fn syntax(&self, e: &toml::de::Error) -> anyhow::Error {
        if let Some(o) = self.origin {
            return anyhow!("{}: {}", self.at(o.fallback), e.message().trim_end());
        }
        match e.span() {
            Some(span) => anyhow!("{}:{}: {e}", self.file, self.line_of(span.start)),
            None => anyhow!("{}: {e}", self.file),
        }
    }
}

/// A sweep file's own `[sim]` and `[[analyzer]]` tables read as a launch
/// file reads them, so that a wrong key or type is reported at its line in
/// the sweep file (each run's launch file is made from them; its `[run]`
/// and `[viewer]` are the sweep's own).
pub fn check_sweep_tables(path: &Path, text: &str) -> anyhow::Result<()> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct RawSweep {
        sweep: toml::Value,
        #[serde(default)]
        sim: SimParams,
        #[serde(default)]
        analyzer: Vec<toml::Table>,
        run: Option<toml::Value>,
        viewer: Option<toml::Value>,
    }
    toml::from_str::<RawSweep>(text)
        .map(|_| ())
        .map_err(|e| Locator::new(path, text).syntax(&e))
}

impl Launch {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("launch file {}", path.display()))?;
        Self::parse(path, text)
    }

    pub fn parse(path: &Path, text: String) -> anyhow::Result<Self> {
        Self::parse_in(path, text, None)
    }

    /// A launch text made from another file (a sweep's run from the sweep
    /// file): its errors point into `origin`.
    pub fn parse_made_from(path: &Path, text: String, origin: &Origin) -> anyhow::Result<Self> {
        Self::parse_in(path, text, Some(origin))
    }

    fn parse_in(path: &Path, text: String, origin: Option<&Origin>) -> anyhow::Result<Self> {
        use At::{Item, Key};
        let loc = Locator::new(path, &text);
        let loc = match origin {
            Some(o) => loc.made_from(o),
            None => loc,
        };
        let raw: Raw = toml::from_str(&text).map_err(|e| loc.syntax(&e))?;
        let sim = raw
            .sim
            .resolve()
            .map_err(|e| anyhow!("{}: {e}", loc.at(&[Key("sim"), Key(e.key)])))?;
        if raw.run.name.is_empty() || raw.run.name.contains(['/', ' ']) {
            bail!(
                "{}: run.name = {:?}: a run name needs no '/' or spaces",
                loc.at(&[Key("run"), Key("name")]),
                raw.run.name
            );
        }
        if raw.run.analyzer_threads == Some(0) {
            bail!(
                "{}: run.analyzer_threads = 0: must be at least 1",
                loc.at(&[Key("run"), Key("analyzer_threads")])
            );
        }
        let v = &raw.viewer;
        let viewer = |key: &str| loc.at(&[Key("viewer"), Key(key)]);
        if v.max_fps.is_nan() || v.max_fps <= 0.0 {
            bail!(
                "{}: viewer.max_fps = {}: must be positive",
                viewer("max_fps"),
                v.max_fps
            );
        }
        if v.preview_every == 0 {
            bail!(
                "{}: viewer.preview_every = 0: must be at least 1",
                viewer("preview_every")
            );
        }
        let mut analyzers = Vec::new();
        for (index, entry) in raw.analyzer.iter().enumerate() {
            let mut table = entry.clone();
            let at = |key: &str| loc.at(&[Key("analyzer"), Item(index), Key(key)]);
            let name = match table.remove("name") {
                Some(toml::Value::String(s)) => s,
                Some(other) => bail!("{}: analyzer name = {other}: expected a string", at("name")),
                None => bail!(
                    "{}: an [[analyzer]] entry needs a name",
                    loc.at(&[Key("analyzer"), Item(index)])
                ),
            };
            if analyzers.iter().any(|a: &AnalyzerEntry| a.name == name) {
                bail!(
                    "{}: analyzer {name:?} is listed twice (results are named after it)",
                    at("name")
                );
            }
            let kind = if table.contains_key("command") {
                let command = match table.remove("command") {
                    Some(toml::Value::Array(a)) if !a.is_empty() => a
                        .iter()
                        .map(|v| v.as_str().map(str::to_owned))
                        .collect::<Option<Vec<_>>>()
                        .ok_or_else(|| {
                            anyhow!(
                                "{}: analyzer {name:?}: command must be an array of strings",
                                at("command")
                            )
                        })?,
                    _ => bail!(
                        "{}: analyzer {name:?}: command must be a non-empty array of strings",
                        at("command")
                    ),
                };
                let env = match table.remove("env") {
                    None => BTreeMap::new(),
                    Some(toml::Value::Table(t)) => t
                        .into_iter()
                        .map(|(k, v)| match v {
                            toml::Value::String(s) => Ok((k, s)),
                            other => Err(anyhow!(
                                "{}: analyzer {name:?}: env.{k} = {other}: expected a string",
                                loc.at(&[Key("analyzer"), Item(index), Key("env"), Key(&k)])
                            )),
                        })
                        .collect::<Result<_, _>>()?,
                    Some(other) => bail!(
                        "{}: analyzer {name:?}: env = {other}: expected a table",
                        at("env")
                    ),
                };
                let mut flag = |key: &str| match table.remove(key) {
                    None => Ok(true),
                    Some(toml::Value::Boolean(b)) => Ok(b),
                    Some(other) => Err(anyhow!(
                        "{}: analyzer {name:?}: {key} = {other}: expected true or false",
                        at(key)
                    )),
                };
                let frames = flag("frames")?;
                let observables = flag("observables")?;
                if let Some(k) = table.keys().next() {
                    bail!(
                        "{}: analyzer {name:?}: unknown key {k:?} for an external analyzer (known: name, command, env, frames, observables)",
                        at(k)
                    );
                }
                AnalyzerKind::External {
                    command,
                    env,
                    frames,
                    observables,
                }
            } else {
                let reg = durian_analyzers::find(&name).ok_or_else(|| {
                    let known: Vec<_> = durian_analyzers::REGISTRY.iter().map(|r| r.name).collect();
                    anyhow!(
                        "{}: no built-in analyzer {name:?} (known: {}; or give a command for an external one)",
                        at("name"),
                        known.join(", ")
                    )
                })?;
                // Building it checks the parameters now, not mid-run, with
                // the window the run will give it. A run continued from a
                // packing starts at that packing's strain, known only later.
                let p = &sim.params;
                let fitted = if p.packing.is_none() && p.steps.is_none() && p.shear_rate > 0.0 {
                    params::fit_to_run(&table, reg.keys, 0.0, p.strain)
                } else {
                    Ok(table.clone())
                };
                if let Err(e) = fitted.and_then(|fitted| (reg.build)(&fitted).map(drop)) {
                    let place = e
                        .key
                        .as_deref()
                        .map_or_else(|| loc.at(&[Key("analyzer"), Item(index)]), at);
                    let key = e.key.map(|k| format!(" (key {k})")).unwrap_or_default();
                    bail!("{place}: analyzer {name:?}{key}: {}", e.message);
                }
                AnalyzerKind::Builtin
            };
            analyzers.push(AnalyzerEntry { name, kind });
        }
        drop(loc);
        Ok(Self {
            text,
            run: raw.run,
            sim,
            analyzers,
            viewer: raw.viewer,
        })
    }

    /// The subscribers the simulator must wait for: (frames, observables).
    pub fn subscribers(&self) -> (usize, usize) {
        let count =
            |f: fn(&AnalyzerKind) -> bool| self.analyzers.iter().filter(|a| f(&a.kind)).count();
        (
            count(|k| match k {
                AnalyzerKind::Builtin => true,
                AnalyzerKind::External { frames, .. } => *frames,
            }),
            count(|k| match k {
                AnalyzerKind::Builtin => true,
                AnalyzerKind::External { observables, .. } => *observables,
            }),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> anyhow::Result<Launch> {
        Launch::parse(Path::new("t.toml"), text.into())
    }

    #[test]
    fn the_root_launch_file_is_valid() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch.toml");
        let l = Launch::load(&path).unwrap();
        assert!(l.analyzers.len() >= 6);
        assert_eq!(l.subscribers(), (l.analyzers.len(), l.analyzers.len()));
    }

    #[test]
    fn mistakes_name_the_line_and_key() {
        let e = parse("[sim]\nn = 100\nshear_rat = 1e-3\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.toml") && e.contains("line 3") && e.contains("shear_rat"),
            "{e}"
        );
        let e = parse("[sim]\nphi = \"dense\"\n").unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("phi"), "{e}");
        let e = parse("[sim]\nphi = 1.2\n").unwrap_err().to_string();
        assert!(e.contains("phi") && e.contains("t.toml"), "{e}");
        let e = parse("[[analyzer]]\nname = \"rheology\"\n\n[[analyzer]]\nname = \"velocity_field\"\nspacing = 0.5\nfit_kmax = \"big\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml:7") && e.contains("fit_kmax"), "{e}");
        let e = parse("[[analyzer]]\nname = \"rheology\"\nfrom = 0.5\nwhatever = 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml:4") && e.contains("whatever"), "{e}");
        let e = parse("[[analyzer]]\nname = \"nosuch\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.toml:2") && e.contains("nosuch") && e.contains("rheology"),
            "{e}"
        );
        let e = parse("[viewer]\nmode = \"fancy\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("fancy"), "{e}");
        let e = parse("[[analyzer]]\nname = \"x\"\ncommand = [\"/bin/true\"]\nframe = false\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml:4") && e.contains("frame"), "{e}");
    }

    #[test]
    fn value_errors_name_the_line() {
        let err = |text: &str| parse(text).unwrap_err().to_string();
        let e = err("[run]\nname = \"x\"\n\n[sim]\nn = 300\nshear_rate = -1\n");
        assert!(e.starts_with("t.toml:6: sim.shear_rate = -1: "), "{e}");
        let e = err("[sim]\nphi = 1.2\n");
        assert!(e.starts_with("t.toml:2: sim.phi = 1.2: "), "{e}");
        // A dotted key and an inline table are found too.
        let e = err("# comment\nsim.n = 300\nsim.phi = 0\n\n[run]\nname = \"x\"\n");
        assert!(e.starts_with("t.toml:3: sim.phi = 0: "), "{e}");
        let e = err("sim = { n = 300, threads = 0 }\n");
        assert!(e.starts_with("t.toml:1: sim.threads = 0: "), "{e}");
        // A default that does not fit the rest: the [sim] table's line.
        let e = err("[run]\nname = \"x\"\n\n[sim]\nshear_rate = 0\n");
        assert!(e.starts_with("t.toml:4: sim.steps = none: "), "{e}");
        // The [run] and [viewer] keys of their own tables, wherever those are.
        let e = err("[[analyzer]]\nname = \"rheology\"\n\n[run]\nname = \"a b\"\n");
        assert!(e.starts_with("t.toml:5: run.name = "), "{e}");
        let e = err("[viewer]\nmode = \"off\"\nmax_fps = -1\n");
        assert!(e.starts_with("t.toml:3: viewer.max_fps = -1: "), "{e}");
        // An analyzer's parameters: the line of the key its message names.
        let e = err(
            "[[analyzer]]\nname = \"rheology\"\n\n[[analyzer]]\nname = \"velocity_field\"\nmargin = 0.1\nspacing = -1\n",
        );
        assert!(
            e.starts_with("t.toml:7: analyzer \"velocity_field\" (key spacing): spacing = -1: "),
            "{e}"
        );
        let e = err("[[analyzer]]\nname = \"rheology\"\nfrom = 1.0\nto = 0.5\n");
        assert!(
            e.starts_with("t.toml:3: analyzer \"rheology\" (key from): "),
            "{e}"
        );
        let e = err(
            "[[analyzer]]\nname = \"dissipation\"\n\n[[analyzer]]\nname = \"velocity\"\nbins_per_decade = 0\n",
        );
        assert!(e.starts_with("t.toml:6: "), "{e}");
    }

    /// The first thing a newcomer tries, the default launch with its strain
    /// shortened, must start (the windows follow the run), and a window the
    /// run never reaches must be refused before it starts, at its line.
    #[test]
    fn analysis_windows_are_checked_against_the_run_s_strain() {
        let default = include_str!("../../launch.toml");
        let short = default.replace("strain = 1.5", "strain = 0.3");
        assert_ne!(short, default, "the default launch sets strain = 1.5");
        parse(&short).expect("the default launch at strain 0.3 starts");
        let e = parse("[sim]\nstrain = 0.3\n\n[[analyzer]]\nname = \"rheology\"\nfrom = 0.5\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(
                "t.toml:6: analyzer \"rheology\" (key from): from = 0.5: the run ends at strain 0.3"
            ),
            "{e}"
        );
        assert!(e.contains("leave the window's keys out"), "{e}");
        // An explicit end before the default start is an empty window.
        let e = parse("[sim]\nstrain = 0.3\n\n[[analyzer]]\nname = \"dissipation\"\nto = 0.05\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t.toml:6: analyzer \"dissipation\" (key to): to = 0.05: the window's start follows the run, from = 0.1"),
            "{e}"
        );
    }

    #[test]
    fn viewer_choices_are_enums_with_their_names() {
        let l = parse("[viewer]\nmode = \"save\"\ncolor_by = \"speed\"\n").unwrap();
        assert_eq!(
            (l.viewer.mode, l.viewer.color_by),
            (ViewerMode::Save, ColorBy::Speed)
        );
        let e = parse("[viewer]\nmode = \"off\"\ncolor_by = \"pink\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 3") && e.contains("pink") && e.contains("speed"),
            "{e}"
        );
    }

    #[test]
    fn external_analyzers_take_a_command_and_environment() {
        let l = parse("[[analyzer]]\nname = \"mine\"\ncommand = [\"python3\", \"mine.py\", \"--live\", \"{run_id}\"]\nenv = { A = \"1\" }\nframes = false\n").unwrap();
        match &l.analyzers[0].kind {
            AnalyzerKind::External {
                command,
                env,
                frames,
                observables,
            } => {
                assert_eq!(command[3], "{run_id}");
                assert_eq!(env["A"], "1");
                assert!(!frames && *observables);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(l.subscribers(), (0, 1));
    }
}
