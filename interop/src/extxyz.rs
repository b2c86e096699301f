//! A durian log as extended XYZ, the format OVITO and ASE read: one block
//! per frame,
//!
//! ```text
//! N
//! Lattice="L 0 0 tilt L 0 0 0 1" Origin="..." Properties=id:I:1:pos:R:3:radius:R:1:velo:R:3:nonaffine_displacement:R:3 Time=... Strain=... Step=... pbc="T T F"
//! 1 x y 0 R vx vy 0 ux uy 0
//! ```
//!
//! The lattice is the frame's sheared cell (`d1 = (L, 0)`, `d2 = (tilt,
//! L)`, a unit third vector for the 2D slab), its origin the corner, so
//! that the cell sits centred on 0 as durian's positions do. Velocities are
//! the non-affine ones; `nonaffine_displacement` is the cumulative `u` of
//! the frame. Numbers are written in the shortest form that reads back to
//! the same f64.

use durian_schema::mcap_log::{LogError, LogMessage, LogReader};
use durian_schema::v1::Frame;
use std::io::Write;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{0}")]
    Log(#[from] LogError),
    #[error("writing {path}: {error}")]
    Write { path: String, error: std::io::Error },
    #[error("the strain window {0}..{1} holds no frame of the log (its frames span {2}..{3})")]
    Empty(f64, f64, f64, f64),
}

/// What an export wrote.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExportSummary {
    pub frames: u64,
    pub particles: u64,
    /// A log cut short (killed run) is exported up to where it ends.
    pub complete: bool,
}

/// Writes the frames of `log` with strain in `window` (all where None).
pub fn export(
    log: &Path,
    window: Option<(f64, f64)>,
    out: &Path,
) -> Result<ExportSummary, ExportError> {
    let mut reader = LogReader::open(log)?;
    let ids = reader.run_info()?.particle_ids.clone();
    let werr = |error| ExportError::Write {
        path: out.display().to_string(),
        error,
    };
    let mut w = std::io::BufWriter::new(std::fs::File::create(out).map_err(werr)?);
    let (mut frames, mut particles) = (0u64, 0u64);
    let mut span = (f64::INFINITY, f64::NEG_INFINITY);
    while let Some(entry) = reader.next_entry() {
        let LogMessage::Frame(f) = entry?.message else {
            continue;
        };
        span = (span.0.min(f.strain), span.1.max(f.strain));
        if window.is_some_and(|(a, b)| f.strain < a || f.strain > b) {
            continue;
        }
        write_frame(&mut w, &f, &ids).map_err(werr)?;
        frames += 1;
        particles = f.x.len() as u64;
    }
    w.flush().map_err(werr)?;
    if frames == 0 {
        let (a, b) = window.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        let _ = std::fs::remove_file(out);
        return Err(ExportError::Empty(a, b, span.0, span.1));
    }
    Ok(ExportSummary {
        frames,
        particles,
        complete: reader.is_complete(),
    })
}

fn write_frame(w: &mut impl Write, f: &Frame, ids: &[u64]) -> std::io::Result<()> {
    let (l, ly, tilt) = (f.lx, f.ly, f.tilt);
    writeln!(w, "{}", f.x.len())?;
    writeln!(
        w,
        "Lattice=\"{l:?} 0 0 {tilt:?} {ly:?} 0 0 0 1\" Origin=\"{:?} {:?} -0.5\" \
         Properties=id:I:1:pos:R:3:radius:R:1:velo:R:3:nonaffine_displacement:R:3 \
         Time={:?} Strain={:?} Step={} pbc=\"T T F\"",
        -0.5 * (l + tilt),
        -0.5 * ly,
        f.time,
        f.strain,
        f.step
    )?;
    for i in 0..f.x.len() {
        let id = ids.get(i).copied().unwrap_or(i as u64 + 1);
        writeln!(
            w,
            "{id} {:?} {:?} 0 {:?} {:?} {:?} 0 {:?} {:?} 0",
            f.x[i], f.y[i], f.radius[i], f.vx[i], f.vy[i], f.ux[i], f.uy[i]
        )?;
    }
    Ok(())
}
