//! Why a run stopped: `RunEnd.reason_code`, kept in step with the `reason`
//! string that readers older than the code still read.

use crate::v1::{EndReason, RunEnd};
use std::fmt;

impl EndReason {
    /// As `RunEnd.reason` spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            EndReason::Unspecified => "unspecified",
            EndReason::Completed => "completed",
            EndReason::Interrupted => "interrupted",
            EndReason::Failed => "failed",
        }
    }

    /// The code of a `RunEnd.reason` string (unspecified for one not known).
    pub fn from_reason(reason: &str) -> Self {
        match reason {
            "completed" => EndReason::Completed,
            "interrupted" => EndReason::Interrupted,
            "failed" => EndReason::Failed,
            _ => EndReason::Unspecified,
        }
    }
}

impl fmt::Display for EndReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl RunEnd {
    /// An end record with both the code and the string of `reason` set;
    /// the rest is filled in with struct update syntax.
    pub fn with_reason(reason: EndReason) -> Self {
        RunEnd {
            reason: reason.as_str().into(),
            reason_code: reason.into(),
            ..Default::default()
        }
    }

    /// Why the run stopped: the code, or the `reason` string where there is
    /// none (a log written before the code existed).
    pub fn end_reason(&self) -> EndReason {
        match self.reason_code() {
            EndReason::Unspecified => EndReason::from_reason(&self.reason),
            code => code,
        }
    }

    /// [`RunEnd::end_reason`] for people: a string this reader does not
    /// know as a code is shown as it was written.
    pub fn reason_text(&self) -> &str {
        match self.end_reason() {
            EndReason::Unspecified => &self.reason,
            code => code.as_str(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn code_and_string_agree_and_old_logs_read_by_their_string() {
        for code in [
            EndReason::Completed,
            EndReason::Interrupted,
            EndReason::Failed,
        ] {
            let end = RunEnd::with_reason(code);
            assert_eq!(end.reason, code.as_str());
            assert_eq!(end.end_reason(), code);
            assert_eq!(EndReason::from_reason(code.as_str()), code);
            // Before reason_code: the string alone.
            let old = RunEnd {
                reason: code.as_str().into(),
                ..Default::default()
            };
            assert_eq!(old.end_reason(), code);
        }
        let odd = RunEnd {
            reason: "eaten by a grue".into(),
            ..Default::default()
        };
        assert_eq!(odd.end_reason(), EndReason::Unspecified);
        assert_eq!(odd.reason_text(), "eaten by a grue");
        // A code unknown to this reader (a newer writer): its string.
        let newer = RunEnd {
            reason: "completed".into(),
            reason_code: 99,
            ..Default::default()
        };
        assert_eq!(newer.end_reason(), EndReason::Completed);
    }
}
