//! An analyzer outside the built-in set, as a researcher would write one:
//! the coordination number `z = 2 contacts / N` and the largest overlap
//! against strain, with their steady-state means (z against the isostatic
//! value 4 tells how far above jamming the sheared packing sits). It is its own program, uses the same framework as
//! the built-in analyzers (so it gets the live and replay sources, the MCAP
//! and JSON outputs and the bus for viewers for free), and plugs into a
//! launch file as
//!
//! ```toml
//! [[analyzer]]
//! name = "contacts"
//! command = ["{bin_dir}/examples/contacts", "--live", "{run_id}", "--out", "{run_dir}"]
//! ```
//!
//! Run it by hand: `contacts --log runs/X/frames.mcap --out /tmp/f`.

use durian_analyzers::framework::params::{Documented, FROM, Key, STEADY_FROM};
use durian_analyzers::framework::{self, Analyzer, Emitter, ParamError};
use durian_analyzers::stats::{BlockMean, block_mean};
use durian_schema::v1::{Observables, RunInfo};
use serde::{Deserialize, Serialize};

/// Its parameters (`--param from=0.5`, or keys of its `[[analyzer]]` entry).
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
struct Parameters {
    /// Records from this strain on make the steady-state means.
    from: f64,
    /// Every how many records one series point is emitted.
    every: u64,
}

impl Default for Parameters {
    fn default() -> Self {
        Self {
            from: STEADY_FROM,
            every: 10,
        }
    }
}

/// What each key means. `FROM` is the framework's window start: left out,
/// it follows the run (a third into it), as the built-in analyzers' does.
impl Documented for Parameters {
    const KEYS: &'static [Key] = &[
        FROM,
        Key::new(
            "every",
            "",
            "one series point per this many observables records",
        ),
    ];
}

/// contacts.json (beside the framework's keys).
#[derive(Serialize, Deserialize)]
struct Summary {
    from: f64,
    /// None with fewer than 16 records in the steady state.
    z: Option<BlockMean>,
    max_overlap: Option<BlockMean>,
}

struct Contacts {
    from: f64,
    n: f64,
    z: Vec<f64>,
    overlap: Vec<f64>,
    every: u64,
    seen: u64,
}

impl Analyzer for Contacts {
    const NAME: &'static str = "contacts";
    type Parameters = Parameters;
    type Summary = Summary;

    fn new(p: Parameters) -> Result<Self, ParamError> {
        Ok(Contacts {
            from: p.from,
            n: 1.0,
            z: Vec::new(),
            overlap: Vec::new(),
            every: p.every.max(1),
            seen: 0,
        })
    }

    fn start(&mut self, run: &RunInfo) {
        self.n = run.n as f64;
    }

    fn observables(&mut self, o: &Observables, out: &mut Emitter) {
        let z = 2.0 * o.contacts as f64 / self.n;
        if self.seen.is_multiple_of(self.every) {
            out.point("z", o.strain, z, ("strain", "z"));
            out.point(
                "max_overlap",
                o.strain,
                o.max_overlap,
                ("strain", "max overlap"),
            );
        }
        self.seen += 1;
        if o.strain >= self.from {
            self.z.push(z);
            self.overlap.push(o.max_overlap);
        }
    }

    fn report(&mut self, out: &mut Emitter) {
        if self.z.len() >= 16 {
            let (z, d) = (block_mean(&self.z), block_mean(&self.overlap));
            out.scalar("steady/z", z.mean, z.error, "z");
            out.scalar("steady/max_overlap", d.mean, d.error, "max overlap");
        }
    }

    fn summary(&self) -> Summary {
        let stat = |v: &[f64]| (v.len() >= 16).then(|| block_mean(v));
        Summary {
            from: self.from,
            z: stat(&self.z),
            max_overlap: stat(&self.overlap),
        }
    }
}

fn main() -> std::process::ExitCode {
    framework::main::<Contacts>()
}
