//! The progress line of every long durian command (`sim`, `launch`,
//! `replay`, `sweep`): its pieces (strain reached, a rate, the ETA) and how
//! it is drawn. Three audiences, three ways:
//!
//! - a terminal: the line is redrawn in place every second;
//! - a file or pipe that people read (CI logs, `sweep > out`): a new line
//!   every 10 s, and only when it says something new;
//! - a supervisor reading a child's stderr (`durian launch` reads its
//!   simulator's, `durian replay` its player's): each line is a segment
//!   ended by the next `\r`, which the supervisor takes for the child's
//!   status (see `supervise`), whatever the stderr is.

use durian_sim::terminal_numbers::{num, strain};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Erases a status line being redrawn on a terminal.
const ERASE: &str = "\r\x1b[2K";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Style {
    Terminal,
    Lines,
    Segments,
}

pub struct StatusLine {
    style: Style,
    every: Duration,
    last: Option<Instant>,
    shown: String,
    drawn: bool,
}

impl StatusLine {
    /// For a command whose stderr people read: redrawn on a terminal, else
    /// a line now and then. The first line is due at once.
    pub fn for_people() -> Self {
        let terminal = std::io::stderr().is_terminal();
        Self {
            style: if terminal {
                Style::Terminal
            } else {
                Style::Lines
            },
            every: Duration::from_secs(if terminal { 1 } else { 10 }),
            last: None,
            shown: String::new(),
            drawn: false,
        }
    }

    /// For a child whose stderr a supervisor (or a terminal) reads: a
    /// `\r` segment every second, the first after a second, when there is
    /// a pace to tell.
    pub fn for_supervisor() -> Self {
        Self {
            style: Style::Segments,
            every: Duration::from_secs(1),
            last: Some(Instant::now()),
            shown: String::new(),
            drawn: false,
        }
    }

    /// Whether a line is due now (callers build one only then: the sweep
    /// reads every run's progress for it).
    pub fn due(&self) -> bool {
        self.last.is_none_or(|t| t.elapsed() >= self.every)
    }

    /// Shows the line `line` makes, if one is due.
    pub fn update(&mut self, line: impl FnOnce() -> String) {
        if !self.due() {
            return;
        }
        self.last = Some(Instant::now());
        let line = line();
        match self.style {
            Style::Terminal => eprint!("{ERASE}{line}"),
            Style::Lines if line == self.shown => return,
            Style::Lines => eprintln!("{line}"),
            // The spaces cover the end of a longer line before, on a terminal.
            Style::Segments => eprint!("\r{line}   "),
        }
        self.shown = line;
        self.drawn = true;
    }

    /// Ends the line, so that what follows starts on a line of its own (the
    /// last status stays in view).
    pub fn finish(&mut self) {
        if self.drawn && self.style != Style::Lines {
            eprintln!();
        }
        self.drawn = false;
    }
}

/// Prints `text` on a line of its own above a status line that a terminal
/// redraws (which erases the line so far, so the two do not mix).
pub fn note(text: &str) {
    let erase = if std::io::stderr().is_terminal() {
        ERASE
    } else {
        ""
    };
    eprintln!("{erase}{text}");
}

/// `strain 0.3750 / 1.5000`: reached and target, to 4 decimals.
pub fn strain_of(reached: f64, target: f64) -> String {
    format!("strain {} / {}", strain(reached), strain(target))
}

/// `1.23e6 particle-steps/s`.
pub fn rate(per_second: f64, unit: &str) -> String {
    format!("{} {unit}/s", num(per_second))
}

/// `ETA 42 s`, or `ETA ?` while there is no pace to go by.
pub fn eta(seconds: f64) -> String {
    if seconds.is_finite() && seconds >= 0.0 {
        format!("ETA {seconds:.0} s")
    } else {
        "ETA ?".into()
    }
}

/// Seconds left at the pace so far, `elapsed` for `fraction` of the work.
pub fn remaining(elapsed: f64, fraction: f64) -> f64 {
    if fraction > 0.0 {
        elapsed * (1.0 - fraction).max(0.0) / fraction
    } else {
        f64::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pieces_read_as_they_always_did() {
        assert_eq!(strain_of(0.375, 1.5), "strain 0.3750 / 1.5000");
        assert_eq!(
            rate(1234567.0, "particle-steps"),
            "1.235e6 particle-steps/s"
        );
        assert_eq!(eta(41.6), "ETA 42 s");
        assert_eq!(eta(f64::NAN), "ETA ?");
        assert_eq!(eta(f64::INFINITY), "ETA ?");
        assert_eq!(remaining(10.0, 0.25), 30.0);
        assert!(remaining(10.0, 0.0).is_nan());
    }

    #[test]
    fn lines_come_when_due_and_say_something_new() {
        let mut status = StatusLine {
            style: Style::Lines,
            every: Duration::ZERO,
            last: None,
            shown: String::new(),
            drawn: false,
        };
        assert!(status.due());
        status.update(|| "a".into());
        assert_eq!(status.shown, "a");
        let mut asked = false;
        let mut later = StatusLine::for_supervisor();
        later.update(|| {
            asked = true;
            "b".into()
        });
        assert!(!asked, "a child's first line waits for a pace");
        assert!(!later.due());
    }
}
