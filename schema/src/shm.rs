//! The layout of a frame in shared memory.
//!
//! A live frame is one iceoryx2 sample: a [`FrameHeader`] as the user header
//! and a slice of [`Particle`]s as the payload. The types are `#[repr(C)]`
//! with explicit type names, so every process that links this crate agrees on
//! them, and they convert losslessly to and from the protobuf [`Frame`].

use crate::v1::Frame;
use iceoryx2::prelude::ZeroCopySend;

/// Longest run id or drag name a shared-memory header carries.
pub const MAX_NAME: usize = 64;

/// A fixed-capacity UTF-8 string that can live in shared memory.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("durian.v1.shm.Name")]
pub struct Name {
    len: u32,
    bytes: [u8; MAX_NAME],
}

impl Name {
    pub fn new(s: &str) -> Result<Self, ShmError> {
        if s.len() > MAX_NAME {
            return Err(ShmError::NameTooLong(s.to_owned()));
        }
        let mut bytes = [0u8; MAX_NAME];
        bytes[..s.len()].copy_from_slice(s.as_bytes());
        Ok(Self {
            len: s.len() as u32,
            bytes,
        })
    }

    pub fn as_str(&self) -> &str {
        let len = (self.len as usize).min(MAX_NAME);
        // A header written by another process is only trusted as far as UTF-8 goes.
        std::str::from_utf8(&self.bytes[..len]).unwrap_or("<invalid utf-8>")
    }

    /// The name, if it is one: a length within the bytes, and UTF-8.
    pub fn checked(&self) -> Result<&str, ShmError> {
        let len = self.len as usize;
        if len > MAX_NAME {
            return Err(ShmError::Garbage(format!(
                "a name of {len} bytes (at most {MAX_NAME} fit)"
            )));
        }
        std::str::from_utf8(&self.bytes[..len])
            .map_err(|e| ShmError::Garbage(format!("a name that is not UTF-8 ({e})")))
    }
}

impl Default for Name {
    fn default() -> Self {
        Self {
            len: 0,
            bytes: [0; MAX_NAME],
        }
    }
}

impl std::fmt::Debug for Name {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// Everything of a frame but its particles; field meanings as in `Frame`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("durian.v1.shm.FrameHeader")]
pub struct FrameHeader {
    /// Position of this sample in its stream (0, 1, 2, ...): gaps are dropped frames.
    pub sequence: u64,
    pub step: u64,
    /// Number of particles in the payload slice.
    pub n: u64,
    pub time: f64,
    pub strain: f64,
    pub tilt: f64,
    pub lx: f64,
    pub ly: f64,
    pub shear_rate: f64,
    pub sigma_xx: f64,
    pub sigma_xy: f64,
    pub sigma_yy: f64,
    pub energy: f64,
    pub dissipation: f64,
    pub run_id: Name,
    pub drag: Name,
}

/// One particle of a frame; field meanings as in the `Frame` columns.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("durian.v1.shm.Particle")]
pub struct Particle {
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub ux: f64,
    pub uy: f64,
    pub radius: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ShmError {
    #[error("name {0:?} is longer than the {MAX_NAME} bytes a shared-memory header holds")]
    NameTooLong(String),
    #[error("frame column `{column}` has {len} entries but the frame has {n} particles")]
    ColumnLength {
        column: &'static str,
        len: usize,
        n: usize,
    },
    #[error("the shared-memory slice holds {slice} particles but the header says {header}")]
    SliceLength { slice: usize, header: u64 },
    /// A value no simulator writes: the record is refused, not trusted.
    #[error("the shared-memory record holds {0}")]
    Garbage(String),
}

/// `Ok` if every value is finite (and `positive` ones above zero, the
/// `non_negative` ones not below): the simulator stops before it would
/// emit anything else, so a record that breaks this was not written by one.
fn check_values(
    values: &[(&str, f64)],
    positive: &[&str],
    non_negative: &[&str],
) -> Result<(), ShmError> {
    for &(name, v) in values {
        let ok = v.is_finite()
            && !(positive.contains(&name) && v <= 0.0)
            && !(non_negative.contains(&name) && v < 0.0);
        if !ok {
            return Err(ShmError::Garbage(format!("{name} = {v}")));
        }
    }
    Ok(())
}

/// The header of `frame`, after checking that every column has one entry
/// per particle (`sequence` is left 0 for the publisher to set).
pub fn header_of(frame: &Frame) -> Result<FrameHeader, ShmError> {
    let mut header = FrameHeader::default();
    write_shm(frame, &mut header, &mut []).or_else(|e| match e {
        // Only the (empty) slice is the wrong length: the frame is fine.
        ShmError::SliceLength { .. } => Ok(()),
        e => Err(e),
    })?;
    Ok(header)
}

/// Particle `i` of `frame` (columns already checked by [`header_of`]).
#[inline]
pub fn particle(frame: &Frame, i: usize) -> Particle {
    Particle {
        x: frame.x[i],
        y: frame.y[i],
        vx: frame.vx[i],
        vy: frame.vy[i],
        ux: frame.ux[i],
        uy: frame.uy[i],
        radius: frame.radius[i],
    }
}

/// Writes `frame` into a header and a particle slice of exactly `frame.x.len()`
/// entries (e.g. a loaned iceoryx2 sample), without allocating.
pub fn write_shm(
    frame: &Frame,
    header: &mut FrameHeader,
    particles: &mut [Particle],
) -> Result<(), ShmError> {
    let n = frame.x.len();
    let columns: [(&'static str, &[f64]); 7] = [
        ("x", &frame.x),
        ("y", &frame.y),
        ("vx", &frame.vx),
        ("vy", &frame.vy),
        ("ux", &frame.ux),
        ("uy", &frame.uy),
        ("radius", &frame.radius),
    ];
    for (column, values) in columns {
        if values.len() != n {
            return Err(ShmError::ColumnLength {
                column,
                len: values.len(),
                n,
            });
        }
    }
    *header = FrameHeader {
        sequence: header.sequence,
        step: frame.step,
        n: n as u64,
        time: frame.time,
        strain: frame.strain,
        tilt: frame.tilt,
        lx: frame.lx,
        ly: frame.ly,
        shear_rate: frame.shear_rate,
        sigma_xx: frame.sigma_xx,
        sigma_xy: frame.sigma_xy,
        sigma_yy: frame.sigma_yy,
        energy: frame.energy,
        dissipation: frame.dissipation,
        run_id: Name::new(&frame.run_id)?,
        drag: Name::new(&frame.drag)?,
    };
    if particles.len() != n {
        return Err(ShmError::SliceLength {
            slice: particles.len(),
            header: n as u64,
        });
    }
    for (i, p) in particles.iter_mut().enumerate() {
        *p = particle(frame, i);
    }
    Ok(())
}

/// Fills `frame` from shared memory, reusing its column buffers.
pub fn read_shm(
    header: &FrameHeader,
    particles: &[Particle],
    frame: &mut Frame,
) -> Result<(), ShmError> {
    if particles.len() as u64 != header.n {
        return Err(ShmError::SliceLength {
            slice: particles.len(),
            header: header.n,
        });
    }
    let h = header;
    check_values(
        &[
            ("time", h.time),
            ("strain", h.strain),
            ("tilt", h.tilt),
            ("lx", h.lx),
            ("ly", h.ly),
            ("shear_rate", h.shear_rate),
            ("sigma_xx", h.sigma_xx),
            ("sigma_xy", h.sigma_xy),
            ("sigma_yy", h.sigma_yy),
            ("energy", h.energy),
            ("dissipation", h.dissipation),
        ],
        &["lx", "ly"],
        &["shear_rate"],
    )?;
    let (run_id, drag) = (h.run_id.checked()?, h.drag.checked()?);
    for (i, p) in particles.iter().enumerate() {
        let values = [
            ("x", p.x),
            ("y", p.y),
            ("vx", p.vx),
            ("vy", p.vy),
            ("ux", p.ux),
            ("uy", p.uy),
            ("radius", p.radius),
        ];
        check_values(&values, &["radius"], &[])
            .map_err(|e| ShmError::Garbage(format!("particle {i}: {e}")))?;
    }
    frame.run_id.clear();
    frame.run_id.push_str(run_id);
    frame.drag.clear();
    frame.drag.push_str(drag);
    frame.step = header.step;
    frame.time = header.time;
    frame.strain = header.strain;
    frame.tilt = header.tilt;
    frame.lx = header.lx;
    frame.ly = header.ly;
    frame.shear_rate = header.shear_rate;
    frame.sigma_xx = header.sigma_xx;
    frame.sigma_xy = header.sigma_xy;
    frame.sigma_yy = header.sigma_yy;
    frame.energy = header.energy;
    frame.dissipation = header.dissipation;
    macro_rules! column {
        ($($field:ident),*) => {$(
            frame.$field.clear();
            frame.$field.extend(particles.iter().map(|p| p.$field));
        )*};
    }
    column!(x, y, vx, vy, ux, uy, radius);
    Ok(())
}

/// The per-step scalars (`Observables`) as one fixed record.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("durian.v1.shm.ObservablesRecord")]
pub struct ObservablesRecord {
    pub step: u64,
    pub contacts: u64,
    pub time: f64,
    pub strain: f64,
    pub tilt: f64,
    pub sigma_xx: f64,
    pub sigma_xy: f64,
    pub sigma_yy: f64,
    pub energy: f64,
    pub dissipation: f64,
    pub gamma: f64,
    pub max_overlap: f64,
    pub sigma_drag_xx: f64,
    pub sigma_drag_xy: f64,
    pub sigma_drag_yy: f64,
    pub steps_taken: u64,
    pub steps_rejected: u64,
    pub force_evaluations: u64,
    pub step_dt: f64,
    pub solver_iterations: u64,
    pub solver_residual: f64,
    pub velocity_solves: u64,
    /// The record's number on the bus, from 0 for each publisher (left 0
    /// for the publisher to set): a reader that sees it jump has missed
    /// records. Not part of `Observables` (a log has every record).
    pub sequence: u64,
}

/// The two conversions between `Observables` and `ObservablesRecord`, from
/// one list of their (same-named) fields.
macro_rules! observables_record_fields {
    ($($field:ident),* $(,)?) => {
        impl From<&crate::v1::Observables> for ObservablesRecord {
            fn from(o: &crate::v1::Observables) -> Self {
                Self { $($field: o.$field,)* sequence: 0 }
            }
        }

        impl From<&ObservablesRecord> for crate::v1::Observables {
            fn from(o: &ObservablesRecord) -> Self {
                Self { $($field: o.$field),* }
            }
        }
    };
}

observables_record_fields!(
    step,
    contacts,
    time,
    strain,
    tilt,
    sigma_xx,
    sigma_xy,
    sigma_yy,
    energy,
    dissipation,
    gamma,
    max_overlap,
    sigma_drag_xx,
    sigma_drag_xy,
    sigma_drag_yy,
    steps_taken,
    steps_rejected,
    force_evaluations,
    step_dt,
    solver_iterations,
    solver_residual,
    velocity_solves,
);

impl ObservablesRecord {
    /// The observables, if the record is one a simulator wrote (every
    /// value finite): what a reader of the bus takes, never the record
    /// unchecked.
    pub fn checked(&self) -> Result<crate::v1::Observables, ShmError> {
        let o = self;
        check_values(
            &[
                ("time", o.time),
                ("strain", o.strain),
                ("tilt", o.tilt),
                ("sigma_xx", o.sigma_xx),
                ("sigma_xy", o.sigma_xy),
                ("sigma_yy", o.sigma_yy),
                ("energy", o.energy),
                ("dissipation", o.dissipation),
                ("gamma", o.gamma),
                ("max_overlap", o.max_overlap),
                ("sigma_drag_xx", o.sigma_drag_xx),
                ("sigma_drag_xy", o.sigma_drag_xy),
                ("sigma_drag_yy", o.sigma_drag_yy),
                ("step_dt", o.step_dt),
                ("solver_residual", o.solver_residual),
            ],
            &[],
            &[],
        )
        .map_err(|e| ShmError::Garbage(format!("observables with {e}")))?;
        Ok(o.into())
    }
}

/// A frame as an owned header and particle vector (tests, and small copies).
pub fn to_shm(frame: &Frame) -> Result<(FrameHeader, Vec<Particle>), ShmError> {
    let mut header = FrameHeader::default();
    let mut particles = vec![Particle::default(); frame.x.len()];
    write_shm(frame, &mut header, &mut particles)?;
    Ok((header, particles))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_frame(n: usize) -> Frame {
        let col = |k: f64| {
            (0..n)
                .map(|i| k * (i as f64 + 0.25).sin())
                .collect::<Vec<_>>()
        };
        Frame {
            run_id: "run-α-42".into(),
            step: 123_456_789_012,
            time: 1234.5,
            strain: 1.2345,
            tilt: -19.75,
            lx: 40.0,
            ly: 40.0,
            shear_rate: 1e-3,
            drag: "pair".into(),
            sigma_xx: 1e-3,
            sigma_xy: f64::MIN_POSITIVE,
            sigma_yy: -0.0,
            energy: 3.0,
            dissipation: f64::EPSILON,
            x: col(20.0),
            y: col(-20.0),
            vx: col(1e-5),
            vy: col(-3e-7),
            ux: col(1e3),
            uy: col(-1e-12),
            radius: (0..n).map(|i| if i % 2 == 0 { 0.5 } else { 0.7 }).collect(),
        }
    }

    #[test]
    fn round_trip_is_lossless() {
        let frame = sample_frame(1240);
        let (header, particles) = to_shm(&frame).unwrap();
        assert_eq!(header.n, 1240);
        let mut back = Frame::default();
        read_shm(&header, &particles, &mut back).unwrap();
        assert_eq!(back, frame);
        // Bit-for-bit, including the sign of zero.
        assert_eq!(back.sigma_yy.to_bits(), frame.sigma_yy.to_bits());
    }

    #[test]
    fn reading_reuses_buffers_and_overwrites_stale_data() {
        let mut back = sample_frame(50);
        let frame = sample_frame(7);
        let (header, particles) = to_shm(&frame).unwrap();
        read_shm(&header, &particles, &mut back).unwrap();
        assert_eq!(back, frame);
    }

    #[test]
    fn inconsistent_frames_are_refused() {
        let mut frame = sample_frame(10);
        frame.vy.pop();
        assert_eq!(
            to_shm(&frame).unwrap_err(),
            ShmError::ColumnLength {
                column: "vy",
                len: 9,
                n: 10
            }
        );
        let mut frame = sample_frame(3);
        frame.run_id = "x".repeat(MAX_NAME + 1);
        assert!(matches!(to_shm(&frame), Err(ShmError::NameTooLong(_))));
        let (header, particles) = to_shm(&sample_frame(4)).unwrap();
        assert!(read_shm(&header, &particles[..3], &mut Frame::default()).is_err());
    }

    #[test]
    fn layout_is_stable() {
        // Other processes map these bytes: the sizes are part of the contract.
        assert_eq!(std::mem::size_of::<Particle>(), 56);
        assert_eq!(std::mem::size_of::<Name>(), 68);
        assert_eq!(std::mem::size_of::<FrameHeader>(), 14 * 8 + 2 * 68);
        // (python/src/durian/bus.py mirrors it.)
        assert_eq!(std::mem::size_of::<ObservablesRecord>(), 184);
    }
}
