//! Launch files and sweep files fuzzed (seeded cases, see
//! `durian_schema::testing::fuzz` for `DURIAN_FUZZ_SCALE` and the rest):
//! real files mutated line by line (values replaced by huge, negative,
//! NaN, infinite, empty or wrongly typed ones; keys renamed or misspelt;
//! lines cut, doubled, swapped; table headers added) and character by
//! character, and random text. No parse may panic or hang, and every error
//! starts with the file and, where what it is about is in the file, the
//! line: `file:LINE: ...`.

use durian_schema::rng::Rng;
use durian_schema::testing::fuzz::{self, Outcome, Tally, below};
use std::path::{Path, PathBuf};

const VALUES: &[&str] = &[
    "0",
    "-0.0",
    "1",
    "-1",
    "2",
    "7",
    "1e-3",
    "1e-300",
    "5e-324",
    "1e300",
    "-1e300",
    "1.7976931348623157e308",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "18446744073709551615",
    "0x7fffffffffffffff",
    "true",
    "false",
    "\"\"",
    "\"mean\"",
    "\"pair\"",
    "\"a b/c\"",
    "\"🙂\"",
    "\"\\u0000\"",
    "[]",
    "[[]]",
    "[1, 2, 3]",
    "[1e-3, 0]",
    "[-1]",
    "[nan]",
    "[1e300, 1e-300]",
    "[\"mean\", \"pair\", \"drag\"]",
    "[1, \"x\"]",
    "{}",
    "{ a = 1 }",
    "{ pair = [1e-3] }",
    "1979-05-27T07:32:00Z",
    "'''multi\nline'''",
];

const KEYS: &[&str] = &[
    "n",
    "l",
    "phi",
    "drag",
    "contact",
    "k",
    "b",
    "mass",
    "dt",
    "integrator",
    "step_tolerance",
    "step_norm",
    "shear_rate",
    "strain",
    "steps",
    "seed",
    "threads",
    "frame_strain",
    "frame_interval",
    "observable_interval",
    "skin",
    "checkpoint_strain",
    "regularization",
    "tolerance",
    "relax_tolerance",
    "radius_small",
    "radius_large",
    "fraction_large",
    "packing",
    "compression",
    "run_id",
    "name",
    "output_dir",
    "command",
    "env",
    "frames",
    "observables",
    "from",
    "to",
    "every",
    "bins_per_decade",
    "plateau_from",
    "max_window",
    "windows",
    "stride",
    "spacing",
    "margin",
    "fit_kmin",
    "fit_kmax",
    "mode",
    "url",
    "color_by",
    "max_fps",
    "preview_every",
    "show",
    "rates",
    "rates_by_drag",
    "sizes",
    "drags",
    "seeds",
    "jobs",
    "slurm_time",
    "slurm_cpus",
    "slurm_mem",
    "slurm_partition",
    "strian",
    "sim.n",
    "sweep.rates",
    "\"quoted key\"",
    "a.b.c",
];

const HEADERS: &[&str] = &[
    "[sim]",
    "[run]",
    "[viewer]",
    "[[analyzer]]",
    "[sweep]",
    "[sweep.strain]",
    "[sweep.rates_by_drag]",
    "[sim.x]",
    "[[sim]]",
    "[[sweep]]",
    "[analyzer]",
    "[[analyzer.env]]",
    "[ nested . \"table\" ]",
];

const CHARS: &[char] = &[
    '[', ']', '{', '}', '=', ',', '"', '\'', '#', '\n', '.', '0', '9', '-', '+', 'e', 'x', ' ',
    '\t', '\\', 'é', '🙂', '\u{0}', '\r',
];

fn pick<'a>(rng: &mut Rng, from: &[&'a str]) -> &'a str {
    from[below(rng, from.len())]
}

/// One mutation of a TOML text, described in `what`.
fn mutate(rng: &mut Rng, text: &mut String, what: &mut Vec<String>) {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let n = lines.len().max(1);
    let i = below(rng, n);
    match below(rng, 10) {
        0 | 1 => {
            let v = pick(rng, VALUES);
            if let Some(line) = lines.get_mut(i)
                && let Some((k, _)) = line.split_once('=')
            {
                *line = format!("{k}= {v}");
                what.push(format!("line {}: value {v}", i + 1));
            }
        }
        2 => {
            let k = pick(rng, KEYS);
            if let Some(line) = lines.get_mut(i)
                && let Some((_, v)) = line.split_once('=')
            {
                *line = format!("{k} ={v}");
                what.push(format!("line {}: key {k}", i + 1));
            }
        }
        3 => {
            let (k, v) = (pick(rng, KEYS), pick(rng, VALUES));
            lines.insert(i.min(lines.len()), format!("{k} = {v}"));
            what.push(format!("line {}: {k} = {v} inserted", i + 1));
        }
        4 => {
            let h = pick(rng, HEADERS);
            lines.insert(i.min(lines.len()), h.to_owned());
            what.push(format!("line {}: {h} inserted", i + 1));
        }
        5 => {
            if i < lines.len() {
                match below(rng, 3) {
                    0 => {
                        lines.remove(i);
                        what.push(format!("line {} removed", i + 1));
                    }
                    1 => {
                        let l = lines[i].clone();
                        lines.insert(i, l);
                        what.push(format!("line {} doubled", i + 1));
                    }
                    _ => {
                        let j = below(rng, lines.len());
                        lines.swap(i, j);
                        what.push(format!("lines {} and {} swapped", i + 1, j + 1));
                    }
                }
            }
        }
        6 | 7 => {
            // A character inserted, removed or replaced.
            let mut chars: Vec<char> = lines.join("\n").chars().collect();
            let at = below(rng, chars.len() + 1);
            let c = CHARS[below(rng, CHARS.len())];
            match below(rng, 3) {
                0 => chars.insert(at, c),
                1 if at < chars.len() => {
                    chars.remove(at);
                }
                _ if at < chars.len() => chars[at] = c,
                _ => chars.push(c),
            }
            what.push(format!("character {at}: {c:?}"));
            *text = chars.into_iter().collect();
            return;
        }
        8 => {
            let chars: Vec<char> = lines.join("\n").chars().collect();
            let at = below(rng, chars.len() + 1);
            what.push(format!("cut at character {at}"));
            *text = chars[..at].iter().collect();
            return;
        }
        _ => {
            // Random text of the file's tokens.
            let words = 1 + below(rng, 40);
            let mut t = String::new();
            for _ in 0..words {
                let w = match below(rng, 4) {
                    0 => pick(rng, KEYS),
                    1 => pick(rng, VALUES),
                    2 => pick(rng, HEADERS),
                    _ => ["=", "\n", " ", ",", "."][below(rng, 5)],
                };
                t.push_str(w);
                t.push(if below(rng, 3) == 0 { '\n' } else { ' ' });
            }
            what.push(format!("{words} random tokens"));
            *text = t;
            return;
        }
    }
    *text = lines.join("\n");
    text.push('\n');
}

/// `Some` unless `message` starts with `file:` (and `file:LINE:` where it
/// names a key or value of the file). An error about something the file
/// lacks (no `[sweep]` table, a missing key) has no line to name; those are
/// returned in `lineless` for the test to list.
fn named(message: &str, file: &str, lineless: &mut Vec<String>) -> Option<String> {
    let Some(rest) = message.strip_prefix(file).and_then(|r| r.strip_prefix(':')) else {
        return Some(format!("the error does not start with {file}: {message}"));
    };
    let digits = rest.chars().take_while(char::is_ascii_digit).count();
    if digits == 0 || !rest[digits..].starts_with(':') {
        lineless.push(message.lines().next().unwrap_or_default().to_owned());
    }
    None
}

/// Fuzzes `parse` (which reads the file `path`, or is handed its text) on
/// mutations of `seeds`: `ci` cases times the scale. Errors that name no
/// line must be among `absent`, the ones that can have none.
pub fn fuzz_toml(
    target: &'static str,
    ci: u64,
    seeds: Vec<(String, String)>,
    absent: &'static [&'static str],
    parse: fn(&Path, String) -> anyhow::Result<()>,
) {
    let dir = std::env::temp_dir().join(format!("durian-fuzz-{target}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut tally = Tally::new(&std::env::temp_dir().join("durian-fuzz-failures"));
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    for index in fuzz::cases(target, ci) {
        let mut rng = fuzz::rng(target, index);
        let (name, seed) = &seeds[below(&mut rng, seeds.len())];
        let mut text = seed.clone();
        let mut what = vec![name.clone()];
        for _ in 0..1 + below(&mut rng, 4) {
            mutate(&mut rng, &mut text, &mut what);
        }
        let path: PathBuf = dir.join(format!("{target}-{}.toml", index % 4));
        let bytes = text.clone().into_bytes();
        let tx = tx.clone();
        fuzz::run_case(
            &mut tally,
            target,
            index,
            &what.join("; "),
            (&bytes, "toml"),
            move || {
                let mut lineless = Vec::new();
                let file = path.display().to_string();
                let fault = match parse(&path, text) {
                    Ok(()) => None,
                    Err(e) => named(&format!("{e:#}"), &file, &mut lineless),
                };
                for l in lineless {
                    let _ = tx.send(l.replace(&file, "FILE"));
                }
                Outcome::fault(fault)
            },
        );
    }
    drop(tx);
    let mut lineless: Vec<String> = rx.into_iter().collect();
    lineless.sort();
    lineless.dedup();
    let unexplained: Vec<&String> = lineless
        .iter()
        .filter(|l| !absent.iter().any(|a| l.contains(a)))
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    if !unexplained.is_empty() {
        tally.failures.push(format!(
            "errors that name no line:\n  {}",
            unexplained
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join("\n  ")
        ));
    }
    tally.finish(target);
}

fn repo_file(name: &str) -> (String, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(name);
    (name.into(), std::fs::read_to_string(path).unwrap())
}

/// Launch files: the repository's, and small ones with every kind of table.
pub fn launch_seeds() -> Vec<(String, String)> {
    vec![
        repo_file("launch.toml"),
        (
            "small".into(),
            "[run]\nname = \"x\"\noutput_dir = \"runs\"\n\n[sim]\nn = 300\nshear_rate = 1e-2\nstrain = 0.1\ndrag = \"pair\"\nmass = 0.1\n\n[[analyzer]]\nname = \"rheology\"\nfrom = 0.05\nto = 0.1\n\n[[analyzer]]\nname = \"diffusion\"\nwindows = [0.01, 0.1]\nmax_window = 0.5\n\n[viewer]\nmode = \"off\"\nmax_fps = 5\nshow = [\"rheology\"]\n".into(),
        ),
        (
            "external".into(),
            "sim = { n = 100, l = 10.0 }\nviewer.mode = \"save\"\n\n[[analyzer]]\nname = \"mine\"\ncommand = [\"python3\", \"mine.py\", \"{run_id}\"]\nenv = { A = \"1\", B = \"{log}\" }\nframes = false\n\n[[analyzer]]\nname = \"velocity_field\"\nspacing = 0.5\nfit_kmin = 0.5\nfit_kmax = 2.5\n\n[[analyzer]]\nname = \"displacement_field\"\nwindows = [0.001, 0.01]\nstride = 2\n".into(),
        ),
        (
            "rkc".into(),
            "[sim]\nintegrator = \"rkc\"\nshear_rate = 1e-5\nstep_tolerance = 1e-3\nframe_strain = 1e-2\ncheckpoint_strain = 0.2\ncompression = \"lz4\"\n\n[[analyzer]]\nname = \"vacf\"\nmax_window = 0.2\n\n[[analyzer]]\nname = \"dissipation\"\nbins_per_decade = 20\n\n[[analyzer]]\nname = \"velocity\"\n".into(),
        ),
    ]
}

/// What a launch file's errors may leave without a line: none so far.
pub const LAUNCH_ABSENT: &[&str] = &[];

#[test]
fn fuzz_launch_files() {
    fuzz_toml(
        "launch-files",
        150_000,
        launch_seeds(),
        LAUNCH_ABSENT,
        |path, text| crate::launch_file::Launch::parse(path, text).map(|_| ()),
    );
}

/// Found by `DURIAN_FUZZ_SCALE=10 DURIAN_FUZZ_SEED=1`: an analyzer's
/// histogram was allocated whole from the file's number (24 decades x
/// 2^32 bins per decade, 824 GB) before anything checked it.
#[test]
fn a_huge_bin_count_is_refused_not_allocated() {
    let dir = std::env::temp_dir().join(format!("durian-bins-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("launch.toml");
    for name in ["velocity", "dissipation"] {
        let text = format!("[[analyzer]]\nname = \"{name}\"\nbins_per_decade = 4294967296\n");
        let e = crate::launch_file::Launch::parse(&path, text)
            .err()
            .unwrap_or_else(|| panic!("{name}: accepted"))
            .to_string();
        assert!(
            e.contains("launch.toml:3") && e.contains("bins_per_decade = 4294967296"),
            "{e}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
