//! `launch.toml`: the process graph of one pipeline. `[run]` names the run
//! and its output folder, `[sim]` is the simulator's table (see
//! `durian_sim::params`), each `[[analyzer]]` is a built-in analyzer by name
//! with its parameters or any executable (`command`, `env`), and `[viewer]`
//! says how results are shown. Every mistake is reported with the file,
//! line and key.

use anyhow::{Context, anyhow, bail};
use durian_sim::params::SimParams;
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
    analyzer: Vec<toml::Spanned<toml::Table>>,
    #[serde(default)]
    viewer: ViewerTable,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunTable {
    pub name: String,
    /// Each launch makes `<output_dir>/<name>-<timestamp>/`.
    pub output_dir: PathBuf,
}

impl Default for RunTable {
    fn default() -> Self {
        Self {
            name: "run".into(),
            output_dir: "runs".into(),
        }
    }
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ViewerMode {
    /// Connect to a running viewer, else spawn one if `rerun` and a display
    /// exist, else only save the `.rrd`.
    Auto,
    /// Stream to a running viewer over gRPC (`url`).
    Connect,
    /// Start `rerun --serve-web` on loopback and stream to it.
    Serve,
    /// Only record `view.rrd` in the run directory.
    Save,
    /// No viewer process.
    Off,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewerTable {
    pub mode: ViewerMode,
    /// The viewer's gRPC address for `connect`.
    pub url: String,
    /// The particle quantity that sets the colour: vx, vy, speed, radius.
    pub color_by: String,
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
            color_by: "vy".into(),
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
    /// A registered analyzer with its parameters.
    Builtin { params: toml::Table },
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
    pub sim: SimParams,
    pub analyzers: Vec<AnalyzerEntry>,
    pub viewer: ViewerTable,
}

/// The 1-based line of byte offset `at`.
fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())].matches('\n').count() + 1
}

/// The line of `key = ...` in the table that starts at `span` (up to the
/// next table header), else the table's first line.
fn key_line(text: &str, span: &std::ops::Range<usize>, key: &str) -> usize {
    let rest = &text[span.start.min(text.len())..];
    let first = rest.find('\n').map_or(rest.len(), |i| i + 1);
    let end = rest[first..]
        .find("\n[")
        .map_or(rest.len(), |i| first + i + 1)
        .max(span.end.saturating_sub(span.start).min(rest.len()));
    let body = &rest[..end];
    let mut offset = span.start;
    for l in body.split_inclusive('\n') {
        let t = l.trim_start();
        if let Some(rest) = t.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            return line_of(text, offset);
        }
        offset += l.len();
    }
    line_of(text, span.start)
}

impl Launch {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("launch file {}", path.display()))?;
        Self::parse(path, text)
    }

    pub fn parse(path: &Path, text: String) -> anyhow::Result<Self> {
        let file = path.display();
        // toml's messages carry the line, column and key already.
        let raw: Raw = toml::from_str(&text).map_err(|e| anyhow!("{file}: {e}"))?;
        raw.sim
            .clone()
            .resolve()
            .map_err(|e| anyhow!("{file}: [sim]: {e}"))?;
        if raw.run.name.is_empty() || raw.run.name.contains(['/', ' ']) {
            bail!(
                "{file}:{}: run.name = {:?}: a run name needs no '/' or spaces",
                key_line(&text, &(0..text.len()), "name"),
                raw.run.name
            );
        }
        let v = &raw.viewer;
        if !["vx", "vy", "speed", "radius"].contains(&v.color_by.as_str()) {
            bail!(
                "{file}:{}: viewer.color_by = {:?}: expected vx, vy, speed or radius",
                key_line(&text, &(0..text.len()), "color_by"),
                v.color_by
            );
        }
        if v.max_fps.is_nan() || v.max_fps <= 0.0 {
            bail!(
                "{file}:{}: viewer.max_fps = {}: must be positive",
                key_line(&text, &(0..text.len()), "max_fps"),
                v.max_fps
            );
        }
        if v.preview_every == 0 {
            bail!(
                "{file}:{}: viewer.preview_every = 0: must be at least 1",
                key_line(&text, &(0..text.len()), "preview_every")
            );
        }
        let mut analyzers = Vec::new();
        for entry in &raw.analyzer {
            let span = entry.span();
            let mut table = entry.get_ref().clone();
            let line = line_of(&text, span.start);
            let at = |key: &str| key_line(&text, &span, key);
            let name = match table.remove("name") {
                Some(toml::Value::String(s)) => s,
                Some(other) => bail!(
                    "{file}:{}: analyzer name = {other}: expected a string",
                    at("name")
                ),
                None => bail!("{file}:{line}: an [[analyzer]] entry needs a name"),
            };
            if analyzers.iter().any(|a: &AnalyzerEntry| a.name == name) {
                bail!(
                    "{file}:{}: analyzer {name:?} is listed twice (results are named after it)",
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
                                "{file}:{}: analyzer {name:?}: command must be an array of strings",
                                at("command")
                            )
                        })?,
                    _ => bail!(
                        "{file}:{}: analyzer {name:?}: command must be a non-empty array of strings",
                        at("command")
                    ),
                };
                let env = match table.remove("env") {
                    None => BTreeMap::new(),
                    Some(toml::Value::Table(t)) => t
                        .into_iter()
                        .map(|(k, v)| match v {
                            toml::Value::String(s) => Ok((k, s)),
                            other => Err(anyhow!("{file}:{}: analyzer {name:?}: env.{k} = {other}: expected a string", at(&k))),
                        })
                        .collect::<Result<_, _>>()?,
                    Some(other) => bail!("{file}:{}: analyzer {name:?}: env = {other}: expected a table", at("env")),
                };
                let mut flag = |key: &str| match table.remove(key) {
                    None => Ok(true),
                    Some(toml::Value::Boolean(b)) => Ok(b),
                    Some(other) => Err(anyhow!(
                        "{file}:{}: analyzer {name:?}: {key} = {other}: expected true or false",
                        at(key)
                    )),
                };
                let frames = flag("frames")?;
                let observables = flag("observables")?;
                if let Some(k) = table.keys().next() {
                    bail!(
                        "{file}:{}: analyzer {name:?}: unknown key {k:?} for an external analyzer (known: name, command, env, frames, observables)",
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
                        "{file}:{}: no built-in analyzer {name:?} (known: {}; or give a command for an external one)",
                        at("name"),
                        known.join(", ")
                    )
                })?;
                // Building it checks the parameters now, not mid-run.
                if let Err(e) = (reg.build)(&table) {
                    let key = table
                        .keys()
                        .find(|k| e.contains(&format!("{k:?}")) || e.starts_with(&format!("{k} ")))
                        .cloned();
                    let line = key.as_deref().map_or(line, &at);
                    let key = key.map(|k| format!(" (key {k})")).unwrap_or_default();
                    bail!("{file}:{line}: analyzer {name:?}{key}: {e}");
                }
                AnalyzerKind::Builtin { params: table }
            };
            analyzers.push(AnalyzerEntry { name, kind });
        }
        Ok(Self {
            text,
            run: raw.run,
            sim: raw.sim,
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
                AnalyzerKind::Builtin { .. } => true,
                AnalyzerKind::External { frames, .. } => *frames,
            }),
            count(|k| match k {
                AnalyzerKind::Builtin { .. } => true,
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
