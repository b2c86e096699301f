//! `durian sim`: one simulation into a run directory.

use anyhow::{Context, bail};
use clap::Args;
use durian_sim::contacts::ContactLaw;
use durian_sim::mean_drag::Integrator;
use durian_sim::params::Drag;
use durian_sim::run::Control;
use durian_sim::{SimParams, run_dir};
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
    #[arg(long)]
    pub n: Option<u64>,
    #[arg(long)]
    pub l: Option<f64>,
    #[arg(long)]
    pub phi: Option<f64>,
    #[arg(long)]
    pub shear_rate: Option<f64>,
    /// Target total strain.
    #[arg(long)]
    pub strain: Option<f64>,
    #[arg(long, value_parser = parse_drag)]
    pub drag: Option<Drag>,
    #[arg(long, value_parser = parse_contact)]
    pub contact: Option<ContactLaw>,
    #[arg(long)]
    pub dt: Option<f64>,
    #[arg(long, value_parser = parse_integrator)]
    pub integrator: Option<Integrator>,
    #[arg(long)]
    pub mass: Option<f64>,
    #[arg(long)]
    pub seed: Option<u64>,
    #[arg(long)]
    pub threads: Option<usize>,
    /// Strain between frames.
    #[arg(long)]
    pub frame_strain: Option<f64>,
    /// Steps between observables.
    #[arg(long)]
    pub observable_interval: Option<u64>,
    /// Strain between checkpoints (0: none).
    #[arg(long)]
    pub checkpoint_strain: Option<f64>,
    /// Number of steps instead of a target strain.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Log compression: zstd, lz4 or none.
    #[arg(long)]
    pub compression: Option<String>,
    #[arg(long)]
    pub run_id: Option<String>,
    /// Start from this packing (a durian log's last frame, or a checkpoint).
    #[arg(long)]
    pub packing: Option<PathBuf>,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

fn parse_drag(s: &str) -> Result<Drag, String> {
    match s {
        "mean" => Ok(Drag::Mean),
        "pair" => Ok(Drag::Pair),
        _ => Err(format!("{s:?}: expected mean or pair")),
    }
}

fn parse_contact(s: &str) -> Result<ContactLaw, String> {
    match s {
        "harmonic" => Ok(ContactLaw::Harmonic),
        "hertz" => Ok(ContactLaw::Hertz),
        _ => Err(format!("{s:?}: expected harmonic or hertz")),
    }
}

fn parse_integrator(s: &str) -> Result<Integrator, String> {
    match s {
        "euler" => Ok(Integrator::Euler),
        "heun" => Ok(Integrator::Heun),
        _ => Err(format!("{s:?}: expected euler or heun")),
    }
}

/// The `[sim]` table of a launch file; unknown keys and wrong types are
/// errors naming the file, line and key.
pub fn params_from_file(path: &Path) -> anyhow::Result<SimParams> {
    #[derive(serde::Deserialize)]
    struct Launch {
        #[serde(default)]
        sim: SimParams,
        // The other tables belong to `durian launch`.
        #[serde(flatten)]
        _other: toml::Table,
    }
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let launch: Launch =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(launch.sim)
}

impl SimArgs {
    pub fn params(&self) -> anyhow::Result<SimParams> {
        let mut p = match &self.config {
            Some(path) => params_from_file(path)?,
            None => SimParams::default(),
        };
        macro_rules! set {
            ($($f:ident),*) => {$( if let Some(v) = &self.$f { p.$f = v.clone(); } )*};
        }
        macro_rules! set_opt {
            ($($f:ident),*) => {$( if let Some(v) = &self.$f { p.$f = Some(v.clone()); } )*};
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
            compression
        );
        set_opt!(dt, integrator, threads, steps, run_id, packing);
        if self.n.is_some() || self.l.is_some() {
            p.n = self.n;
            p.l = self.l;
        }
        Ok(p)
    }
}

pub fn run(args: &SimArgs) -> anyhow::Result<()> {
    let stop = || iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    let mut control = Control {
        stop: &stop,
        progress: !args.quiet,
        checkpoint: None,
    };
    let (outcome, dir) = if let Some(dir) = &args.resume {
        eprintln!("durian: resuming {}", dir.display());
        (run_dir::resume(dir, &mut control, &mut [])?, dir.clone())
    } else {
        let params = args.params()?;
        let resolved = params.resolve()?;
        if !args.quiet {
            eprintln!(
                "durian: N={} L={:.4} phi={} {:?} drag, gdot={:e}, dt={}, {} steps, frames every {} steps; relaxing the packing...",
                resolved.n,
                resolved.l,
                params.phi,
                params.drag,
                params.shear_rate,
                resolved.dt,
                resolved.steps,
                resolved.frame_interval
            );
        }
        let mut sim = run_dir::prepare(&params)?;
        let dir = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(&sim.info.run_id));
        if !args.quiet {
            eprintln!(
                "durian: {}; writing {}",
                sim.info.packing,
                dir.join(run_dir::LOG).display()
            );
        }
        (run_dir::start(&mut sim, &dir, &mut control, &mut [])?, dir)
    };
    let end = &outcome.end;
    eprintln!(
        "durian: {} at strain {:.6} (step {}), {} steps in {:.1} s = {:.3e} particle-steps/s; log {}",
        end.reason,
        end.strain,
        end.step,
        outcome.steps,
        outcome.wall.as_secs_f64(),
        outcome.rate,
        dir.join(run_dir::LOG).display()
    );
    match end.reason.as_str() {
        "completed" => Ok(()),
        "interrupted" => bail!(
            "interrupted; the log is complete up to step {} (resume with --resume {})",
            end.step,
            dir.display()
        ),
        _ => bail!("the run failed: {}", end.message),
    }
}
