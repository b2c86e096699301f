//! An analyzer's parameters: the TOML table of its `[[analyzer]]` entry (or
//! of `--param KEY=VALUE` flags) read into the analyzer's own
//! `#[serde(deny_unknown_fields)]` struct, whose `Default` holds the
//! defaults. Every error names the key it is about, so that a launch file
//! can point at the key's line.

use serde::Serialize;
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

/// One key of an analyzer's parameters as the guide's tables show it: its
/// default comes from the type (`Default`), its unit and meaning from here.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    pub name: &'static str,
    /// The unit of the value ("strain", "1/small diameter"), or "" for a
    /// count or a switch.
    pub unit: &'static str,
    pub about: &'static str,
    /// Where the key's default lies in the run analysed, for the window
    /// keys whose default follows the run; None: the type's `Default`.
    pub from_run: Option<FromRun>,
}

impl Key {
    pub const fn new(name: &'static str, unit: &'static str, about: &'static str) -> Self {
        Self {
            name,
            unit,
            about,
            from_run: None,
        }
    }

    const fn following(self, at: FromRun) -> Self {
        Self {
            from_run: Some(at),
            ..self
        }
    }
}

/// The default of a window key in a run sheared from strain `initial` to
/// `target`: its last two thirds, which is the thesis's steady state 0.5 ..
/// 1.5 for the default shear to 1.5, and still a window with frames in it
/// for a shortened run (the first thing a newcomer tries).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FromRun {
    /// A third of the way through the shear.
    Third,
    /// The run's end.
    End,
}

impl FromRun {
    pub fn strain(self, initial: f64, target: f64) -> f64 {
        match self {
            // Twelve digits keep the start as a user would write it (0.1 of
            // a run to 0.3, not 0.09999999999999999).
            Self::Third => {
                let at = initial + (target - initial) / 3.0;
                format!("{at:.11e}").parse().unwrap_or(at)
            }
            // The end exactly: the target is the strain of the run's last
            // record (initial + gdot dt steps, 0.30000000000000004 for 0.3),
            // which a rounded end would leave out.
            Self::End => target,
        }
    }

    fn describe(self) -> &'static str {
        match self {
            Self::Third => "a third into the run (0.5 of a shear to 1.5)",
            Self::End => "the run's end (1.5 of a shear to 1.5)",
        }
    }
}

/// `p` with each window key it leaves out set from the run sheared from
/// `initial` to `target` ([`FromRun`]); a run whose end is not known
/// (`target <= initial`, e.g. some imports) keeps the types' defaults. A
/// window the run cannot fill is an error naming the key given: a start at
/// or past the run's end, or an end before the start the run gives.
pub fn fit_to_run(
    p: &Params,
    keys: &[Key],
    initial: f64,
    target: f64,
) -> Result<Params, ParamError> {
    let mut fitted = p.clone();
    if !(target.is_finite() && initial.is_finite() && target > initial) {
        return Ok(fitted);
    }
    let given = |name: &str| match p.get(name) {
        Some(toml::Value::Float(v)) => Some(*v),
        Some(toml::Value::Integer(v)) => Some(*v as f64),
        _ => None,
    };
    let leave_out = "or leave the window's keys out: it then follows the run (its last two thirds)";
    for key in keys {
        let Some(at) = key.from_run else { continue };
        match given(key.name) {
            Some(value) if at == FromRun::Third && value >= target => {
                return Err(ParamError::new(
                    key.name,
                    format!(
                        "{} = {value}: the run ends at strain {target}, so this window holds no frame; \
                         give {} below {target}, {leave_out}",
                        key.name, key.name
                    ),
                ));
            }
            Some(_) => {}
            None => {
                fitted.insert(
                    key.name.into(),
                    toml::Value::Float(at.strain(initial, target)),
                );
            }
        }
    }
    // An end given without a start, before the start the run gives.
    let start = keys.iter().find(|k| k.from_run == Some(FromRun::Third));
    let end = keys.iter().find(|k| k.from_run == Some(FromRun::End));
    if let (Some(start), Some(end)) = (start, end)
        && let (None, Some(to)) = (given(start.name), given(end.name))
    {
        let from = FromRun::Third.strain(initial, target);
        if to <= from {
            return Err(ParamError::new(
                end.name,
                format!(
                    "{} = {to}: the window's start follows the run, {} = {from} (a third into it), \
                     so this window is empty; give {} too, {leave_out}",
                    end.name, start.name, start.name
                ),
            ));
        }
    }
    Ok(fitted)
}

/// Parameters that say what their keys mean. `KEYS` lists every key of the
/// struct in its order (a test holds them equal to the serialised
/// default's), so that the guide's parameter tables, generated from these,
/// cannot drift from the code.
pub trait Documented: Default + Serialize {
    const KEYS: &'static [Key];
}

/// `P`'s defaults as a TOML table.
pub fn default_table<P: Documented>() -> Params {
    Params::try_from(P::default()).expect("parameters serialise as a TOML table")
}

/// Each of `keys` with its default as the guide shows it: where it follows
/// the run, what it follows; else its value in `defaults` (`(none)` if
/// that has none).
pub fn documented(keys: &[Key], defaults: &Params) -> Vec<(Key, String)> {
    keys.iter()
        .map(|key| {
            let value = match key.from_run {
                Some(at) => at.describe().to_owned(),
                None => defaults
                    .get(key.name)
                    .map_or_else(|| "(none)".to_owned(), |v| format!("`{v}`")),
            };
            (*key, value)
        })
        .collect()
}

/// The keys of the steady-state window.
pub const FROM: Key = Key::new(
    "from",
    "strain",
    "the window analysed starts at this strain",
)
.following(FromRun::Third);
pub const TO: Key =
    Key::new("to", "strain", "the window analysed ends at this strain").following(FromRun::End);
/// `to` of the analyzers whose default is the rest of the run.
pub const TO_OPEN: Key = Key::new(
    "to",
    "strain",
    "frames after this strain are not used (inf: to the end of the run)",
);
pub const STRIDE: Key = Key::new("stride", "", "use every stride-th frame of the window");
pub const BINS_PER_DECADE: Key = Key::new(
    "bins_per_decade",
    "",
    "logarithmic histogram bins per decade",
);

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
#[derive(Clone, Debug, serde::Deserialize, Serialize)]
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

impl Documented for HistogramWindow {
    const KEYS: &'static [Key] = &[FROM, TO, BINS_PER_DECADE];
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
