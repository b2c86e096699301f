//! The summaries of a sweep's run directories, grouped by drag law and size
//! and averaged over seeds: what the report's fits and tables are made of.
//!
//! What the report uses of one finished run is its [`RunSummary`], read
//! from the run's logs and summaries once and then kept beside them as
//! `digest.json`: a study whose logs are gone (a new machine, or disk
//! freed) still reports from its runs' digests.
//!
//! [`digest_file`]: the summary and its file; [`from_files`]: reading it
//! from a run's logs; [`sweep_dir`]: a sweep's directory, run by run;
//! [`families`]: runs combined over seeds.

mod digest_file;
mod families;
mod from_files;
mod sweep_dir;

pub use digest_file::{
    CURVE_WINDOWS, Curves, DIGEST, DIGEST_VERSION, EPS_SMALL_WINDOW, Exponents, RunSummary,
    WindowCurves, WindowExponents, XI_U_WINDOW,
};
pub use families::{DGAMMA_STAR_THESIS, RatePoint, families};
pub(crate) use families::{combine, window_fit};
pub use from_files::digest;
pub use sweep_dir::{Runs, read};
