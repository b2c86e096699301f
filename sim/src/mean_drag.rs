//! Mean drag: `F^D_i = -b (v_i - gdot y_i x^)`, massless, so
//! `dr_i/dt = gdot y_i x^ + F_i / b` and the non-affine velocity is `F_i / b`.
//! Integrated by forward Euler or by Heun's predictor-corrector (the thesis's
//! first-order predictor-corrector, second-order accurate).

use crate::drag::{DragLaw, Evaluation, Instability, euler_step, move_particles};
use crate::forces::BLOCK;
use crate::system::{System, block_sum, pool_for};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    Euler,
    Heun,
}

pub struct MeanDrag {
    pub integrator: Integrator,
    // Heun's predictor state, kept to avoid allocating per step.
    xp: Vec<f64>,
    yp: Vec<f64>,
    ym: Vec<f64>,
    vxm: Vec<f64>,
    vym: Vec<f64>,
    ux0: Vec<f64>,
    uy0: Vec<f64>,
}

impl MeanDrag {
    pub fn new(integrator: Integrator) -> Self {
        Self {
            integrator,
            xp: Vec::new(),
            yp: Vec::new(),
            ym: Vec::new(),
            vxm: Vec::new(),
            vym: Vec::new(),
            ux0: Vec::new(),
            uy0: Vec::new(),
        }
    }
}

impl DragLaw for MeanDrag {
    fn name(&self) -> &'static str {
        "mean"
    }

    fn integrator(&self) -> &'static str {
        match self.integrator {
            Integrator::Euler => "euler",
            Integrator::Heun => "heun",
        }
    }

    fn evaluate(
        &mut self,
        sys: &mut System,
        _gdot: f64,
        _step: u64,
    ) -> Result<Evaluation, Instability> {
        let totals = sys.forces();
        let inv_b = 1.0 / sys.b;
        let (fx, fy) = (&sys.fx[..], &sys.fy[..]);
        // v = F / b and the sum of v^2, block by block as `ordered_sum` adds.
        let block = |b: usize, (vx, vy): (&mut [f64], &mut [f64])| {
            let start = b * BLOCK;
            for (k, (vx, vy)) in vx.iter_mut().zip(vy.iter_mut()).enumerate() {
                *vx = fx[start + k] * inv_b;
                *vy = fy[start + k] * inv_b;
            }
            block_sum(0..vx.len(), |k| vx[k] * vx[k] + vy[k] * vy[k])
        };
        let sums: Vec<f64> = match pool_for(&sys.pool, fx.len()) {
            Some(pool) => pool.install(|| {
                let chunks = sys
                    .vx
                    .par_chunks_mut(BLOCK)
                    .zip(sys.vy.par_chunks_mut(BLOCK));
                chunks.enumerate().map(|(b, c)| block(b, c)).collect()
            }),
            None => {
                let chunks = sys.vx.chunks_mut(BLOCK).zip(sys.vy.chunks_mut(BLOCK));
                chunks.enumerate().map(|(b, c)| block(b, c)).collect()
            }
        };
        let dissipation = sys.b * sums.into_iter().fold(0.0, |t, s| t + s);
        Ok(Evaluation {
            totals,
            dissipation,
            ..Default::default()
        })
    }

    fn advance(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
        match self.integrator {
            Integrator::Euler => euler_step(sys, gdot, dt, strain_next),
            Integrator::Heun => self.heun(sys, gdot, dt, strain_next),
        }
    }
}

impl MeanDrag {
    fn heun(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
        let n = sys.n();
        let inv_b = 1.0 / sys.b;
        // Predictor: an Euler step, unwrapped (minimum images cope), at the
        // end-of-step strain. Its non-affine displacement goes into u so that
        // the neighbour list sees it; the corrector starts from the saved u.
        self.xp.clone_from(&sys.x);
        self.yp.clone_from(&sys.y);
        let (x0, y0) = (std::mem::take(&mut sys.x), std::mem::take(&mut sys.y));
        self.ux0.clone_from(&sys.ux);
        self.uy0.clone_from(&sys.uy);
        let cell0 = sys.cell;
        for i in 0..n {
            self.xp[i] = x0[i] + dt * (gdot * y0[i] + sys.vx[i]);
            self.yp[i] = y0[i] + dt * sys.vy[i];
            sys.ux[i] += dt * sys.vx[i];
            sys.uy[i] += dt * sys.vy[i];
        }
        sys.x = std::mem::take(&mut self.xp);
        sys.y = std::mem::take(&mut self.yp);
        sys.cell.set_strain(strain_next);
        sys.forces();
        // Corrector: the mean of the two velocities, the affine flow at the mean y.
        self.vxm.resize(n, 0.0);
        self.vym.resize(n, 0.0);
        self.ym.resize(n, 0.0);
        for i in 0..n {
            self.vxm[i] = 0.5 * (sys.vx[i] + sys.fx[i] * inv_b);
            self.vym[i] = 0.5 * (sys.vy[i] + sys.fy[i] * inv_b);
            self.ym[i] = 0.5 * (y0[i] + sys.y[i]);
        }
        self.xp = std::mem::replace(&mut sys.x, x0);
        self.yp = std::mem::replace(&mut sys.y, y0);
        sys.ux.clone_from(&self.ux0);
        sys.uy.clone_from(&self.uy0);
        sys.cell = cell0;
        move_particles(
            sys,
            gdot,
            dt,
            strain_next,
            (&self.vxm, &self.vym),
            Some(&self.ym),
        )
    }
}
