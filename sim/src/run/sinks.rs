//! Where a run's output goes: the [`Sink`] trait, and the sinks of the log,
//! the live bus, several at once and none.

use durian_schema::mcap_log::{LogMessage, LogWriter};
use durian_schema::v1::{Frame, Observables, RunEnd, RunInfo};
use std::time::Duration;

pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// Where a run's output goes.
/// `Send`, so that a simulation and its sinks can run on a thread of
/// their own.
pub trait Sink: Send {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError>;
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError>;
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError>;
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError>;
    /// A checkpoint of the current step is about to be written: everything
    /// emitted so far must be durable first (the log syncs).
    fn checkpoint(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
}

/// Several sinks as one: `first`, then each of `rest`.
pub struct Tee<'a, 'b, 'c> {
    pub first: &'a mut dyn Sink,
    pub rest: &'b mut [&'c mut dyn Sink],
}

impl Sink for Tee<'_, '_, '_> {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError> {
        self.first.run_info(info)?;
        self.rest.iter_mut().try_for_each(|s| s.run_info(info))
    }
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError> {
        self.first.observables(o)?;
        self.rest.iter_mut().try_for_each(|s| s.observables(o))
    }
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError> {
        self.first.frame(f)?;
        self.rest.iter_mut().try_for_each(|s| s.frame(f))
    }
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError> {
        self.first.end(e)?;
        self.rest.iter_mut().try_for_each(|s| s.end(e))
    }
    fn checkpoint(&mut self) -> Result<(), SinkError> {
        self.first.checkpoint()?;
        self.rest.iter_mut().try_for_each(|s| s.checkpoint())
    }
}

/// A sink that keeps nothing (benchmarks, live-only runs).
pub struct Discard;

impl Sink for Discard {
    fn run_info(&mut self, _: &RunInfo) -> Result<(), SinkError> {
        Ok(())
    }
    fn observables(&mut self, _: &Observables) -> Result<(), SinkError> {
        Ok(())
    }
    fn frame(&mut self, _: &Frame) -> Result<(), SinkError> {
        Ok(())
    }
    fn end(&mut self, _: &RunEnd) -> Result<(), SinkError> {
        Ok(())
    }
}

/// The MCAP log as a sink.
pub struct LogSink {
    pub writer: LogWriter,
}

impl Sink for LogSink {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError> {
        Ok(self.writer.send(LogMessage::Run(info.clone()))?)
    }
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError> {
        Ok(self.writer.send(LogMessage::Observables(*o))?)
    }
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError> {
        let mut copy = self.writer.spare_frame();
        copy_frame(&mut copy, f);
        Ok(self.writer.send(LogMessage::Frame(copy))?)
    }
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError> {
        self.writer.send(LogMessage::End(e.clone()))?;
        // Durable before the bus waits for its readers to take the end.
        Ok(self.writer.sync()?)
    }
    fn checkpoint(&mut self) -> Result<(), SinkError> {
        Ok(self.writer.sync()?)
    }
}

/// The live bus as a sink (`durian sim --publish`).
pub struct BusSink {
    pub publisher: durian_schema::bus::BusPublisher,
    /// Subscribers to wait for before the first frame.
    pub wait_for: durian_schema::bus::Awaited,
    pub wait_timeout: Duration,
}

impl Sink for BusSink {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError> {
        self.publisher.run_info(info)?;
        if self.wait_for.any()
            && !self
                .publisher
                .wait_for_subscribers(&self.wait_for, self.wait_timeout)?
        {
            eprintln!(
                "durian: warning: fewer than {} after {:?}; starting anyway",
                self.wait_for, self.wait_timeout
            );
        }
        Ok(())
    }
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError> {
        Ok(self.publisher.observables(o)?)
    }
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError> {
        Ok(self.publisher.frame(f)?)
    }
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError> {
        self.publisher.end(e)?;
        let s = self.publisher.stats();
        if s.gave_up > 0 {
            eprintln!(
                "durian: {} deliveries to stuck or dead subscribers were given up after the wait limit",
                s.gave_up
            );
        }
        if s.end_not_taken > 0 {
            eprintln!(
                "durian: {} reader(s) had not taken the end of the run after {:?}; left without it",
                s.end_not_taken,
                durian_schema::bus::END_WAIT_LIMIT
            );
        }
        Ok(())
    }
}

/// `dst = src`, reusing `dst`'s buffers.
pub fn copy_frame(dst: &mut Frame, src: &Frame) {
    let Frame {
        run_id,
        step,
        time,
        strain,
        tilt,
        lx,
        ly,
        shear_rate,
        drag,
        sigma_xx,
        sigma_xy,
        sigma_yy,
        energy,
        dissipation,
        x,
        y,
        vx,
        vy,
        ux,
        uy,
        radius,
    } = src;
    dst.run_id.clone_from(run_id);
    dst.drag.clone_from(drag);
    (
        dst.step,
        dst.time,
        dst.strain,
        dst.tilt,
        dst.lx,
        dst.ly,
        dst.shear_rate,
    ) = (*step, *time, *strain, *tilt, *lx, *ly, *shear_rate);
    (
        dst.sigma_xx,
        dst.sigma_xy,
        dst.sigma_yy,
        dst.energy,
        dst.dissipation,
    ) = (*sigma_xx, *sigma_xy, *sigma_yy, *energy, *dissipation);
    dst.x.clone_from(x);
    dst.y.clone_from(y);
    dst.vx.clone_from(vx);
    dst.vy.clone_from(vy);
    dst.ux.clone_from(ux);
    dst.uy.clone_from(uy);
    dst.radius.clone_from(radius);
}
