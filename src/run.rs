//! A training run's folder and process, shared by both trainers (`zoo train`, `zoo expert`):
//! one writer per folder, a clean stop on SIGTERM or SIGINT, the checkpoint names, the metrics
//! file and the progress bar.
//!
//! Schedulers (Slurm, Kubernetes, systemd) stop a job with SIGTERM and a grace period before
//! SIGKILL. The first SIGTERM or SIGINT only asks the trainer to stop: it finishes the
//! iteration it is in, writes its checkpoint and metrics, and exits with 128 + the signal's
//! number, so that nothing mistakes the run for a finished one. A second signal, a second or
//! more after the first, ends the process at once.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI32, AtomicU64, Ordering};

use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};

/// Exit status of a process that found its run folder in use (EX_TEMPFAIL: try again later).
pub const EXIT_BUSY: u8 = 75;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(
        "{dir} is in use by another zoo process{}; wait for it to finish or stop it (kill -TERM), then resume",
        pid.map(|p| format!(" (pid {p})")).unwrap_or_default()
    )]
    Busy { dir: String, pid: Option<u32> },
    #[error("stopped by {} at iteration {iteration}; `--resume` continues it", signal_name(*signal))]
    Stopped { signal: i32, iteration: usize },
    #[error("cannot lock {dir}: {source}")]
    Lock { dir: String, source: std::io::Error },
    #[error("stopped by {}: {stopped} runs were stopped with their checkpoints written; run the same command again to resume them", signal_name(*signal))]
    GridStopped { signal: i32, stopped: usize },
}

impl RunError {
    /// The process exit status that says what happened.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::Busy { .. } => EXIT_BUSY,
            RunError::Stopped { signal, .. } | RunError::GridStopped { signal, .. } => 128 + *signal as u8,
            RunError::Lock { .. } => 1,
        }
    }
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        PARENT_DIED => "the death of its grid",
        _ => "a signal",
    }
}

/// An exclusive `flock` on `<dir>/.lock`, held as long as this value lives. The kernel drops it
/// when the process dies, however it dies, so a killed run never leaves a stale lock.
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Takes the folder's lock at once, or says who holds it. Writes nothing else.
    pub fn acquire(dir: &Path) -> Result<Self, RunError> {
        let shown = dir.display().to_string();
        let lock_err = |source| RunError::Lock { dir: shown.clone(), source };
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(dir.join(".lock"))
            .map_err(lock_err)?;
        // SAFETY: flock on a file descriptor this function owns.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                return Err(RunError::Busy { dir: shown, pid: text.trim().parse().ok() });
            }
            return Err(lock_err(err));
        }
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .map_err(lock_err)?;
        Ok(Self { _file: file })
    }
}

/// The signal that asked this process to stop (0: none yet).
static STOP: AtomicI32 = AtomicI32::new(0);
/// When it came, in milliseconds of the monotonic clock.
static STOP_AT_MS: AtomicU64 = AtomicU64::new(0);

/// A signal within this long of the first is the same request, delivered twice: Slurm signals
/// every process of a job, and a grid passes the signal on to its runs as well.
const SAME_REQUEST_MS: u64 = 1000;

fn monotonic_ms() -> u64 {
    // SAFETY: clock_gettime is async-signal-safe and writes only the struct it is given.
    let mut t: libc::timespec = unsafe { std::mem::zeroed() };
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1000 + t.tv_nsec as u64 / 1_000_000
}

extern "C" fn on_stop_signal(signal: libc::c_int) {
    let now = monotonic_ms();
    if STOP.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst).is_ok() {
        STOP_AT_MS.store(now, Ordering::SeqCst);
    } else if now.saturating_sub(STOP_AT_MS.load(Ordering::SeqCst)) >= SAME_REQUEST_MS {
        // A second request ends the process as the default action would.
        // SAFETY: signal and raise are async-signal-safe.
        unsafe {
            libc::signal(signal, libc::SIG_DFL);
            libc::raise(signal);
        }
    }
}

/// What a grid's child gets when the grid dies ([`run_child`]). The kernel may deliver it more
/// than once (once per thread of the dying parent that the child is handed to), so it only ever
/// asks for a clean stop, however often it comes.
pub const PARENT_DIED: libc::c_int = libc::SIGUSR1;

extern "C" fn on_parent_died(signal: libc::c_int) {
    let _ = STOP.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
}

/// Makes SIGTERM and SIGINT ask for a clean stop (see the module's notes), and
/// [`PARENT_DIED`] too.
pub fn stop_on_signals() {
    // SAFETY: installs handlers that only touch an atomic and make async-signal-safe calls.
    unsafe {
        for signal in [libc::SIGTERM, libc::SIGINT] {
            libc::signal(signal, on_stop_signal as *const () as libc::sighandler_t);
        }
        libc::signal(PARENT_DIED, on_parent_died as *const () as libc::sighandler_t);
    }
}

/// The signal that asked for a stop, if one has.
pub fn stop_requested() -> Option<i32> {
    match STOP.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// A child process for one run of a grid: in its own process group, so that a terminal's Ctrl-C
/// reaches only the grid (which passes it on once), and sent [`PARENT_DIED`] if the grid dies,
/// so that no run outlives the process that waits for it.
pub fn run_child(program: &Path) -> std::process::Command {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id() as libc::pid_t;
    let mut command = std::process::Command::new(program);
    // SAFETY: setpgid, prctl and getppid are async-signal-safe and touch only the child.
    unsafe {
        command.pre_exec(move || {
            if libc::setpgid(0, 0) != 0 || libc::prctl(libc::PR_SET_PDEATHSIG, PARENT_DIED) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The grid died before the death signal was armed: do not start an orphan.
            if libc::getppid() != parent {
                return Err(std::io::Error::other("the grid ended before its run started"));
            }
            Ok(())
        });
    }
    command
}

/// Waits for a child, passing a stop request on to it once (as SIGTERM), so that it can stop
/// cleanly and the caller can wait for it.
pub fn wait_passing_stop(child: &mut std::process::Child) -> std::io::Result<std::process::ExitStatus> {
    let mut passed = false;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(status);
        }
        if !passed && stop_requested().is_some() {
            // SAFETY: kill on a child this process started and has not yet reaped.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
            passed = true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// `<dir>/ckpt-<iteration>.safetensors`: a checkpoint kept for the learning curve.
pub fn checkpoint_path(dir: &Path, iteration: usize) -> PathBuf {
    dir.join(format!("ckpt-{iteration}.safetensors"))
}

/// `<dir>/last.safetensors`: where a run resumes from.
pub fn last_path(dir: &Path) -> PathBuf {
    dir.join("last.safetensors")
}

/// Drops metric rows past `iteration`, so a resumed run continues the file cleanly.
pub fn truncate_metrics(path: &Path, iteration: usize, header: &str) -> Result<()> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|_| format!("{header}\n"));
    let mut kept: Vec<&str> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let keep =
            i == 0 || line.split(',').next().and_then(|v| v.parse::<usize>().ok()).is_some_and(|it| it <= iteration);
        if keep {
            kept.push(line);
        }
    }
    std::fs::write(path, kept.join("\n") + "\n")?;
    Ok(())
}

pub fn progress_bar(show: bool, len: u64, pos: u64) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} it  {msg}  (eta {eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_position(pos);
    bar
}
