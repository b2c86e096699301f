//! Initial packings: bidisperse disks placed at random from a seed, then
//! relaxed by FIRE to a mechanically stable state before the shear starts.

use crate::lees_edwards::Cell;
use crate::system::{Model, System, ordered_sum};
use durian_schema::rng::Rng;

/// Radii of `n` particles: the first `round(n * fraction_large)` large, the
/// rest small (particle order carries no spatial meaning: placement is random).
pub fn bidisperse_radii(n: usize, small: f64, large: f64, fraction_large: f64) -> Vec<f64> {
    let n_large = (n as f64 * fraction_large).round() as usize;
    (0..n)
        .map(|i| if i < n_large { large } else { small })
        .collect()
}

/// Side of the square cell that holds `radii` at packing fraction `phi`.
pub fn side_for(radii: &[f64], phi: f64) -> f64 {
    let area: f64 = radii.iter().map(|r| std::f64::consts::PI * r * r).sum();
    (area / phi).sqrt()
}

/// Uniformly random positions in an unsheared square cell of side `l`.
pub fn random_system(radii: Vec<f64>, l: f64, seed: u64, model: Model) -> System {
    let mut rng = Rng::new(seed);
    let n = radii.len();
    let x: Vec<f64> = (0..n).map(|_| (rng.uniform() - 0.5) * l).collect();
    let y: Vec<f64> = (0..n).map(|_| (rng.uniform() - 0.5) * l).collect();
    System::new(Cell::new(l, l, 0.0), x, y, radii, model)
}

#[derive(Clone, Debug)]
pub struct Relaxation {
    pub iterations: u64,
    pub energy: f64,
    pub max_force: f64,
    /// Energy after each accepted iteration (never increases).
    pub energies: Vec<f64>,
}

/// FIRE (Bitzek et al. 2006) at fixed cell, with unit masses, until the
/// largest force is below `tolerance`. A step that would raise the energy is
/// undone (velocities zeroed, time step halved), so the energy decreases
/// monotonically (to within its rounding noise, 1e-13 relative). The displacements of the relaxation are not counted as
/// non-affine displacements of the run.
pub fn relax(
    sys: &mut System,
    tolerance: f64,
    max_iterations: u64,
    keep_energies: bool,
) -> Relaxation {
    let n = sys.n();
    let (dt_max, n_min, f_inc, f_dec, alpha0, f_alpha) = (1.0f64, 5, 1.1, 0.5, 0.1, 0.99);
    let mut dt: f64 = 0.1;
    let mut alpha = alpha0;
    let mut since_negative = 0;
    let mut vx = vec![0.0; n];
    let mut vy = vec![0.0; n];
    let (mut x_prev, mut y_prev) = (sys.x.clone(), sys.y.clone());
    let mut energy = sys.forces().energy;
    let mut energies = Vec::new();
    let mut it = 0;
    let max_force = |sys: &System| {
        (0..n)
            .map(|i| sys.fx[i] * sys.fx[i] + sys.fy[i] * sys.fy[i])
            .fold(0.0, f64::max)
            .sqrt()
    };
    while it < max_iterations && max_force(sys) > tolerance {
        it += 1;
        let (fx, fy) = (&sys.fx, &sys.fy);
        let power = ordered_sum(n, |i| fx[i] * vx[i] + fy[i] * vy[i]);
        let v_norm = ordered_sum(n, |i| vx[i] * vx[i] + vy[i] * vy[i]).sqrt();
        let f_norm = ordered_sum(n, |i| fx[i] * fx[i] + fy[i] * fy[i]).sqrt();
        if power > 0.0 {
            let mix = if f_norm > 0.0 {
                alpha * v_norm / f_norm
            } else {
                0.0
            };
            for i in 0..n {
                vx[i] = (1.0 - alpha) * vx[i] + mix * fx[i];
                vy[i] = (1.0 - alpha) * vy[i] + mix * fy[i];
            }
            since_negative += 1;
            if since_negative > n_min {
                dt = (dt * f_inc).min(dt_max);
                alpha *= f_alpha;
            }
        } else {
            vx.fill(0.0);
            vy.fill(0.0);
            dt *= f_dec;
            alpha = alpha0;
            since_negative = 0;
        }
        // Semi-implicit Euler (unit mass), then the energy check.
        x_prev.clone_from(&sys.x);
        y_prev.clone_from(&sys.y);
        for i in 0..n {
            vx[i] += dt * sys.fx[i];
            vy[i] += dt * sys.fy[i];
            sys.x[i] += dt * vx[i];
            sys.y[i] += dt * vy[i];
            // The neighbour list watches u; count relaxation moves there, reset below.
            sys.ux[i] += dt * vx[i];
            sys.uy[i] += dt * vy[i];
        }
        sys.wrap_all();
        let e = sys.forces().energy;
        // Energies are summed over thousands of contacts; differences below
        // their rounding noise say nothing, so only a real rise is undone.
        if e > energy + 1e-13 * energy.abs() {
            sys.x.clone_from(&x_prev);
            sys.y.clone_from(&y_prev);
            vx.fill(0.0);
            vy.fill(0.0);
            dt *= f_dec;
            alpha = alpha0;
            since_negative = 0;
            sys.forces();
            if dt < 1e-12 {
                break;
            }
            continue;
        }
        energy = e;
        if keep_energies {
            energies.push(e);
        }
    }
    sys.ux.fill(0.0);
    sys.uy.fill(0.0);
    // Rebuild against the zeroed displacements.
    sys.neighbors
        .build(&sys.cell, &sys.x, &sys.y, &sys.radius, &sys.ux, &sys.uy);
    let totals = sys.forces();
    Relaxation {
        iterations: it,
        energy: totals.energy,
        max_force: max_force(sys),
        energies,
    }
}
