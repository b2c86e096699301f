use durian_schema::v1::{Frame, Observables, RunEnd, RunInfo};
use durian_sim::mean_drag::Integrator;
use durian_sim::run::{Control, Sink, SinkError};
use durian_sim::{SimParams, Simulation, packing};
struct Discard;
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
fn main() {
    let p = SimParams {
        n: Some(1240),
        threads: Some(1),
        integrator: Some(Integrator::Euler),
        steps: Some(60000),
        checkpoint_strain: 0.0,
        ..Default::default()
    };
    let res = p.resolve().unwrap();
    let radii = packing::bidisperse_radii(res.n, 0.5, 0.7, 0.5);
    let mut sys = packing::random_system(radii, res.l, 1, p.model());
    packing::relax(&mut sys, 1e-9, 1_000_000, false);
    let t = sys.forces();
    eprintln!(
        "list entries {} contacts*2 {}",
        sys.neighbors.list.len(),
        t.contacts
    );
    let mut sim = Simulation::with_system(&p, sys, 0.0, "x".into()).unwrap();
    let t = std::time::Instant::now();
    let o = sim.run(&mut Discard, &Control::default()).unwrap();
    eprintln!(
        "{:.3e} particle-steps/s, builds {}",
        o.steps as f64 * 1240.0 / t.elapsed().as_secs_f64(),
        o.neighbor_builds
    );
}
#[allow(dead_code)]
fn unused() {}
