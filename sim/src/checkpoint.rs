//! Checkpoints: the complete dynamical state at a frame, so that a killed
//! run resumes bit for bit. A small JSON header (the step and the
//! parameters) followed by the raw f64 columns; written to a temporary file
//! and renamed, so a checkpoint on disk is always whole.

use crate::system::System;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"DURIANCK";
const VERSION: u32 = 1;

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Header {
    pub step: u64,
    pub strain: f64,
    pub n: usize,
    pub lx: f64,
    pub ly: f64,
    /// The run's parameters (the `[sim]` table), as JSON.
    pub params: serde_json::Value,
    pub run_id: String,
    pub start_time_unix_ns: i64,
    /// The adaptive integrator's counts so far (a resumed run goes on
    /// counting); absent for a fixed step and in older checkpoints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step_stats: Option<crate::rkc::StepStats>,
}

pub struct Checkpoint {
    pub header: Header,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub radius: Vec<f64>,
    pub ux: Vec<f64>,
    pub uy: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: not a durian checkpoint ({why})")]
    Format { path: PathBuf, why: String },
}

impl CheckpointError {
    /// The kind of the OS's error below this one, if it is one.
    pub fn io_kind(&self) -> Option<std::io::ErrorKind> {
        match self {
            Self::Io { error, .. } => Some(error.kind()),
            Self::Format { .. } => None,
        }
    }
}

pub fn write(path: &Path, header: &Header, sys: &System) -> Result<(), CheckpointError> {
    let io = |error| CheckpointError::Io {
        path: path.to_path_buf(),
        error,
    };
    let tmp = path.with_extension("tmp");
    let json = serde_json::to_vec(header).expect("header serialises");
    let mut out = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(io)?);
    out.write_all(MAGIC).map_err(io)?;
    out.write_all(&VERSION.to_le_bytes()).map_err(io)?;
    out.write_all(&(json.len() as u64).to_le_bytes())
        .map_err(io)?;
    out.write_all(&json).map_err(io)?;
    for col in [
        &sys.x,
        &sys.y,
        &sys.radius,
        &sys.ux,
        &sys.uy,
        &sys.vx,
        &sys.vy,
    ] {
        for v in col.iter() {
            out.write_all(&v.to_le_bytes()).map_err(io)?;
        }
    }
    let file = out.into_inner().map_err(|e| io(e.into_error()))?;
    file.sync_all().map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let io = |error| CheckpointError::Io {
        path: path.to_path_buf(),
        error,
    };
    let format = |why: &str| CheckpointError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    };
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .map_err(io)?
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() < 20 || &bytes[..8] != MAGIC {
        return Err(format("bad magic"));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != VERSION {
        return Err(format(&format!(
            "version {version}, this durian reads {VERSION}"
        )));
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().unwrap()) as usize;
    let json = bytes
        .get(20..20 + len)
        .ok_or_else(|| format("truncated header"))?;
    let header: Header = serde_json::from_slice(json).map_err(|e| format(&e.to_string()))?;
    let mut rest = &bytes[20 + len..];
    if rest.len() != 7 * 8 * header.n {
        return Err(format("truncated columns"));
    }
    let mut col = || {
        let (head, tail) = rest.split_at(8 * header.n);
        rest = tail;
        head.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect::<Vec<f64>>()
    };
    Ok(Checkpoint {
        x: col(),
        y: col(),
        radius: col(),
        ux: col(),
        uy: col(),
        vx: col(),
        vy: col(),
        header,
    })
}
