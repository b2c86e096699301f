//! The state of a packing: positions, radii, the cell, and what every drag
//! law needs around them.

use crate::blocks::team_for;
use crate::contacts::ContactLaw;
use crate::forces::{self, Config, Totals};
use crate::lees_edwards::Cell;
use crate::neighbors::Neighbors;

/// The interaction parameters of a system.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    pub law: ContactLaw,
    pub k: f64,
    pub b: f64,
    /// Verlet skin.
    pub skin: f64,
}

#[derive(Clone, Debug)]
pub struct System {
    pub cell: Cell,
    /// Positions, wrapped into `[-lx/2, lx/2) x [-ly/2, ly/2)` between steps.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub radius: Vec<f64>,
    /// Cumulative non-affine displacement, integrated step by step.
    pub ux: Vec<f64>,
    pub uy: Vec<f64>,
    /// Non-affine velocity at the current step (set by the drag law).
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    /// Elastic force at the current step.
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub law: ContactLaw,
    pub k: f64,
    pub b: f64,
    pub neighbors: Neighbors,
    /// Per-pair scratch of the force passes (and the contact geometry).
    pub pairs: forces::PairBuffers,
    /// Worker threads for the force loop; `None` runs on the calling thread.
    pub team: Option<std::sync::Arc<crate::team::Team>>,
}

impl System {
    pub fn new(cell: Cell, x: Vec<f64>, y: Vec<f64>, radius: Vec<f64>, model: Model) -> Self {
        let Model { law, k, b, skin } = model;
        let n = x.len();
        let mut s = System {
            cell,
            x,
            y,
            radius,
            ux: vec![0.0; n],
            uy: vec![0.0; n],
            vx: vec![0.0; n],
            vy: vec![0.0; n],
            fx: vec![0.0; n],
            fy: vec![0.0; n],
            law,
            k,
            b,
            neighbors: Neighbors::new(skin),
            pairs: forces::PairBuffers::default(),
            team: None,
        };
        s.wrap_all();
        s
    }

    /// Uses `threads` worker threads (1: the calling thread only).
    pub fn set_threads(&mut self, threads: usize) {
        self.team = (threads > 1).then(|| std::sync::Arc::new(crate::team::Team::new(threads)));
    }

    pub fn n(&self) -> usize {
        self.x.len()
    }

    pub fn wrap_all(&mut self) {
        for i in 0..self.x.len() {
            let (x, y) = self.cell.wrap(self.x[i], self.y[i]);
            self.x[i] = x;
            self.y[i] = y;
        }
    }

    /// Rebuilds the Verlet list if displacements require it.
    pub fn refresh_neighbors(&mut self) -> bool {
        if self.neighbors.needs_rebuild(&self.cell, &self.ux, &self.uy) {
            self.neighbors.build(
                &self.cell,
                &self.x,
                &self.y,
                &self.radius,
                &self.ux,
                &self.uy,
                team_for(&self.team, self.x.len()),
            );
            true
        } else {
            false
        }
    }

    pub fn config(&self) -> Config<'_> {
        Config {
            cell: &self.cell,
            x: &self.x,
            y: &self.y,
            law: self.law,
            k: self.k,
            neighbors: &self.neighbors,
        }
    }

    /// Elastic forces at the current positions into `fx`, `fy`; with
    /// `separations`, the contact geometry into `pairs.separation` too.
    pub fn forces_with(&mut self, separations: bool) -> Totals {
        self.refresh_neighbors();
        if separations {
            self.neighbors.transpose();
        }
        let mut fx = std::mem::take(&mut self.fx);
        let mut fy = std::mem::take(&mut self.fy);
        let mut pairs = std::mem::take(&mut self.pairs);
        let team = self.team.clone();
        let t = forces::compute(
            &self.config(),
            &mut pairs,
            separations,
            &mut fx,
            &mut fy,
            team.as_deref(),
        );
        self.fx = fx;
        self.fy = fy;
        self.pairs = pairs;
        t
    }

    /// Elastic forces into `fx`, `fy` and mean drag's velocities `F / b`
    /// into `vx`, `vy`, in the same passes; returns the totals and the sum
    /// of `v^2` (as [`crate::blocks::ordered_sum`] adds it).
    pub fn forces_and_velocities(&mut self) -> (Totals, f64) {
        self.refresh_neighbors();
        let (mut fx, mut fy) = (std::mem::take(&mut self.fx), std::mem::take(&mut self.fy));
        let (mut vx, mut vy) = (std::mem::take(&mut self.vx), std::mem::take(&mut self.vy));
        let mut pairs = std::mem::take(&mut self.pairs);
        let team = self.team.clone();
        let team = team_for(&team, fx.len());
        let v = forces::Velocities {
            inv_b: 1.0 / self.b,
            vx: &mut vx,
            vy: &mut vy,
        };
        let out = forces::compute_with_velocities(
            &self.config(),
            &mut pairs,
            (&mut fx, &mut fy),
            v,
            team,
        );
        (self.fx, self.fy, self.vx, self.vy, self.pairs) = (fx, fy, vx, vy, pairs);
        out
    }

    /// Elastic forces at the current positions into `fx`, `fy`.
    pub fn forces(&mut self) -> Totals {
        self.forces_with(false)
    }

    pub fn energy(&mut self) -> f64 {
        self.refresh_neighbors();
        forces::energy(&self.config())
    }

    /// Packing fraction.
    pub fn phi(&self) -> f64 {
        let a: f64 = self
            .radius
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum();
        a / self.cell.area()
    }
}
