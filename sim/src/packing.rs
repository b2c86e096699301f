//! Initial packings: bidisperse disks placed at random from a seed, then
//! relaxed by FIRE to a mechanically stable state before the shear starts.

use crate::blocks::ordered_sum;
use crate::lees_edwards::Cell;
use crate::system::{Model, System};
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

/// Changes whenever the same seed would give a different packing (caches of
/// packings, e.g. the bench's, key on it).
pub const PACKING_VERSION: u32 = 2;

/// Uniformly random positions in an unsheared square cell of side `l`,
/// numbered along a Hilbert curve (see [`hilbert_order`]).
pub fn random_system(radii: Vec<f64>, l: f64, seed: u64, model: Model) -> System {
    let mut rng = Rng::new(seed);
    let n = radii.len();
    let x: Vec<f64> = (0..n).map(|_| (rng.uniform() - 0.5) * l).collect();
    let y: Vec<f64> = (0..n).map(|_| (rng.uniform() - 0.5) * l).collect();
    let order = hilbert_order(&x, &y, l);
    let pick = |v: &[f64]| order.iter().map(|&i| v[i]).collect::<Vec<f64>>();
    System::new(
        Cell::new(l, l, 0.0),
        pick(&x),
        pick(&y),
        pick(&radii),
        model,
    )
}

/// The particles of a square cell of side `l` in the order of a Hilbert
/// curve through it. Particles close in space are then close in memory, so
/// the force loop finds a particle's neighbours in cache. Shear keeps the
/// order local: the affine flow does not change a particle's place in the
/// sheared cell's own coordinates, and the flip only shifts each row; what
/// mixes it is the slow non-affine diffusion.
pub fn hilbert_order(x: &[f64], y: &[f64], l: f64) -> Vec<usize> {
    const BITS: u32 = 16;
    let side = (1u64 << BITS) as f64;
    let cell = |v: f64| (((v / l + 0.5) * side) as u64).min((1 << BITS) - 1);
    let mut keyed: Vec<(u64, usize)> = (0..x.len())
        .map(|i| (hilbert_index(BITS, cell(x[i]), cell(y[i])), i))
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// Distance along the Hilbert curve of order `bits` of the grid point (x, y).
fn hilbert_index(bits: u32, mut x: u64, mut y: u64) -> u64 {
    let n = 1u64 << bits;
    let mut d = 0;
    let mut s = n / 2;
    while s > 0 {
        let rx = u64::from(x & s != 0);
        let ry = u64::from(y & s != 0);
        d += s * s * ((3 * rx) ^ ry);
        // Rotate the quadrant so the curve continues where it left off.
        if ry == 0 {
            if rx == 1 {
                x = n - 1 - x;
                y = n - 1 - y;
            }
            std::mem::swap(&mut x, &mut y);
        }
        s >>= 1;
    }
    d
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
    sys.neighbors.build(
        &sys.cell,
        &sys.x,
        &sys.y,
        &sys.radius,
        &sys.ux,
        &sys.uy,
        None,
    );
    let totals = sys.forces();
    Relaxation {
        iterations: it,
        energy: totals.energy,
        max_force: max_force(sys),
        energies,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hilbert_curve_visits_every_grid_point_once_by_unit_steps() {
        let bits = 4;
        let side = 1u64 << bits;
        let mut at = vec![None; (side * side) as usize];
        for x in 0..side {
            for y in 0..side {
                let d = hilbert_index(bits, x, y) as usize;
                assert!(at[d].is_none(), "index {d} twice");
                at[d] = Some((x as i64, y as i64));
            }
        }
        let path: Vec<(i64, i64)> = at.into_iter().map(Option::unwrap).collect();
        for w in path.windows(2) {
            let ((x0, y0), (x1, y1)) = (w[0], w[1]);
            assert_eq!(
                (x1 - x0).abs() + (y1 - y0).abs(),
                1,
                "{:?} -> {:?}",
                w[0],
                w[1]
            );
        }
    }

    #[test]
    fn random_packings_are_numbered_along_the_curve() {
        let radii = bidisperse_radii(400, 0.5, 0.7, 0.5);
        let model = Model {
            law: crate::contacts::ContactLaw::Harmonic,
            k: 1.0,
            b: 1.0,
            skin: 0.3,
        };
        let l = side_for(&radii, 0.9);
        let sys = random_system(radii.clone(), l, 3, model);
        // Same radii, same multiset; consecutive particles are close.
        let mut a = sys.radius.clone();
        let mut b = radii;
        a.sort_by(f64::total_cmp);
        b.sort_by(f64::total_cmp);
        assert_eq!(a, b);
        let mean_step: f64 = (1..sys.n())
            .map(|i| ((sys.x[i] - sys.x[i - 1]).powi(2) + (sys.y[i] - sys.y[i - 1]).powi(2)).sqrt())
            .sum::<f64>()
            / (sys.n() - 1) as f64;
        // Random order: about l / 2; along the curve: about the spacing.
        assert!(mean_step < 0.15 * l, "mean step {mean_step}, l = {l}");
    }
}
