//! `durian sim`: one simulation into a run directory.

use crate::launch_file::{At, Locator};
use crate::sim_status::SimStatus;
use anyhow::{Context, bail};
use clap::Args;
use durian_schema::bus::{BusPublisher, PublishOptions};
use durian_schema::choices::{Drag, Integrator};
use durian_schema::mcap_log::Compression;
use durian_schema::v1::EndReason;
use durian_sim::contacts::ContactLaw;
use durian_sim::params::Resolved;
use durian_sim::rkc::ErrorNorm;
use durian_sim::run::{BusSink, Control};
use durian_sim::terminal_numbers::{num, rate, strain};
use durian_sim::{SimParams, Simulation, run_dir};
use std::path::{Path, PathBuf};

#[derive(Args, Debug, Default)]
pub struct SimArgs {
    /// A launch file whose [sim] table gives the parameters (flags override it).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue the killed run in this directory from its last checkpoint.
    #[arg(long, conflicts_with = "config")]
    pub resume: Option<PathBuf>,
    /// Run directory (the log is DIR/frames.mcap); default runs/<run id>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Number of disks (give --n or --l) [default: 1240]
    #[arg(long)]
    pub n: Option<u64>,
    /// Side of the square cell, in small-disk diameters (give --n or --l; n follows from --phi)
    #[arg(long)]
    pub l: Option<f64>,
    /// Packing fraction [default: 0.9]
    #[arg(long)]
    pub phi: Option<f64>,
    /// Shear rate gdot, in 1/tau_D (tau_D = b/k) [default: 1e-3]
    #[arg(long)]
    pub shear_rate: Option<f64>,
    /// Strain to apply (from the packing's strain) [default: 1.5]
    #[arg(long)]
    pub strain: Option<f64>,
    /// Drag law [default: mean]
    #[arg(long)]
    pub drag: Option<Drag>,
    /// Contact law, with delta = r / (R_i + R_j) - 1 and U in units of k [default: harmonic]
    #[arg(long)]
    pub contact: Option<ContactLaw>,
    /// Time step (tau_D); with rkc the interval between samples [default: 0.1 mean
    /// drag, 0.05 pair drag, smaller above gdot 1e-3; rkc: 1e-4/gdot, at least 0.1
    /// (mean) or 1 (pair, at most a frame)]
    #[arg(long)]
    pub dt: Option<f64>,
    /// Integrator [default: heun (mean drag), rkc (massless pair drag); pair drag takes euler or rkc, with mass its own semi-implicit scheme]
    #[arg(long)]
    pub integrator: Option<Integrator>,
    /// rkc: largest local error of one step in any particle's non-affine displacement (diameters) [default: 1e-3]
    #[arg(long)]
    pub step_tolerance: Option<f64>,
    /// rkc: how the particles' errors are held to the step tolerance: the largest, or their root mean square [default: max]
    #[arg(long)]
    pub step_norm: Option<ErrorNorm>,
    /// Pair drag: disk mass, in units of b tau_D (0: massless) [default: 0]
    #[arg(long)]
    pub mass: Option<f64>,
    /// Seed of the random initial placement [default: 1]
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads; results do not depend on it [default: one per 2500 disks, at most the cores]
    #[arg(long)]
    pub threads: Option<usize>,
    /// Strain between frames [default: 1e-3]
    #[arg(long)]
    pub frame_strain: Option<f64>,
    /// Steps (rkc: samples) between observables [default: 1]
    #[arg(long)]
    pub observable_interval: Option<u64>,
    /// Strain between checkpoints, 0 for none [default: 0.1]
    #[arg(long)]
    pub checkpoint_strain: Option<f64>,
    /// Number of steps instead of a target strain (required without shear)
    #[arg(long)]
    pub steps: Option<u64>,
    /// Log compression [default: zstd]
    #[arg(long, value_enum)]
    pub compression: Option<Compression>,
    /// Run id, also the stem of its bus services [default: <drag>-n<N>-g<gdot>-s<seed>-<start ms>]
    #[arg(long)]
    pub run_id: Option<String>,
    /// Start from this packing (a durian log's last frame, or a checkpoint).
    #[arg(long)]
    pub packing: Option<PathBuf>,
    /// Publish the run on the iceoryx2 bus (frames, observables, preview).
    #[arg(long)]
    pub publish: bool,
    /// With --publish: wait for this many frame subscribers before the shear starts.
    #[arg(long, default_value_t = 0)]
    pub wait_subscribers: usize,
    /// ... and for this many subscribers on the observables (readers that
    /// take no frames, e.g. a Python plug-in).
    #[arg(long, default_value_t = 0)]
    pub wait_observables: usize,
    /// ... and for this many preview subscribers (a viewer).
    #[arg(long, default_value_t = 0)]
    pub wait_preview: usize,
    /// With --publish: how long a send waits for a full subscriber before
    /// dropping its copy (seconds).
    #[arg(long, default_value_t = 1.0)]
    pub wait_limit: f64,
    /// With --publish: every how many frames one goes to the preview feed.
    #[arg(long, default_value_t = 10)]
    pub preview_every: u64,
    /// Do not record the log (live-only runs and benchmarks): nothing is kept.
    #[arg(long)]
    pub no_log: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

/// The `[sim]` table of a launch file and the file's text; unknown keys
/// and wrong types are errors naming the file, line and key.
pub fn params_from_file(path: &Path) -> anyhow::Result<(SimParams, String)> {
    #[derive(serde::Deserialize)]
    struct Launch {
        #[serde(default)]
        sim: SimParams,
        // The other tables belong to `durian launch`.
        #[serde(flatten)]
        _other: toml::Table,
    }
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let launch: Launch = toml::from_str(&text).map_err(|e| Locator::new(path, &text).syntax(&e))?;
    Ok((launch.sim, text))
}

impl SimArgs {
    /// The parameters (the `--config` file's, then the flags), checked: a
    /// value from the file that cannot be used is an error naming its line.
    /// The one place `durian sim` resolves them: the run is made from the
    /// result.
    pub fn resolve(&self) -> anyhow::Result<Resolved> {
        let (mut p, text) = match &self.config {
            Some(path) => {
                let (p, text) = params_from_file(path)?;
                (p, Some(text))
            }
            None => (SimParams::default(), None),
        };
        // The keys the flags set (their errors are the flags', not the file's).
        let mut flags: Vec<&str> = Vec::new();
        macro_rules! set {
            ($($f:ident),*) => {$( if let Some(v) = &self.$f { p.$f = v.clone(); flags.push(stringify!($f)); } )*};
        }
        macro_rules! set_opt {
            ($($f:ident),*) => {$( if let Some(v) = &self.$f { p.$f = Some(v.clone()); flags.push(stringify!($f)); } )*};
        }
        set!(
            phi,
            shear_rate,
            strain,
            drag,
            contact,
            mass,
            seed,
            frame_strain,
            observable_interval,
            checkpoint_strain,
            step_tolerance,
            step_norm,
            compression
        );
        set_opt!(dt, integrator, threads, steps, run_id, packing);
        if self.n.is_some() || self.l.is_some() {
            p.n = self.n;
            p.l = self.l;
            flags.extend(["n", "l"]);
        }
        match (p.resolve(), &self.config, &text) {
            (Ok(r), ..) => Ok(r),
            (Err(e), Some(path), Some(text)) if !flags.contains(&e.key) => {
                let loc = Locator::new(path, text);
                bail!("{}: {e}", loc.at(&[At::Key("sim"), At::Key(e.key)]))
            }
            (Err(e), ..) => Err(e.into()),
        }
    }
}

/// `dir` made (if need be) and written to once, or an error that says so
/// before anything runs.
fn check_writable(dir: &Path) -> anyhow::Result<()> {
    let cannot = |e: std::io::Error| {
        anyhow::anyhow!(
            "{}: cannot write the run there ({e}); nothing was run: give --out a folder you can write",
            dir.display()
        )
    };
    std::fs::create_dir_all(dir).map_err(cannot)?;
    let probe = dir.join(format!(".durian-write-check-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(cannot)?;
    std::fs::remove_file(&probe).map_err(cannot)
}

/// Whether `e` is the OS's "no room" (a full disk, a quota, a file size
/// limit) in writing the log or a checkpoint: then a resume, once there is
/// room, completes the run. Other errors (a damaged log or checkpoint read
/// on resume) are not helped by room.
fn no_room(e: &durian_sim::run::RunError) -> bool {
    use durian_schema::mcap_log::LogError;
    use durian_sim::run::RunError;
    use std::io::ErrorKind::{FileTooLarge, QuotaExceeded, StorageFull};
    let kind = match e {
        RunError::Sink(s) => s.downcast_ref::<LogError>().and_then(LogError::io_kind),
        RunError::Log(l) => l.io_kind(),
        RunError::Checkpoint(c) => c.io_kind(),
        _ => None,
    };
    matches!(kind, Some(StorageFull | FileTooLarge | QuotaExceeded))
}

/// A run that had no room for its output, with what is kept and what to
/// do: its log is complete up to its last closed chunk, and its checkpoint
/// continues the run.
fn output_failed(e: durian_sim::run::RunError, dir: &Path) -> anyhow::Error {
    if !no_room(&e) {
        return e.into();
    }
    let checkpoint = dir.join(run_dir::CHECKPOINT);
    let todo = if checkpoint.is_file() {
        format!(
            "the log is kept up to its last complete chunk and {} holds the latest checkpoint: \
             once there is room, `durian sim --resume {}` continues the run from it \
             (a launched run: `durian launch --resume --run-dir {}`)",
            checkpoint.display(),
            dir.display(),
            dir.display()
        )
    } else {
        format!(
            "no checkpoint was written yet (the first comes at checkpoint_strain): \
             once there is room, run it again (the log in {} is kept up to its last complete chunk)",
            dir.display()
        )
    };
    anyhow::anyhow!("{e}; {todo}")
}

pub fn run(args: &SimArgs) -> anyhow::Result<()> {
    let stop = || iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    let mut control = Control {
        stop: &stop,
        // The progress line is drawn from the observables: `SimStatus`.
        checkpoint: None,
    };
    let bus = |run_id: &str, n: usize| -> anyhow::Result<Option<BusSink>> {
        if !args.publish {
            return Ok(None);
        }
        let options = PublishOptions {
            wait_limit: std::time::Duration::from_secs_f64(args.wait_limit),
            preview_every: args.preview_every,
        };
        Ok(Some(BusSink {
            publisher: BusPublisher::new(run_id, n, options)?,
            wait_for: durian_schema::bus::Awaited {
                frames: args.wait_subscribers,
                observables: args.wait_observables,
                preview: args.wait_preview,
            },
            wait_timeout: std::time::Duration::from_secs(60),
        }))
    };
    let (outcome, dir) = if let Some(dir) = &args.resume {
        eprintln!("durian: resuming {}", dir.display());
        let info = durian_schema::mcap_log::LogReader::open(dir.join(run_dir::LOG))?
            .run_info()?
            .clone();
        let mut sink = bus(&info.run_id, info.n as usize)?;
        let mut status = (!args.quiet).then(|| SimStatus::new(&info, None));
        let mut extra: Vec<&mut dyn durian_sim::Sink> = status
            .iter_mut()
            .map(|s| s as &mut dyn durian_sim::Sink)
            .chain(sink.iter_mut().map(|s| s as &mut dyn durian_sim::Sink))
            .collect();
        (
            run_dir::resume(dir, &mut control, &mut extra).map_err(|e| output_failed(e, dir))?,
            Some(dir.clone()),
        )
    } else {
        let resolved = args.resolve()?;
        let params = &resolved.params;
        // A folder that cannot be written is found now, not after minutes
        // of relaxing a large packing.
        if !args.no_log {
            check_writable(args.out.as_deref().unwrap_or(Path::new("runs")))?;
        }
        if !args.quiet {
            // With adaptive steps the loop's step is a sample, not a step.
            let (step, steps) = if resolved.adaptive() {
                (
                    format!(
                        "{}: adaptive steps, tolerance {}, a sample every dt = {}",
                        resolved.integrator,
                        num(params.step_tolerance),
                        num(resolved.dt)
                    ),
                    "samples",
                )
            } else {
                (format!("dt={}", num(resolved.dt)), "steps")
            };
            eprintln!(
                "durian: N={} L={} phi={} {:?} drag, gdot={}, {step}, {} {steps}, frames every {} {steps}; relaxing the packing...",
                resolved.n,
                num(resolved.l),
                num(params.phi),
                params.drag,
                rate(params.shear_rate),
                resolved.steps,
                resolved.frame_interval
            );
        }
        let mut sim = Simulation::prepare_resolved(resolved)?;
        let dir = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(&sim.info.run_id));
        if !args.quiet {
            let writing = if args.no_log {
                "no log (--no-log)".to_string()
            } else {
                format!("writing {}", dir.join(run_dir::LOG).display())
            };
            eprintln!("durian: {}; {writing}", sim.info.packing);
        }
        let mut sink = bus(&sim.info.run_id, sim.sys.n())?;
        if sink.is_some() && !args.quiet {
            eprintln!("durian: publishing run {} on the bus", sim.info.run_id);
        }
        let mut status = (!args.quiet).then(|| SimStatus::new(&sim.info, Some(sim.res.steps)));
        let mut extra: Vec<&mut dyn durian_sim::Sink> = status
            .iter_mut()
            .map(|s| s as &mut dyn durian_sim::Sink)
            .chain(sink.iter_mut().map(|s| s as &mut dyn durian_sim::Sink))
            .collect();
        let outcome = if args.no_log {
            let mut tee = durian_sim::run::Tee {
                first: &mut durian_sim::run::Discard,
                rest: &mut extra,
            };
            sim.run(&mut tee, &control)?
        } else {
            run_dir::start(&mut sim, &dir, &mut control, &mut extra)
                .map_err(|e| output_failed(e, &dir))?
        };
        (outcome, (!args.no_log).then_some(dir))
    };
    let end = &outcome.end;
    let log = match &dir {
        Some(dir) => format!("log {}", dir.join(run_dir::LOG).display()),
        None => "no log".to_string(),
    };
    eprintln!(
        "durian: {} at strain {} (step {}), {} steps in {:.1} s = {} particle-steps/s; {log}",
        end.reason_text(),
        strain(end.strain),
        end.step,
        outcome.steps,
        outcome.wall.as_secs_f64(),
        num(outcome.rate),
    );
    if let Some(st) = &outcome.step_stats {
        let time = end.time.max(f64::MIN_POSITIVE);
        // Pair drag solves for its velocities at every stage; mean drag has none.
        let (solves, fixed) = if st.velocity_solves > 0 {
            (
                format!(", {} velocity solves", st.velocity_solves),
                "fixed-step Euler at dt = 0.05: 20",
            )
        } else {
            (String::new(), "fixed-step Heun at dt = 0.1: 20")
        };
        eprintln!(
            "durian: rkc: {} steps ({} refused), dt {} .. {}, {} force evaluations{solves} ({} per unit time; {fixed})",
            st.taken,
            st.rejected,
            num(st.dt_min),
            num(st.dt_max),
            st.force_evaluations,
            num(st.force_evaluations as f64 / time),
        );
    }
    match end.end_reason() {
        EndReason::Completed => Ok(()),
        EndReason::Interrupted => match &dir {
            Some(dir) => bail!(
                "interrupted; the log is complete up to step {} (resume with --resume {})",
                end.step,
                dir.display()
            ),
            None => bail!("interrupted at step {} (no log was written)", end.step),
        },
        _ => {
            let log = match &dir {
                Some(dir) => format!(
                    "its log {} is complete up to step {} and its end record says why",
                    dir.join(run_dir::LOG).display(),
                    end.step
                ),
                None => "no log was written".to_owned(),
            };
            bail!(
                "the run failed: {}; {log}. A smaller --dt avoids an instability, or \
                 --integrator rkc, which chooses its steps under an error bound",
                end.message
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::SimArgs;

    #[test]
    fn a_value_from_the_config_names_its_line_and_a_flag_does_not() {
        let path =
            std::env::temp_dir().join(format!("durian-sim-config-{}.toml", std::process::id()));
        std::fs::write(
            &path,
            "[run]\nname = \"x\"\n\n[sim]\nn = 300\nshear_rate = -1\n",
        )
        .unwrap();
        let args = SimArgs {
            config: Some(path.clone()),
            ..Default::default()
        };
        let e = args.resolve().unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}:6: sim.shear_rate = -1: ", path.display())),
            "{e}"
        );
        // The flag overrides the file's value: fine.
        let args = SimArgs {
            config: Some(path.clone()),
            shear_rate: Some(1e-3),
            ..Default::default()
        };
        assert!(args.resolve().is_ok());
        // A bad flag is the flag's error, not the file's.
        let args = SimArgs {
            config: Some(path.clone()),
            shear_rate: Some(1e-3),
            phi: Some(2.0),
            ..Default::default()
        };
        let e = args.resolve().unwrap_err().to_string();
        assert!(e.starts_with("sim.phi = 2: "), "{e}");
        std::fs::remove_file(&path).unwrap();
    }
}
