//! `durian sim`'s progress line, drawn from the observables the run emits
//! (a [`Sink`] beside the log and the bus) rather than from inside the step
//! loop: what the line says is what the run's readers see too.

use crate::status_line::{self, StatusLine};
use durian_schema::choices::Integrator;
use durian_schema::v1::{Frame, Observables, RunEnd, RunInfo};
use durian_sim::run::{Sink, SinkError};
use durian_sim::terminal_numbers::num;
use std::time::Instant;

pub struct SimStatus {
    particles: f64,
    target_strain: f64,
    /// Steps (samples, with adaptive steps) of the whole run, where known.
    total: Option<u64>,
    /// Adaptive steps: the loop's steps are samples; the integrator's own
    /// steps are what costs.
    adaptive: bool,
    /// The line and where this process's work began, from the first
    /// observables on.
    going: Option<(StatusLine, Start)>,
}

/// The pace counts from the shear's start (not from the packing's
/// relaxation or the wait for readers), and a resumed run's earlier steps
/// are not part of it.
#[derive(Clone, Copy)]
struct Start {
    since: Instant,
    step: u64,
    evaluations: u64,
}

impl SimStatus {
    /// For run `info`, `steps` long if known; a resumed run's length
    /// follows from its info when it is sheared.
    pub fn new(info: &RunInfo, steps: Option<u64>) -> Self {
        let per_step = info.shear_rate * info.dt;
        let total = steps.or_else(|| {
            (per_step > 0.0)
                .then(|| ((info.target_strain - info.initial_strain) / per_step).round() as u64)
        });
        Self {
            particles: info.n as f64,
            target_strain: info.target_strain,
            total,
            adaptive: info
                .integrator
                .parse::<Integrator>()
                .is_ok_and(Integrator::is_adaptive),
            going: None,
        }
    }

    fn text(&self, o: &Observables, start: Start) -> String {
        let (step0, evaluations0) = (start.step, start.evaluations);
        let elapsed = start.since.elapsed().as_secs_f64();
        let of_total = |what: &str| match self.total {
            Some(total) => format!("{what} {} / {total}", o.step),
            None => format!("{what} {}", o.step),
        };
        let steps = if self.adaptive {
            format!(
                "{}  steps {} ({} refused, last dt {})  {}",
                of_total("sample"),
                o.steps_taken,
                o.steps_rejected,
                num(o.step_dt),
                status_line::rate(
                    o.force_evaluations.saturating_sub(evaluations0) as f64 / elapsed,
                    "force evaluations"
                )
            )
        } else {
            let done = o.step.saturating_sub(step0) as f64;
            format!(
                "{}  {}",
                of_total("step"),
                status_line::rate(done * self.particles / elapsed, "particle-steps")
            )
        };
        let fraction = self.total.map_or(f64::NAN, |total| {
            o.step.saturating_sub(step0) as f64 / total.saturating_sub(step0) as f64
        });
        format!(
            "{}  {steps}  {}",
            status_line::strain_of(o.strain, self.target_strain),
            status_line::eta(status_line::remaining(elapsed, fraction))
        )
    }
}

impl Sink for SimStatus {
    fn run_info(&mut self, _: &RunInfo) -> Result<(), SinkError> {
        Ok(())
    }

    fn observables(&mut self, o: &Observables) -> Result<(), SinkError> {
        let (mut line, start) = self.going.take().unwrap_or_else(|| {
            let start = Start {
                since: Instant::now(),
                step: o.step,
                evaluations: o.force_evaluations,
            };
            (StatusLine::for_supervisor(), start)
        });
        line.update(|| self.text(o, start));
        self.going = Some((line, start));
        Ok(())
    }

    fn frame(&mut self, _: &Frame) -> Result<(), SinkError> {
        Ok(())
    }

    fn end(&mut self, _: &RunEnd) -> Result<(), SinkError> {
        if let Some((line, _)) = &mut self.going {
            line.finish();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{SimStatus, Start};
    use durian_schema::v1::{Observables, RunInfo};

    fn info() -> RunInfo {
        RunInfo {
            n: 1000,
            dt: 0.1,
            shear_rate: 1e-3,
            initial_strain: 0.5,
            target_strain: 1.5,
            ..Default::default()
        }
    }

    #[test]
    fn the_line_tells_strain_steps_rate_and_eta() {
        // A resumed run: 10000 steps from strain 0.5 to 1.5, known from its info.
        let status = SimStatus::new(&info(), None);
        assert_eq!(status.total, Some(10000));
        let at = |step: u64| Observables {
            step,
            strain: 0.5 + 1e-4 * step as f64,
            ..Default::default()
        };
        let start = Start {
            since: std::time::Instant::now(),
            step: 0,
            evaluations: 0,
        };
        let line = status.text(&at(2500), start);
        assert!(
            line.starts_with("strain 0.7500 / 1.5000  step 2500 / 10000  ")
                && line.contains(" particle-steps/s  ETA "),
            "{line}"
        );
        let adaptive = Observables {
            steps_taken: 40,
            steps_rejected: 2,
            force_evaluations: 900,
            step_dt: 0.25,
            ..at(2500)
        };
        let rkc = SimStatus::new(
            &RunInfo {
                integrator: "rkc".into(),
                ..info()
            },
            None,
        );
        let line = rkc.text(&adaptive, start);
        assert!(
            line.contains("  sample 2500 / 10000  steps 40 (2 refused, last dt 0.25)  ")
                && line.contains(" force evaluations/s  ETA "),
            "{line}"
        );
    }
}
