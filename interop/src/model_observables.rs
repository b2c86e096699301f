//! A frame's observables recomputed from the stated model, as the
//! simulator computes them: stress, energy, contacts and overlaps from the
//! contact law at the dumped positions; the dissipation and the drag stress
//! from the drag law and the dumped (non-affine) velocities, or, for mean
//! drag without velocities, from the massless `v = F / b`. Pair drag
//! without velocities has no dissipation (its velocities solve the
//! contacts' drag): NaN.

use durian_schema::choices::Drag;
use durian_schema::v1::Observables;
use durian_sim::pair_drag::PairDrag;
use durian_sim::system::System;

/// The observables of `sys` (positions and model set) with the non-affine
/// `velocities` where the dump has them; step, time, strain and tilt are
/// left for the caller. `pair_drag` holds the contact network, rebuilt
/// in place.
pub fn at(
    sys: &mut System,
    drag: Drag,
    gdot: f64,
    pair_drag: &mut PairDrag,
    velocities: Option<(&[f64], &[f64])>,
) -> Observables {
    let area = sys.cell.area();
    let b = sys.b;
    let (totals, dissipation, drag_virial) = match (drag, velocities) {
        (Drag::Mean, Some((vx, vy))) => {
            let q = b * vx.iter().chain(vy).map(|v| v * v).sum::<f64>();
            (sys.forces(), q, [0.0; 3])
        }
        // Massless mean drag: v = F / b.
        (Drag::Mean, None) => {
            let totals = sys.forces();
            let q = sys.fx.iter().chain(&sys.fy).map(|f| f * f).sum::<f64>() / b;
            (totals, q, [0.0; 3])
        }
        // Pair drag: over the contacts, from the dumped velocities.
        (_, Some((vx, vy))) => {
            let totals = pair_drag.take_network(sys);
            let (q, virial) = pair_drag.contact_drag(b, gdot, |i| [vx[i], vy[i]]);
            (totals, q, virial)
        }
        // Pair drag's velocities solve the contacts' drag: not without them.
        (_, None) => (sys.forces(), f64::NAN, [f64::NAN; 3]),
    };
    Observables {
        sigma_xx: totals.virial_xx / area,
        sigma_xy: totals.virial_xy / area,
        sigma_yy: totals.virial_yy / area,
        energy: totals.energy,
        dissipation,
        gamma: dissipation / gdot,
        sigma_drag_xx: drag_virial[0] / area,
        sigma_drag_xy: drag_virial[1] / area,
        sigma_drag_yy: drag_virial[2] / area,
        contacts: totals.contacts,
        max_overlap: totals.max_overlap,
        ..Default::default()
    }
}
