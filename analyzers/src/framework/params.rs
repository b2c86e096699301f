//! An analyzer's parameters: the TOML table of its `[[analyzer]]` entry (or
//! of `--param KEY=VALUE` flags) read into the analyzer's own
//! `#[serde(deny_unknown_fields)]` struct, whose `Default` holds the
//! defaults. Every error names the key it is about, so that a launch file
//! can point at the key's line.

use serde::de::DeserializeOwned;

/// An analyzer's parameters as given: a TOML table.
pub type Params = toml::Table;

/// A parameter that cannot be used, with the key it is about (None when
/// the message is about the table as a whole).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct ParamError {
    pub key: Option<String>,
    pub message: String,
}

impl ParamError {
    pub fn new(key: &str, message: impl Into<String>) -> Self {
        Self {
            key: Some(key.into()),
            message: message.into(),
        }
    }
}

/// `p` read into `T`: an unknown key, a missing one or a wrong type is an
/// error naming the key.
pub fn parse<T: DeserializeOwned>(p: &Params) -> Result<T, ParamError> {
    serde_path_to_error::deserialize(toml::Value::Table(p.clone())).map_err(|e| {
        let path = e.path().to_string();
        // toml appends the key on a line of its own; the key goes in front.
        let inner = e.into_inner().to_string();
        let first = inner.lines().next().unwrap_or_default();
        // serde names an unknown key in its message but not in the path.
        let key = if path == "." {
            p.keys()
                .find(|k| first.contains(&format!("`{k}`")))
                .cloned()
        } else {
            Some(path)
        };
        let message = match key.as_deref().and_then(|k| Some((k, p.get(k)?))) {
            Some((k, value)) => format!("{k} = {value}: {first}"),
            None => first.to_owned(),
        };
        ParamError { key, message }
    })
}

/// The steady-state window of the thesis (strain 0.5 to 1.5), the default of
/// every analyzer that averages over one.
pub const STEADY_FROM: f64 = 0.5;
pub const STEADY_TO: f64 = 1.5;

/// `from < to`, or an error naming `from`.
pub fn check_window(from: f64, to: f64) -> Result<(), ParamError> {
    if to.partial_cmp(&from) != Some(std::cmp::Ordering::Greater) {
        return Err(ParamError::new(
            "from",
            format!("the steady-state window from = {from} to = {to} is empty"),
        ));
    }
    Ok(())
}

/// `stride` (use every stride-th frame) of at least 1.
pub fn check_stride(stride: u64) -> Result<(), ParamError> {
    if stride < 1 {
        return Err(ParamError::new(
            "stride",
            format!("stride = {stride}: use every stride-th frame, at least 1"),
        ));
    }
    Ok(())
}

/// Histogram bins per decade, at least 1.
pub fn check_bins_per_decade(bins: usize) -> Result<(), ParamError> {
    // The histograms span 24 decades: beyond this a typo asks for gigabytes.
    const MAX: usize = 10_000;
    if !(1..=MAX).contains(&bins) {
        return Err(ParamError::new(
            "bins_per_decade",
            format!("bins_per_decade = {bins}: need 1 to {MAX}"),
        ));
    }
    Ok(())
}

/// The parameters of an analyzer that histograms a quantity over the
/// steady-state window (dissipation, velocity).
#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HistogramWindow {
    /// The steady-state window, in strain.
    pub from: f64,
    pub to: f64,
    /// Logarithmic histogram bins per decade.
    pub bins_per_decade: usize,
}

impl Default for HistogramWindow {
    fn default() -> Self {
        Self {
            from: STEADY_FROM,
            to: STEADY_TO,
            bins_per_decade: 10,
        }
    }
}

impl HistogramWindow {
    /// The window and the bins, checked.
    pub fn check(self) -> Result<Self, ParamError> {
        check_window(self.from, self.to)?;
        check_bins_per_decade(self.bins_per_decade)?;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Example {
        from: f64,
        stride: u64,
    }

    impl Default for Example {
        fn default() -> Self {
            Self {
                from: 0.5,
                stride: 1,
            }
        }
    }

    fn table(text: &str) -> Params {
        text.parse().unwrap()
    }

    #[test]
    fn defaults_integers_for_floats_and_errors_that_name_the_key() {
        let e: Example = parse(&table("")).unwrap();
        assert_eq!((e.from, e.stride), (0.5, 1));
        let e: Example = parse(&table("from = 1\nstride = 3")).unwrap();
        assert_eq!((e.from, e.stride), (1.0, 3));
        let err = parse::<Example>(&table("from = \"late\"")).unwrap_err();
        assert_eq!(err.key.as_deref(), Some("from"), "{err}");
        assert!(err.message.starts_with("from = \"late\": "), "{err}");
        let err = parse::<Example>(&table("form = 1")).unwrap_err();
        assert_eq!(err.key.as_deref(), Some("form"), "{err}");
        assert!(err.message.contains("`form`"), "{err}");
        assert_eq!(
            check_window(1.0, 0.5).unwrap_err().key.as_deref(),
            Some("from")
        );
    }
}
