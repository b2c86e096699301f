//! The default layout: the particles (with the cell and the colour
//! legend) and the stress beside P(Gamma), C_vy and the transverse velocity
//! spectrum, all in view at once; every other entity stays reachable from
//! the blueprint panel.

use rerun::blueprint::{
    BarChartView, Blueprint, BlueprintActivation, Horizontal, Spatial2DView, TextDocumentView,
    TimeSeriesView, Vertical,
};

pub fn default_blueprint() -> Blueprint {
    let particles = Spatial2DView::new("particles")
        .with_origin("/")
        .with_contents(["/particles", "/cell"]);
    let legend = TextDocumentView::new("legend").with_origin("/legend");
    let stress = TimeSeriesView::new("stress").with_origin("/stress");
    let energy =
        TimeSeriesView::new("energy, Gamma").with_contents(["/energy/**", "/dissipation/**"]);
    let p_gamma =
        BarChartView::new("P(Gamma) (x: log10 Gamma)").with_origin("/results/dissipation/p_gamma");
    let c_vy =
        Spatial2DView::new("C_vy(x, y)").with_origin("/results/velocity_field/vy/correlation");
    let s_vy = Spatial2DView::new("S_vy along kx (log10-log10)")
        .with_origin("/results/velocity_field/vy/spectrum_kx");
    Blueprint::new(Horizontal::new([
        Vertical::new([particles.into(), legend.into()])
            .with_row_shares([5.0, 1.0])
            .into(),
        Vertical::new([stress.into(), energy.into()]).into(),
        Vertical::new([p_gamma.into(), c_vy.into(), s_vy.into()]).into(),
    ]))
    .with_auto_views(false)
}

pub fn activation() -> BlueprintActivation {
    BlueprintActivation {
        make_active: true,
        make_default: true,
    }
}
