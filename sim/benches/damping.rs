//! The damping ratio a mass gives pair drag's modes, for the mass scan
//! (bench/pair_drag/mass_scan): for each size (default 1240 4960), the FIRE
//! packing of seed 1 sheared by massless pair drag (RKC) at gdot = 1e-3 to
//! strain 0.3, then the drag and stiffness of its stiffest mode (of M^-1 H)
//! and of the box's longest shear wave, and `zeta = c / (2 sqrt(m k))` of
//! both at m = 1e-3 .. 1.
//!
//!     cargo bench --profile release -p durian-sim --bench damping [-- N ...]

use durian_schema::choices::Drag;
use durian_sim::SimParams;
use durian_sim::mean_drag::Integrator;
use durian_sim::stability::pair_drag_modes;

mod common;
use common::{relaxed_packing, shear};

const MASSES: [f64; 4] = [1e-3, 1e-2, 1e-1, 1.0];

fn main() {
    let mut sizes: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    if sizes.is_empty() {
        sizes = vec![1240, 4960];
    }
    println!("| N | mode | drag c | stiffness k | k / c | zeta at m = 1e-3 | 1e-2 | 1e-1 | 1 |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for n in sizes {
        let p = SimParams {
            n: Some(n),
            drag: Drag::Pair,
            shear_rate: 1e-3,
            threads: Some(2),
            checkpoint_strain: 0.0,
            ..Default::default()
        };
        let res = p.resolve().unwrap();
        let start = relaxed_packing(&p, res.n, res.l);
        let (sheared, _, _) = shear(&p, (Drag::Pair, Integrator::Rkc), start, 0.0, 0.3);
        let (stiffest, wave) = pair_drag_modes(&sheared, p.regularization);
        for (name, m) in [
            ("stiffest of M^-1 H", stiffest),
            ("longest shear wave", wave),
        ] {
            let zetas: Vec<String> = MASSES
                .iter()
                .map(|&mass| format!("{:.3}", m.damping_ratio(mass)))
                .collect();
            println!(
                "| {n} | {name} | {:.4} | {:.4} | {:.4} | {} |",
                m.drag,
                m.stiffness,
                m.stiffness / m.drag,
                zetas.join(" | ")
            );
        }
    }
}
