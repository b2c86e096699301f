//! A child told of its supervisor's death. A supervisor killed with -9
//! cannot stop its children in order, so the source hears it from the
//! kernel instead: SIGTERM, which it takes as a Ctrl-C (it stops at once
//! with a complete log and its end record). The analyzers and the viewer
//! are told nothing: as in an ordered stop they read on to the source's end
//! record (or notice the source gone) and finish by themselves.

use std::process::Command;

/// Has the kernel send `signal` to the child started by `command` when the
/// thread that starts it ends (Linux's `PR_SET_PDEATHSIG`; the supervisor
/// starts its children from its main thread, so that is its death).
#[cfg(target_os = "linux")]
pub(super) fn signal_on_parent_death(command: &mut Command, signal: libc::c_int) {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: between fork and exec the closure only makes the system calls
    // prctl(2) and getppid(2), which are async-signal-safe, and allocates
    // nothing (its errors are raw OS errors).
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, signal as libc::c_ulong, 0, 0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // A supervisor that died before the call sends nothing: the child
            // is not started.
            if libc::getppid() != parent {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
pub(super) fn signal_on_parent_death(_command: &mut Command, _signal: i32) {}
