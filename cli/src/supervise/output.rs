//! A child's output. The child writes its stdout and stderr straight into
//! its log file, never into a pipe that only the supervisor reads: a child
//! that outlives a supervisor killed with -9 writes on (a pipe without its
//! reader would kill it with SIGPIPE at its next line, its log cut short
//! and its shared memory left behind). A thread of the supervisor follows
//! the file as it grows: the last lines for the report when the child dies,
//! the latest progress segment for the status line, and the lines meant for
//! the user's terminal, passed on as they come.

use crate::status_line;
use std::collections::VecDeque;
use std::fs::File;
use std::io::Read;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// How often the file is read again once the follower has reached its end.
const POLL: Duration = Duration::from_millis(25);
/// The lines kept for the report of a child that dies.
const KEPT: usize = 12;

#[derive(Default)]
struct Tail {
    lines: VecDeque<String>,
    /// The latest progress segment (`\r`-terminated lines included).
    status: String,
    /// The lines passed on to the terminal (repeated in the final summary).
    notices: Vec<String>,
}

pub(super) struct Follower {
    tail: Arc<Mutex<Tail>>,
    exited: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Follower {
    /// Follows `log` (the child's output file, opened for reading apart from
    /// the child's own descriptors); `notices`: the beginnings of the lines
    /// that are also printed on this terminal.
    pub(super) fn start(mut log: File, notices: &'static [&'static str]) -> Self {
        let tail = Arc::new(Mutex::new(Tail::default()));
        let exited = Arc::new(AtomicBool::new(false));
        let (t, done) = (tail.clone(), exited.clone());
        let thread = std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            let mut line = Vec::new();
            loop {
                // Read before the end is taken for final: once the child has
                // exited, everything it wrote is in the file.
                let finished = done.load(Ordering::Acquire);
                let n = log.read(&mut buf).unwrap_or(0);
                if n == 0 {
                    if finished {
                        break;
                    }
                    std::thread::sleep(POLL);
                    continue;
                }
                for &b in &buf[..n] {
                    if b == b'\n' || b == b'\r' {
                        let text = String::from_utf8_lossy(&line).trim().to_owned();
                        line.clear();
                        if !text.is_empty() {
                            t.lock().expect("tail").take(text, b == b'\r', notices);
                        }
                    } else {
                        line.push(b);
                    }
                }
            }
        });
        Self {
            tail,
            exited,
            thread: Some(thread),
        }
    }

    /// The child has exited: reads the rest of its output, then stops.
    pub(super) fn finish(&mut self) {
        self.exited.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    pub(super) fn last_lines(&self) -> Vec<String> {
        self.tail
            .lock()
            .expect("tail")
            .lines
            .iter()
            .cloned()
            .collect()
    }

    pub(super) fn notices(&self) -> Vec<String> {
        self.tail.lock().expect("tail").notices.clone()
    }

    pub(super) fn status(&self) -> String {
        self.tail.lock().expect("tail").status.clone()
    }
}

impl Tail {
    /// One line of output; `progress`: it ended with `\r`.
    fn take(&mut self, text: String, progress: bool, notices: &[&str]) {
        if progress {
            self.status = text;
            return;
        }
        if notices.iter().any(|n| text.starts_with(n)) {
            status_line::note(&text);
            self.notices.push(text.clone());
        }
        self.lines.push_back(text);
        if self.lines.len() > KEPT {
            self.lines.pop_front();
        }
    }
}
