//! How a run is shown: the choices of a launch file's `[viewer]` table and
//! of `durian-viewer`'s flags, one definition for both (the viewer is the
//! only crate with the Rerun SDK, so these live below it).

use serde::{Deserialize, Serialize};

/// Where the viewer sends the recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ViewerMode {
    /// Connect to a running viewer, else spawn one if `rerun` and a display
    /// exist, else only save the `.rrd`.
    Auto,
    /// Stream to a running viewer over gRPC (`url`).
    Connect,
    /// Start `rerun --serve-web` on loopback and stream to it.
    Serve,
    /// Only record `view.rrd` in the run directory.
    Save,
    /// No viewer process.
    Off,
}

impl ViewerMode {
    /// The name in launch files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Connect => "connect",
            Self::Serve => "serve",
            Self::Save => "save",
            Self::Off => "off",
        }
    }
}

impl std::fmt::Display for ViewerMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The particle quantity that sets a particle's colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ColorBy {
    /// The non-affine velocity along the flow (diverging map).
    Vx,
    /// The non-affine velocity along the gradient (diverging map).
    Vy,
    /// The non-affine speed (viridis).
    Speed,
    /// The radius (viridis).
    Radius,
}

impl ColorBy {
    /// The name in launch files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Vx => "vx",
            Self::Vy => "vy",
            Self::Speed => "speed",
            Self::Radius => "radius",
        }
    }
}

impl std::fmt::Display for ColorBy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
