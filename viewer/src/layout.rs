//! The default layout: the particles (with the cell and the colour legend);
//! the stress, pressure, energy and Gamma each in a time series of its own
//! (their scales differ by orders of magnitude); P(Gamma), the C_vy map and
//! the transverse velocity spectrum as rendered plots. Every other entity
//! stays reachable from the blueprint panel.

use durian_analyzers::dissipation::{self, Dissipation};
use durian_analyzers::framework::result_path;
use durian_analyzers::velocity_field::{self, VelocityField};
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView,
    TextDocumentView, TimePanel, TimeSeriesView, Vertical,
};

pub fn default_blueprint() -> Blueprint {
    let particles = Spatial2DView::new("particles")
        .with_origin("/")
        .with_contents(["/particles", "/cell"]);
    let legend = TextDocumentView::new("legend").with_origin("/legend");
    let series = |name: &str, path: &str| TimeSeriesView::new(name).with_origin(path).into();
    let plot = |name: &str, path: String| {
        Spatial2DView::new(name)
            .with_origin(format!("/results/{path}"))
            .into()
    };
    Blueprint::new(
        Horizontal::new([
            Vertical::new([particles.into(), legend.into()])
                .with_row_shares([5.0, 1.0])
                .into(),
            Vertical::new([
                series("sigma_xy [k/D_S^2]", "/stress/sigma_xy"),
                series("pressure [k/D_S^2]", "/stress/pressure"),
                series("energy U [k]", "/energy/U"),
                series("Gamma = Q/gdot [k]", "/dissipation/Gamma"),
            ])
            .into(),
            Vertical::new([
                plot("P(Gamma)", result_path::<Dissipation>(dissipation::P_GAMMA)),
                plot(
                    "C_vy(x, y)",
                    result_path::<VelocityField>(velocity_field::VY_CORRELATION),
                ),
                plot(
                    "S_vy along kx",
                    result_path::<VelocityField>(velocity_field::VY_SPECTRUM_KX),
                ),
            ])
            .into(),
        ])
        .with_column_shares([1.2, 1.0, 1.0]),
    )
    .with_auto_views(false)
    .with_blueprint_panel(
        BlueprintPanel::new().with_state(rerun::blueprint::components::PanelState::Collapsed),
    )
    .with_selection_panel(
        SelectionPanel::new().with_state(rerun::blueprint::components::PanelState::Collapsed),
    )
    .with_time_panel(TimePanel::new().with_timeline(crate::STRAIN_TIMELINE))
}

pub fn activation() -> BlueprintActivation {
    BlueprintActivation {
        make_active: true,
        make_default: true,
    }
}
