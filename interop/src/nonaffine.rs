//! The non-affine displacement between two frames, from positions alone
//! (the dissertation's appendix A): the minimum image of the change of
//! position in the later frame's cell, less the affine flow at the mean
//! height,
//!
//! ```text
//! u_x = dx - gdot dt (y1 + dy / 2),   u_y = dy
//! ```
//!
//! with `y` measured from mid-height, where durian's affine flow vanishes.
//! The images of the cell move with the flow, so the minimum image in the
//! cell of the later frame is the particle's own displacement whenever it is
//! shorter than half a cell, across the boundary and the flip alike. Summed
//! over short intervals this is the cumulative displacement; its error is
//! that of the trapezoid rule for the affine part within each interval.

use durian_analyzers::displacement_field::nonaffine_step;
use durian_sim::lees_edwards::Cell;

/// Adds the non-affine displacement of every particle between frame 1
/// (positions `x1, y1`) and frame 2 (positions `x2, y2` in `cell2`), a time
/// `dt` later, to `ux, uy`, by the rule `displacement_field` uses for its
/// windows. Returns the largest displacement seen (the total, affine part
/// included), which must stay well below half the cell for the minimum
/// image to be right.
pub fn accumulate(
    cell2: &Cell,
    gdot_dt: f64,
    (x1, y1): (&[f64], &[f64]),
    (x2, y2): (&[f64], &[f64]),
    (ux, uy): (&mut [f64], &mut [f64]),
) -> f64 {
    let mut largest: f64 = 0.0;
    for i in 0..x1.len() {
        let (p1, p2) = ((x1[i], y1[i]), (x2[i], y2[i]));
        let (dux, duy) = nonaffine_step(p1, p2, cell2.lx, cell2.tilt, gdot_dt);
        ux[i] += dux;
        uy[i] += duy;
        // The whole move is the step plus its affine part, by the same rule.
        let dx = dux + gdot_dt * (y1[i] + 0.5 * duy);
        largest = largest.max(dx.hypot(duy));
    }
    largest
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_particle_carried_by_the_flow_across_the_top_and_the_flip_has_only_its_own_motion() {
        // One particle near the top, moving with the flow plus a drift
        // (0.01, 0.02) per unit time, followed in frames 0.1 of strain
        // apart through a flip at strain 1/2 and across the top boundary.
        let (l, gdot, dt) = (10.0, 1.0, 0.1);
        let (vx, vy) = (0.01, 0.02);
        let (mut x, mut y) = (1.0, 4.999);
        let mut prev = Cell::new(l, l, 0.3).wrap(x, y);
        let (mut ux, mut uy) = ([0.0], [0.0]);
        for k in 1..=5 {
            let strain = 0.3 + k as f64 * gdot * dt;
            // Exact motion over dt: y(t) linear, x picks up gdot * mean(y).
            let y_next = y + vy * dt;
            let step_x = dt * (vx + gdot * 0.5 * (y + y_next));
            x += step_x;
            y = y_next;
            let cell = Cell::new(l, l, strain);
            let now = cell.wrap(x, y);
            let moved = accumulate(
                &cell,
                gdot * dt,
                (&[prev.0], &[prev.1]),
                (&[now.0], &[now.1]),
                (&mut ux, &mut uy),
            );
            // The whole move, affine part included, as seen from where the
            // particle was in the cell: across the top its image at the
            // bottom moves with the flow there, gdot L slower than above.
            let seen_x = step_x - gdot * dt * (y - vy * dt - prev.1);
            let whole = seen_x.hypot(vy * dt);
            assert!(
                (moved - whole).abs() < 1e-12,
                "frame {k}: moved {moved}, not {whole}"
            );
            prev = now;
        }
        assert!((ux[0] - 5.0 * dt * vx).abs() < 1e-12, "{}", ux[0]);
        assert!((uy[0] - 5.0 * dt * vy).abs() < 1e-12, "{}", uy[0]);
        // The particle did cross: its wrapped y is at the bottom now.
        assert!(prev.1 < 0.0);
    }
}
