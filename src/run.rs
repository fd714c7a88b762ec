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
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};

/// Exit status of a process that found its run folder in use (EX_TEMPFAIL: try again later).
pub const EXIT_BUSY: u8 = 75;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(
        "{dir} is in use by another zoo process{}; wait for it to finish or stop it (kill -TERM), then resume",
        holder.as_ref().map(|h| format!(" ({h})")).unwrap_or_default()
    )]
    Busy { dir: String, holder: Option<LockHolder> },
    #[error("stopped by {} at iteration {iteration}; `--resume` continues it", signal_name(*signal))]
    Stopped { signal: i32, iteration: usize },
    #[error("cannot lock {dir}: {source}")]
    Lock { dir: String, source: std::io::Error },
    #[error(
        "cannot lock {dir}: its filesystem does not support flock ({source}). On Lustre, mount with -o flock \
         (-o localflock locks on one node only); on NFS, locks need a running lock manager (nolock disables \
         them). Or put the run folder on a local disk"
    )]
    LockUnsupported { dir: String, source: std::io::Error },
    #[error("stopped by {}: {stopped} runs were stopped with their checkpoints written; run the same command again to resume them", signal_name(*signal))]
    GridStopped { signal: i32, stopped: usize },
}

impl RunError {
    /// The process exit status that says what happened.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::Busy { .. } => EXIT_BUSY,
            RunError::Stopped { signal, .. } | RunError::GridStopped { signal, .. } => 128 + *signal as u8,
            RunError::Lock { .. } | RunError::LockUnsupported { .. } => 1,
        }
    }
}

/// Who holds a run folder's lock, as its `.lock` file says: `host:pid` (a bare pid in folders
/// locked before the host was written). On a shared filesystem the pid alone would not say
/// which machine to look on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LockHolder {
    pub host: Option<String>,
    pub pid: u32,
}

impl LockHolder {
    fn parse(text: &str) -> Option<Self> {
        let text = text.trim();
        match text.rsplit_once(':') {
            Some((host, pid)) => Some(Self { host: Some(host.to_string()), pid: pid.parse().ok()? }),
            None => Some(Self { host: None, pid: text.parse().ok()? }),
        }
    }
}

impl std::fmt::Display for LockHolder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.host {
            Some(host) => write!(f, "pid {} on {host}", self.pid),
            None => write!(f, "pid {}", self.pid),
        }
    }
}

/// This machine's name (`gethostname`), or `localhost` if it has none.
pub fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into buf.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let len = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    match std::str::from_utf8(&buf[..len]) {
        Ok(name) if ok && !name.is_empty() => name.to_string(),
        _ => "localhost".to_string(),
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
///
/// On shared filesystems: NFS (v4, or v3 with a lock manager) turns `flock` into a POSIX byte
/// lock that other clients see; Lustre supports it only when mounted with `-o flock`, and
/// otherwise fails with ENOSYS, which [`RunError::LockUnsupported`] explains.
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
                return Err(RunError::Busy { dir: shown, holder: LockHolder::parse(&text) });
            }
            return Err(lock_failure(shown, err));
        }
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| writeln!(file, "{}:{}", hostname(), std::process::id()))
            .map_err(lock_err)?;
        Ok(Self { _file: file })
    }
}

/// Why `flock` failed, other than the lock being held: on a filesystem without `flock`
/// support (Lustre without `-o flock`, NFS without a lock manager) that is said plainly.
fn lock_failure(dir: String, err: std::io::Error) -> RunError {
    match err.raw_os_error() {
        Some(libc::ENOSYS | libc::EOPNOTSUPP | libc::ENOLCK) => RunError::LockUnsupported { dir, source: err },
        _ => RunError::Lock { dir, source: err },
    }
}

/// The stop request, packed so that the signal and its time are set together (a handler that
/// set one and then the other could be interrupted between them): the signal in the low 8 bits,
/// the milliseconds of the monotonic clock when it came above them. 0: no request yet.
static STOP: AtomicU64 = AtomicU64::new(0);

/// A signal within this long of the first is the same request, delivered twice: Slurm signals
/// every process of a job, a grid passes the signal on to its runs, and systemd kills a unit's
/// main process before the rest of its cgroup.
const SAME_REQUEST_MS: u64 = 1000;

fn monotonic_ms() -> u64 {
    // SAFETY: clock_gettime is async-signal-safe and writes only the struct it is given.
    let mut t: libc::timespec = unsafe { std::mem::zeroed() };
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1000 + t.tv_nsec as u64 / 1_000_000
}

/// Records a stop request by `signal` at `now_ms` unless one is recorded already; returns the
/// time of the request already recorded, if there was one.
fn request_stop(signal: libc::c_int, now_ms: u64) -> Option<u64> {
    let packed = (now_ms << 8) | (signal as u64 & 0xff);
    match STOP.compare_exchange(0, packed, Ordering::SeqCst, Ordering::SeqCst) {
        Ok(_) => None,
        Err(first) => Some(first >> 8),
    }
}

/// Whether the process is somewhere that honours a stop request (see [`clean_stop_section`]).
static HONOURING: AtomicUsize = AtomicUsize::new(0);

/// Ends the process as `signal`'s default action would.
fn die_by(signal: libc::c_int) {
    // SAFETY: signal and raise are async-signal-safe.
    unsafe {
        libc::signal(signal, libc::SIG_DFL);
        libc::raise(signal);
    }
}

extern "C" fn on_stop_signal(signal: libc::c_int) {
    let now = monotonic_ms();
    if HONOURING.load(Ordering::SeqCst) == 0 {
        // Nothing here would look at the request: stop now, as without a handler.
        die_by(signal);
    }
    if let Some(first) = request_stop(signal, now)
        && now.saturating_sub(first) >= SAME_REQUEST_MS
    {
        // A second request ends the process as the default action would.
        die_by(signal);
    }
}

/// What a grid's child gets when the grid dies ([`run_child`]). The kernel may deliver it more
/// than once (once per thread of the dying parent that the child is handed to), so it only ever
/// asks for a clean stop, however often it comes. Its time counts as the first request's, so a
/// SIGTERM right after it (systemd's order: the grid first, then the rest of the cgroup) is the
/// same request.
pub const PARENT_DIED: libc::c_int = libc::SIGUSR1;

extern "C" fn on_parent_died(signal: libc::c_int) {
    let now = monotonic_ms();
    if HONOURING.load(Ordering::SeqCst) == 0 {
        // Outside a section that stops cleanly, an orphan has nothing to save: end it, as the
        // grid's own SIGTERM would.
        die_by(libc::SIGTERM);
    }
    let _ = request_stop(signal, now);
}

/// While the guard lives, a stop signal asks for a clean stop, which the code inside looks for
/// ([`stop_requested`]). Outside every such section, the first stop signal ends the process at
/// once, as it would without a handler: loading data, building a trainer, rebuilding
/// demonstrations and behaviour cloning have nothing to save, and must not ignore Ctrl-C.
pub struct CleanStopSection(());

pub fn clean_stop_section() -> CleanStopSection {
    HONOURING.fetch_add(1, Ordering::SeqCst);
    CleanStopSection(())
}

impl Drop for CleanStopSection {
    fn drop(&mut self) {
        HONOURING.fetch_sub(1, Ordering::SeqCst);
    }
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
        packed => Some((packed & 0xff) as i32),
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
                // (No allocation between fork and exec: an error from a raw errno.)
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
    command
}

/// Waits for a child, passing a stop request on to it once (as SIGTERM), so that it can stop
/// cleanly and the caller can wait for it. Once it returns, a stop request that ended the child
/// and this process together is visible to [`stop_requested`] (see [`await_own_stop`]).
pub fn wait_passing_stop(child: &mut std::process::Child) -> std::io::Result<std::process::ExitStatus> {
    let mut passed = false;
    loop {
        if let Some(status) = child.try_wait()? {
            await_own_stop(&status);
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

/// Runs a command to its end, as [`std::process::Command::output`] does, passing a stop request
/// on to it as [`wait_passing_stop`] does.
pub fn output_passing_stop(command: &mut std::process::Command) -> std::io::Result<std::process::Output> {
    use std::process::Stdio;
    let mut child = command.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()?;
    let read = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut pipe) = pipe {
                let _ = pipe.read_to_end(&mut bytes);
            }
            bytes
        })
    };
    let stdout = read(child.stdout.take().map(|p| Box::new(p) as Box<dyn Read + Send>));
    let stderr = read(child.stderr.take().map(|p| Box::new(p) as Box<dyn Read + Send>));
    let status = wait_passing_stop(&mut child)?;
    let join = |h: std::thread::JoinHandle<Vec<u8>>| h.join().unwrap_or_default();
    Ok(std::process::Output { status, stdout: join(stdout), stderr: join(stderr) })
}

/// A signal sent to every process of a job (Slurm, a terminal's process group) reaches a child
/// and this process together, but this process's handler runs on whichever of its threads the
/// kernel picks, and that thread may be scheduled after the one that sees the child die. So after
/// a child ended by a stop signal (killed by it, or exiting 128 + it), this waits up to
/// [`SAME_REQUEST_MS`] for this process's own request; a child stopped alone costs that second.
fn await_own_stop(status: &std::process::ExitStatus) {
    use std::os::unix::process::ExitStatusExt;
    let stop_signal = |s: i32| matches!(s, libc::SIGTERM | libc::SIGINT | PARENT_DIED);
    let by_stop =
        status.signal().is_some_and(stop_signal) || status.code().is_some_and(|c| c > 128 && stop_signal(c - 128));
    let start = std::time::Instant::now();
    while by_stop && stop_requested().is_none() && start.elapsed() < std::time::Duration::from_millis(SAME_REQUEST_MS) {
        std::thread::sleep(std::time::Duration::from_millis(10));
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

/// Drops metric rows past `iteration`, so a resumed run continues the file cleanly. Refuses a
/// file that lacks rows the checkpoint has been through (one replaced or restored while the run
/// appended to it): resuming would leave a gap in the learning curve for good.
pub fn truncate_metrics(path: &Path, iteration: usize, header: &str) -> Result<()> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|_| format!("{header}\n"));
    let mut kept: Vec<&str> = Vec::new();
    let mut rows: Vec<usize> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let row = line.split(',').next().and_then(|v| v.parse::<usize>().ok());
        let keep = i == 0 || row.is_some_and(|it| it <= iteration);
        if keep {
            kept.push(line);
            rows.extend(row.filter(|_| i > 0));
        }
    }
    if rows.iter().copied().ne(1..=iteration) {
        let first_missing = (1..=iteration).zip(rows.iter().copied().chain(std::iter::repeat(0))).find(|(a, b)| a != b);
        anyhow::bail!(
            "{} holds {} rows for the {iteration} iterations its checkpoint has run (the first missing or out of place \
             is iteration {}): was it replaced or restored while the run was writing it? Put the missing rows back, \
             or start the run again with --overwrite",
            path.display(),
            rows.len(),
            first_missing.map_or(iteration, |(a, _)| a)
        );
    }
    crate::checkpoint::write_atomic(path, (kept.join("\n") + "\n").as_bytes())?;
    Ok(())
}

/// The files a training writes into its folder (the grid adds `train.log` and `eval.json`).
fn is_run_file(name: &str) -> bool {
    name == "metrics.csv"
        || name == "eval.json"
        || name == "replay.bin"
        || (name.starts_with("ckpt-") || name == "last.safetensors") && name.ends_with(".safetensors")
        || crate::tensorboard::is_event_file(name)
}

/// A run folder held for writing: locked for as long as this value lives, and checked to be
/// what the command asked for. Opening it is the first thing a training does, before it loads
/// anything, so a second writer is refused at once.
pub struct RunDir {
    pub path: PathBuf,
    /// Whether there is a checkpoint to continue from (`--resume` and `last.safetensors`).
    pub resuming: bool,
    created: bool,
    _lock: RunLock,
}

impl RunDir {
    /// Creates (where needed) and locks `path`. A folder that already holds a run is continued
    /// with `resume`; without it, it is refused unless `overwrite`, which deletes that run's
    /// files first. A run is never wiped by a forgotten `--resume`.
    pub fn open(path: &Path, resume: bool, overwrite: bool) -> Result<Self> {
        let created = !path.exists();
        std::fs::create_dir_all(path).map_err(|e| anyhow::anyhow!("creating {}: {e}", path.display()))?;
        let lock = match RunLock::acquire(path) {
            Ok(lock) => lock,
            Err(e) => {
                if created {
                    let _ = std::fs::remove_dir_all(path);
                }
                return Err(e.into());
            }
        };
        let mut dir = Self { path: path.to_path_buf(), resuming: false, created, _lock: lock };
        let found: Vec<String> = std::fs::read_dir(path)?
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|name| is_run_file(name))
            .collect();
        let last = last_path(path);
        if resume && last.exists() {
            dir.resuming = true;
        } else if !found.is_empty() && overwrite {
            for name in &found {
                std::fs::remove_file(path.join(name))
                    .map_err(|e| anyhow::anyhow!("removing {} to start over: {e}", path.join(name).display()))?;
            }
        } else if !found.is_empty() {
            let mut what = Vec::new();
            if let Some(rows) = std::fs::read_to_string(path.join("metrics.csv")).ok().map(|t| t.lines().count()) {
                what.push(format!("metrics.csv with {} rows", rows.saturating_sub(1)));
            }
            let checkpoints = found.iter().filter(|n| n.ends_with(".safetensors")).count();
            if checkpoints > 0 {
                what.push(format!("{checkpoints} checkpoint(s)"));
            }
            if what.is_empty() {
                what.push(found.join(", "));
            }
            let advice = if last.exists() {
                "pass --resume to continue it, or --overwrite to delete it and start again"
            } else {
                "it has no last.safetensors to resume from; pass --overwrite to delete it and start again"
            };
            anyhow::bail!(
                "{} already holds a run ({}); {advice}, or choose another --out",
                path.display(),
                what.join(", ")
            );
        }
        Ok(dir)
    }

    /// Gives the folder up after a failure before the run wrote anything: a folder this process
    /// created is removed, so that a refused run leaves nothing behind.
    pub fn abandon(self) {
        if self.created {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }

    pub fn metrics_path(&self) -> PathBuf {
        self.path.join("metrics.csv")
    }
}

/// What [`drive`] runs: a training (an imitator's or an expert's) one iteration at a time, with
/// everything it carries written to its checkpoint, so that a resumed run ends as an
/// uninterrupted one.
pub trait Training {
    /// What an iteration measured, for its metrics row.
    type Stats;
    const METRICS_HEADER: &'static str;
    /// Iterations run so far.
    fn iteration(&self) -> usize;
    /// The run's planned length in iterations (for the progress bar).
    fn planned_iterations(&self) -> usize;
    /// Whether the run has reached its end.
    fn finished(&self) -> bool;
    /// Whether the iteration just run is one of the run's regular checkpoints (`ckpt-<i>`).
    fn checkpoint_due(&self) -> bool;
    /// Wall seconds the run has trained for, over all its sittings.
    fn wall_s(&self) -> f64;
    fn set_wall_s(&mut self, wall_s: f64);
    fn iterate(&mut self) -> Result<Self::Stats>;
    /// The metrics row of the iteration just run, and its progress message. `checkpointing`
    /// says whether a checkpoint follows, which the imitator evaluates its policy for; what it
    /// adds there goes into the checkpoint's metadata.
    fn record(&mut self, stats: &Self::Stats, checkpointing: bool) -> Result<Record>;
    /// Makes what the checkpoint will refer to durable (an off-policy run's replay file).
    fn before_checkpoint(&mut self) -> Result<()> {
        Ok(())
    }
    fn checkpoint(&self) -> Result<crate::checkpoint::Checkpoint>;
    /// The run's configuration as text, for TensorBoard.
    fn config_text(&self) -> String;
}

/// One iteration as [`Training::record`] writes it down.
pub struct Record {
    /// The metrics row, without its newline.
    pub row: String,
    pub message: String,
    /// Metadata for the checkpoint that follows, if one does.
    pub checkpoint_meta: Vec<(&'static str, String)>,
}

/// Runs `training` in `dir` until it finishes (or, for tests, passes `stop_after`): a metrics
/// row per iteration, `ckpt-<i>` where it is due and at the end, `last.safetensors` beside each.
/// A stop signal ends it after the iteration it is in, with `last.safetensors` written and
/// agreeing with the last row ([`RunError::Stopped`]). On resume, the metrics rows past the
/// checkpoint are dropped first, so none is lost or repeated.
pub fn drive<T: Training>(training: &mut T, dir: &RunDir, progress: bool, stop_after: Option<usize>) -> Result<()> {
    let metrics_path = dir.metrics_path();
    if dir.resuming {
        truncate_metrics(&metrics_path, training.iteration(), T::METRICS_HEADER)?;
    } else {
        crate::checkpoint::write_atomic(&metrics_path, format!("{}\n", T::METRICS_HEADER).as_bytes())?;
    }
    let at_end = |t: &T| t.finished() || stop_after.is_some_and(|s| t.iteration() >= s);
    let mut metrics = std::fs::OpenOptions::new().append(true).open(&metrics_path)?;
    // TensorBoard's copy of the rows, written anew from them as they now stand.
    let mut events = crate::tensorboard::EventWriter::rewrite(
        &dir.path,
        &std::fs::read_to_string(&metrics_path)?,
        &training.config_text(),
    )?;
    let bar = progress_bar(progress, training.planned_iterations() as u64, training.iteration() as u64);
    let _section = clean_stop_section();
    let wall_before = training.wall_s();
    let start = std::time::Instant::now();
    while !at_end(training) {
        let stats = training.iterate()?;
        training.set_wall_s(wall_before + start.elapsed().as_secs_f64());
        let checkpointing = training.checkpoint_due() || at_end(training);
        let record = training.record(&stats, checkpointing)?;
        writeln!(metrics, "{}", record.row)?;
        events.row(&record.row)?;
        bar.set_message(record.message);
        bar.inc(1);
        let stop = stop_requested();
        if checkpointing || stop.is_some() {
            metrics.flush()?;
            events.flush()?;
            training.before_checkpoint()?;
            let mut ckpt = training.checkpoint()?;
            for (key, value) in &record.checkpoint_meta {
                ckpt.set_meta(key, value);
            }
            if checkpointing {
                ckpt.save(&checkpoint_path(&dir.path, training.iteration()))?;
            }
            ckpt.save(&last_path(&dir.path))?;
        }
        if let Some(signal) = stop {
            // Between iterations: the row just written and the checkpoint agree, and a resume
            // carries on from here exactly.
            bar.finish_and_clear();
            return Err(RunError::Stopped { signal, iteration: training.iteration() }.into());
        }
    }
    bar.finish_and_clear();
    events.flush()?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lock_names_its_holder_by_host_and_pid() {
        assert_eq!(LockHolder::parse("node7:4242\n"), Some(LockHolder { host: Some("node7".into()), pid: 4242 }));
        // Folders locked before the host was written.
        assert_eq!(LockHolder::parse("4242"), Some(LockHolder { host: None, pid: 4242 }));
        assert_eq!(LockHolder::parse("node7:4242").unwrap().to_string(), "pid 4242 on node7");
        assert_eq!(LockHolder::parse("garbage"), None);
    }

    /// Lustre mounted without `-o flock` answers ENOSYS: the error says what to do about it, and
    /// the grid stops on it instead of failing every cell alike.
    #[test]
    fn a_filesystem_without_flock_is_a_clear_error() {
        for errno in [libc::ENOSYS, libc::EOPNOTSUPP, libc::ENOLCK] {
            let err = lock_failure("/lustre/run".into(), std::io::Error::from_raw_os_error(errno));
            assert!(matches!(err, RunError::LockUnsupported { .. }), "{errno}");
            let text = err.to_string();
            assert!(text.contains("does not support flock") && text.contains("-o flock"), "{text}");
            assert_eq!(err.exit_code(), 1);
        }
        let other = lock_failure("/run".into(), std::io::Error::from_raw_os_error(libc::EACCES));
        assert!(matches!(other, RunError::Lock { .. }));
    }

    /// Temporary names never collide across hosts sharing a filesystem, or across PID
    /// namespaces on one host (the random word).
    #[test]
    fn temporary_names_carry_host_pid_and_a_random_word() {
        let (a, b) = (crate::checkpoint::unique_suffix(), crate::checkpoint::unique_suffix());
        assert_ne!(a, b);
        assert!(a.starts_with(&format!("{}-{}-", hostname(), std::process::id())), "{a}");
    }

    #[test]
    fn run_files_are_what_a_training_writes() {
        for name in ["metrics.csv", "eval.json", "last.safetensors", "ckpt-25.safetensors", "events.out.tfevents.1.x"] {
            assert!(is_run_file(name), "{name}");
        }
        for name in ["train.log", ".lock", "notes.txt", "ckpt-25.json"] {
            assert!(!is_run_file(name), "{name}");
        }
    }
}
