//! Supervision of a pipeline's processes (for `durian launch` and `durian
//! replay`): each child runs in its own process group (a Ctrl-C at the
//! terminal reaches only the supervisor, which stops the children in
//! order), it writes its stdout and stderr whole into `logs/<name>.log`,
//! which the supervisor follows ([`output`]): its last lines are kept for
//! the report when it dies, and its last progress line feeds the status
//! line. Lines a child means for the user (the web viewer's address) are
//! passed on to the terminal as they come. A supervisor killed with -9
//! leaves no child running: the source hears of it and stops, the rest end
//! with it ([`parent_death`]). A sweep's pool runs each of its runs as such
//! a [`Process`] too.

mod output;
mod parent_death;

use crate::status_line::{self, StatusLine};
use anyhow::Context;
use output::Follower;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The source of the run (simulator or log player): its end is the run's end.
    Source,
    Analyzer,
    Viewer,
}

pub struct Process {
    pub name: String,
    pub role: Role,
    child: Child,
    output: Follower,
    pub exit: Option<ExitStatus>,
}

impl Process {
    /// `notices`: the beginnings of the child's lines that are also printed
    /// on this terminal.
    pub fn spawn(
        name: &str,
        role: Role,
        mut command: Command,
        logs: &Path,
        notices: &'static [&'static str],
    ) -> anyhow::Result<Self> {
        std::fs::create_dir_all(logs).with_context(|| logs.display().to_string())?;
        let log_path = logs.join(format!("{name}.log"));
        let log =
            std::fs::File::create(&log_path).with_context(|| log_path.display().to_string())?;
        let follow =
            std::fs::File::open(&log_path).with_context(|| log_path.display().to_string())?;
        let program = command.get_program().to_string_lossy().into_owned();
        if role == Role::Source {
            parent_death::signal_on_parent_death(&mut command, libc::SIGTERM);
        }
        let child = command
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting {name} ({program})"))?;
        Ok(Self {
            name: name.into(),
            role,
            child,
            output: Follower::start(follow, notices),
            exit: None,
        })
    }

    /// Has it exited (now or before)?
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.exit.is_none()
            && let Ok(Some(status)) = self.child.try_wait()
        {
            self.exited(status);
        }
        self.exit
    }

    /// Waits for it to exit, however long that takes.
    pub fn wait(&mut self) -> anyhow::Result<ExitStatus> {
        if let Some(status) = self.exit {
            return Ok(status);
        }
        let status = self
            .child
            .wait()
            .with_context(|| format!("waiting for {}", self.name))?;
        self.exited(status);
        Ok(status)
    }

    /// Its whole output has been read once it has exited.
    fn exited(&mut self, status: ExitStatus) {
        self.exit = Some(status);
        self.output.finish();
    }

    pub fn signal(&self, signal: i32) {
        if self.exit.is_none() {
            // SAFETY: kill(2) on our own child's pid has no memory effects.
            unsafe {
                libc::kill(self.child.id() as i32, signal);
            }
        }
    }

    pub fn last_lines(&self) -> Vec<String> {
        self.output.last_lines()
    }

    pub fn notices(&self) -> Vec<String> {
        self.output.notices()
    }

    pub fn status(&self) -> String {
        self.output.status()
    }

    /// Waits up to `limit` for it to exit.
    pub fn wait_for(&mut self, limit: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline {
            if let Some(s) = self.poll() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

/// Stops processes that each stop their own children in order (a sweep's
/// runs, each a `durian launch`): SIGINT to all at once, then waits for
/// every one, however long its own ordered stop takes (a launch killed
/// halfway would leave its children running).
pub fn interrupt_all(processes: &mut [&mut Process]) {
    for p in processes.iter() {
        p.signal(libc::SIGINT);
    }
    for p in processes.iter_mut() {
        let _ = p.wait();
    }
}

/// What became of one process.
#[derive(Debug)]
pub struct Report {
    pub name: String,
    pub status: Option<ExitStatus>,
    /// What it said for the user's terminal.
    pub notices: Vec<String>,
    /// It was still running when the pipeline was told to stop (Ctrl-C,
    /// SIGTERM): an unfinished end is the stop's doing, not its own.
    pub stopped: bool,
}

impl Report {
    pub fn ok(&self) -> bool {
        self.status.is_some_and(|s| s.success())
    }

    /// It did not finish because someone stopped it: it was running when
    /// the pipeline was told to stop, or it died of SIGINT or SIGTERM
    /// itself (a terminal's Ctrl-C reaches the whole process group, and a
    /// simulator still relaxing its packing dies of it).
    pub fn interrupted(&self) -> bool {
        !self.ok() && (self.stopped || self.status.as_ref().is_some_and(interrupted))
    }

    /// It finished but missed items of the live stream.
    pub fn degraded(&self) -> bool {
        self.status.as_ref().is_some_and(degraded)
    }
}

/// A process (an analyzer, or a pipeline of them) that finished but missed
/// items of the live stream: [`durian_analyzers::framework::EXIT_DEGRADED`].
pub fn degraded(status: &ExitStatus) -> bool {
    status.code() == Some(i32::from(durian_analyzers::framework::EXIT_DEGRADED))
}

/// A run whose processes all finished, some of them on partial data.
#[derive(Debug, thiserror::Error)]
#[error(
    "degraded: {names} missed items of the live run (their summaries list them, with complete: false); the results are partial (output in {logs})"
)]
pub struct Degraded {
    pub names: String,
    pub logs: String,
}

pub fn describe(status: &ExitStatus) -> String {
    use durian_analyzers::framework::{EXIT_DEGRADED, EXIT_NO_DATA};
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) if c == i32::from(EXIT_DEGRADED) => {
            format!("exit code {c}: it missed items of the live run")
        }
        (Some(c), _) if c == i32::from(EXIT_NO_DATA) => {
            format!("exit code {c}: its strain window held no data")
        }
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(libc::SIGINT)) => "stopped by SIGINT (Ctrl-C) before its end".into(),
        (None, Some(libc::SIGTERM)) => "stopped by SIGTERM before its end".into(),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "unknown status".into(),
    }
}

/// Whether a process ended because someone asked it to stop (Ctrl-C, or
/// SIGTERM from a scheduler) rather than by a fault of its own: a
/// simulator stopped in its relaxation dies of the signal itself.
pub fn interrupted(status: &ExitStatus) -> bool {
    use std::os::unix::process::ExitStatusExt;
    matches!(status.signal(), Some(libc::SIGINT | libc::SIGTERM))
}

/// A set of processes run until the source ends (or Ctrl-C).
pub struct Pipeline {
    pub processes: Vec<Process>,
    logs: PathBuf,
}

impl Pipeline {
    pub fn new(logs: &Path) -> Self {
        // Installs the handler now: a Ctrl-C from here on is a request.
        let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
        Self {
            processes: Vec::new(),
            logs: logs.into(),
        }
    }

    pub fn spawn(&mut self, name: &str, role: Role, command: Command) -> anyhow::Result<()> {
        self.spawn_with_notices(name, role, command, &[])
    }

    /// [`Self::spawn`], passing on the child's lines that begin with one of
    /// `notices` to this terminal.
    pub fn spawn_with_notices(
        &mut self,
        name: &str,
        role: Role,
        command: Command,
        notices: &'static [&'static str],
    ) -> anyhow::Result<()> {
        let p = Process::spawn(name, role, command, &self.logs, notices)?;
        self.processes.push(p);
        Ok(())
    }

    /// Supervises until the source and every analyzer have exited: reports
    /// processes that die, stops everything in order on Ctrl-C.
    pub fn supervise(&mut self) -> Vec<Report> {
        let mut line = StatusLine::for_people();
        let mut interrupted = false;
        let mut running_at_stop: Vec<String> = Vec::new();
        let mut source_ended_at: Option<Instant> = None;
        loop {
            for p in &mut self.processes {
                let before = p.exit.is_some();
                if let Some(status) = p.poll()
                    && !before
                    && !status.success()
                {
                    status_line::note(&format!(
                        "durian: {} ({:?}) stopped: {}",
                        p.name,
                        p.role,
                        describe(&status)
                    ));
                    for l in p.last_lines().iter().rev().take(5).rev() {
                        eprintln!("    {}: {l}", p.name);
                    }
                    if p.role != Role::Source {
                        eprintln!("durian: carrying on without {}", p.name);
                    }
                }
            }
            if !interrupted && iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
                interrupted = true;
                running_at_stop = self
                    .processes
                    .iter()
                    .filter(|p| p.exit.is_none())
                    .map(|p| p.name.clone())
                    .collect();
                eprintln!(
                    "\ndurian: stopping: the source first, then the analyzers and the viewer"
                );
                self.stop_in_order();
            }
            let source_done = self
                .processes
                .iter()
                .filter(|p| p.role == Role::Source)
                .all(|p| p.exit.is_some());
            if source_done && source_ended_at.is_none() {
                source_ended_at = Some(Instant::now());
            }
            let analyzers_done = self
                .processes
                .iter()
                .filter(|p| p.role != Role::Viewer)
                .all(|p| p.exit.is_some());
            if analyzers_done {
                // The viewer ends with the run; give it time to flush its recording.
                for p in self.processes.iter_mut().filter(|p| p.role == Role::Viewer) {
                    if p.wait_for(Duration::from_secs(20)).is_none() {
                        p.signal(libc::SIGINT);
                        if p.wait_for(Duration::from_secs(10)).is_none() {
                            p.signal(libc::SIGKILL);
                            p.wait_for(Duration::from_secs(5));
                        }
                    }
                }
                break;
            }
            // Analyzers end on the run's end record; one that hangs is stopped.
            if let Some(t) = source_ended_at
                && t.elapsed() > Duration::from_secs(120)
            {
                eprintln!(
                    "durian: processes still running 120 s after the source ended: stopping them"
                );
                self.stop_in_order();
            }
            line.update(|| self.status_line());
            std::thread::sleep(Duration::from_millis(100));
        }
        line.finish();
        self.processes
            .iter()
            .map(|p| Report {
                name: p.name.clone(),
                status: p.exit,
                notices: p.notices(),
                stopped: running_at_stop.contains(&p.name),
            })
            .collect()
    }

    /// SIGINT to the source, then (once it has written its end) to the rest.
    fn stop_in_order(&mut self) {
        for p in self.processes.iter_mut().filter(|p| p.role == Role::Source) {
            p.signal(libc::SIGINT);
            if p.wait_for(Duration::from_secs(60)).is_none() {
                p.signal(libc::SIGKILL);
                p.wait_for(Duration::from_secs(5));
            }
        }
        // Analyzers see the end record and finish by themselves.
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline
            && self
                .processes
                .iter_mut()
                .any(|p| p.role == Role::Analyzer && p.poll().is_none())
        {
            std::thread::sleep(Duration::from_millis(50));
        }
        for p in self.processes.iter_mut().filter(|p| p.role != Role::Source) {
            p.signal(libc::SIGINT);
        }
        for p in self.processes.iter_mut() {
            if p.wait_for(Duration::from_secs(20)).is_none() {
                p.signal(libc::SIGKILL);
                p.wait_for(Duration::from_secs(5));
            }
        }
    }

    fn status_line(&self) -> String {
        let mut parts = Vec::new();
        for p in &self.processes {
            let state = match p.exit {
                None => "up".to_string(),
                Some(s) if s.success() => "done".to_string(),
                Some(s) if degraded(&s) => "DEGRADED (missed items)".to_string(),
                Some(s) => format!("DIED ({})", describe(&s)),
            };
            match p.role {
                Role::Source => {
                    let s = p.status();
                    parts.insert(
                        0,
                        if s.is_empty() {
                            format!("{} {state}", p.name)
                        } else {
                            s
                        },
                    );
                }
                Role::Analyzer => parts.push(format!("{} {state}", p.name)),
                Role::Viewer => {
                    let s = p.status();
                    parts.push(format!(
                        "{} {state}{}",
                        p.name,
                        if s.is_empty() {
                            String::new()
                        } else {
                            format!(" ({s})")
                        }
                    ));
                }
            }
        }
        parts.join(" | ")
    }
}
