//! Starts a `sumo` (or `sumo-gui`) child with `--remote-port` on a free port and connects to
//! it, making sure (through [`super::peer`], on Linux) that the connection is to this child
//! and not to another worker's SUMO that took the port first. SUMO's stdout and stderr go to
//! an optional log file, and their last lines into launch errors. The child is killed and
//! reaped when its [`SumoProcess`] is dropped, on error and on panic alike, and (on Linux)
//! also when the thread that started it dies.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::client::Client;
use super::error::TraciError;
use super::peer::{self, Owner};

/// Lines of SUMO's output kept for error messages.
const STDERR_TAIL_LINES: usize = 40;

#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error("cannot start {binary}: {error}")]
    Spawn {
        binary: PathBuf,
        error: std::io::Error,
    },
    #[error("cannot find a free loopback port: {0}")]
    Port(std::io::Error),
    #[error("sumo exited during start-up ({status}); its last output:\n{tail}")]
    Exited { status: String, tail: String },
    #[error("sumo did not accept a TraCI connection on port {port} within {after:?}; its last output:\n{tail}")]
    ConnectTimeout {
        port: u16,
        after: Duration,
        tail: String,
    },
    #[error("TraCI handshake with sumo failed: {error}; its last output:\n{tail}")]
    Handshake { error: TraciError, tail: String },
    #[error(
        "no TraCI connection to our own sumo after {attempts} attempts (each on another port); \
         the last one: {last}"
    )]
    PortsExhausted { attempts: usize, last: String },
    /// The port's listener, or the server end of our connection, belongs to another process:
    /// another SUMO took the port between our choice and our child's bind.
    #[error("port {port} is held by another process than our sumo (pid {pid})")]
    NotOurs { port: u16, pid: u32 },
    #[error("cannot open sumo's log file {path}: {error}")]
    Log {
        path: PathBuf,
        error: std::io::Error,
    },
}

/// How to start SUMO. `extra_args` go last, so they can override anything before them.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    pub binary: PathBuf,
    pub config: PathBuf,
    pub seed: u64,
    pub step_length: Option<f64>,
    /// SUMO's `--collision.action` (`warn`, `teleport`, `remove`, `none`).
    pub collision_action: String,
    pub extra_args: Vec<String>,
    /// Environment variables for the child (e.g. `SUMO_HOME`).
    pub env: Vec<(String, PathBuf)>,
    pub connect_timeout: Duration,
    pub io_timeout: Duration,
    pub port_attempts: usize,
    /// Ports to try first, one per attempt in order, before ports the system picks: for tests
    /// (forcing parallel launches onto one port) and operators (a firewall's port range).
    /// Empty by default.
    pub ports: Vec<u16>,
    /// SUMO's stdout and stderr are appended to this file, after a header line per launch;
    /// `None` keeps only the last lines, for errors.
    pub log: Option<PathBuf>,
    /// `sumo-gui` only: start the simulation without waiting for the play button.
    pub gui: bool,
    /// End the simulation with a close command rather than a kill when it is dropped, so
    /// that SUMO writes its output files out (set where a scenario names some).
    pub close_on_drop: bool,
}

impl LaunchOptions {
    pub fn new(binary: impl Into<PathBuf>, config: impl Into<PathBuf>) -> Self {
        LaunchOptions {
            binary: binary.into(),
            config: config.into(),
            seed: 42,
            step_length: None,
            collision_action: "remove".into(),
            extra_args: Vec::new(),
            env: Vec::new(),
            connect_timeout: Duration::from_secs(30),
            io_timeout: Duration::from_secs(60),
            port_attempts: 5,
            ports: Vec::new(),
            log: None,
            gui: false,
            close_on_drop: false,
        }
    }

    /// The full command line (without `--remote-port`).
    pub fn args(&self) -> Vec<String> {
        let mut a = vec![
            "-c".to_owned(),
            self.config.display().to_string(),
            "--seed".to_owned(),
            self.seed.to_string(),
            "--collision.action".to_owned(),
            self.collision_action.clone(),
            "--collision.check-junctions".to_owned(),
            "true".to_owned(),
            "--no-step-log".to_owned(),
            "true".to_owned(),
            // Schema validation dominates the cost of (re)loading these small scenarios (about
            // 140 of 160 ms per reset); SUMO still rejects malformed files when it parses them.
            "--xml-validation".to_owned(),
            "never".to_owned(),
            // Only physical contact is a collision (SUMO's default also flags gaps < minGap).
            "--collision.mingap-factor".to_owned(),
            "0".to_owned(),
        ];
        if let Some(s) = self.step_length {
            a.push("--step-length".into());
            a.push(format!("{s}"));
        }
        if self.gui {
            a.push("--start".into());
            a.push("--quit-on-end".into());
        }
        a.extend(self.extra_args.iter().cloned());
        a
    }
}

/// A running SUMO child. Dropping it kills and reaps the process.
#[derive(Debug)]
pub struct SumoProcess {
    child: Child,
    port: u16,
    stderr_tail: Arc<Mutex<VecDeque<String>>>,
}

impl SumoProcess {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn port(&self) -> u16 {
        self.port
    }

    /// The last lines SUMO wrote (warnings, errors).
    pub fn stderr_tail(&self) -> String {
        tail_string(&self.stderr_tail)
    }

    /// Whether the child is still running.
    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// Waits up to `timeout` for a clean exit (after `close`), then kills.
    pub fn shutdown(mut self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if !self.is_running() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        // Drop kills and reaps.
    }

    /// Kills the child now (tests use this to simulate a crash).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for SumoProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

fn tail_string(t: &Arc<Mutex<VecDeque<String>>>) -> String {
    match t.lock() {
        Ok(g) => g.iter().cloned().collect::<Vec<_>>().join("\n"),
        Err(_) => String::new(),
    }
}

fn free_port() -> std::io::Result<u16> {
    let l = TcpListener::bind((Ipv4Addr::LOCALHOST, 0))?;
    Ok(l.local_addr()?.port())
}

type Tail = Arc<Mutex<VecDeque<String>>>;
type SharedLog = Option<Arc<Mutex<File>>>;

/// Opens (appending) the log file and writes this launch's header.
fn open_log(opts: &LaunchOptions, port: u16) -> Result<SharedLog, LaunchError> {
    let Some(path) = &opts.log else {
        return Ok(None);
    };
    let err = |error| LaunchError::Log {
        path: path.clone(),
        error,
    };
    let mut f = crate::fsutil::open_append(path).map_err(err)?;
    writeln!(
        f,
        "== {} {} {} --remote-port {port}",
        chrono::Local::now().to_rfc3339(),
        opts.binary.display(),
        opts.args().join(" ")
    )
    .map_err(err)?;
    Ok(Some(Arc::new(Mutex::new(f))))
}

/// Copies one of SUMO's output streams, line by line, into the log and the tail.
fn pump(stream: impl Read + Send + 'static, tail: Tail, log: SharedLog) {
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines() {
            let Ok(line) = line else { break };
            tracing::debug!(target: "sumo", "{line}");
            if let Some(Ok(mut f)) = log.as_ref().map(|l| l.lock()) {
                // A full disk must not stop the simulation; the tail still has the line.
                let _ = writeln!(f, "{line}");
            }
            if let Ok(mut t) = tail.lock() {
                if t.len() == STDERR_TAIL_LINES {
                    t.pop_front();
                }
                t.push_back(line);
            }
        }
    });
}

fn spawn(opts: &LaunchOptions, port: u16) -> Result<SumoProcess, LaunchError> {
    let log = open_log(opts, port)?;
    let mut cmd = Command::new(&opts.binary);
    cmd.args(opts.args())
        .arg("--remote-port")
        .arg(port.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in &opts.env {
        cmd.env(k, v);
    }
    if let Some(dir) = opts.config.parent().filter(|d| !d.as_os_str().is_empty()) {
        cmd.current_dir(dir);
    }
    die_with_parent(&mut cmd);
    let mut child = cmd.spawn().map_err(|error| LaunchError::Spawn {
        binary: opts.binary.clone(),
        error,
    })?;
    let tail = Arc::new(Mutex::new(VecDeque::with_capacity(STDERR_TAIL_LINES)));
    if let Some(out) = child.stdout.take() {
        pump(out, Arc::clone(&tail), log.clone());
    }
    if let Some(err) = child.stderr.take() {
        pump(err, Arc::clone(&tail), log);
    }
    Ok(SumoProcess {
        child,
        port,
        stderr_tail: tail,
    })
}

/// Makes the kernel SIGKILL the child when the thread that spawns it exits (Linux; elsewhere
/// nothing). Every child this crate starts gets it, so none outlives a harness that was
/// itself killed (SIGKILL skips our Drop).
#[cfg(target_os = "linux")]
pub fn die_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe and touches no memory of the parent; it only sets
    // this child's parent-death signal.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
pub fn die_with_parent(_cmd: &mut Command) {}

fn looks_like_bind_failure(tail: &str) -> bool {
    let t = tail.to_ascii_lowercase();
    t.contains("address already in use") || t.contains("listening socket")
}

/// Starts SUMO and connects to it. Parallel workers may race for the same free port: when
/// our child fails to bind, or the port turns out to be another process's, our child is
/// killed and a new port is tried, up to `port_attempts` times.
pub async fn launch(opts: &LaunchOptions) -> Result<(SumoProcess, Client), LaunchError> {
    let attempts = opts.port_attempts.max(1);
    let mut last = String::new();
    for attempt in 0..attempts {
        let port = match opts.ports.get(attempt) {
            Some(&p) => p,
            None => free_port().map_err(LaunchError::Port)?,
        };
        let mut proc = spawn(opts, port)?;
        match connect_to(&mut proc, opts).await {
            Ok(client) => return Ok((proc, client)),
            Err(LaunchError::Exited { status, tail }) if looks_like_bind_failure(&tail) => {
                tracing::debug!(port, %status, "sumo could not bind; retrying on another port");
                last = format!("sumo could not bind port {port} ({status}):\n{tail}");
            }
            Err(e @ LaunchError::NotOurs { .. }) => {
                tracing::debug!(port, "{e}; retrying on another port");
                last = e.to_string();
            }
            Err(e) => return Err(e),
        }
        // Dropping `proc` kills our child before the next attempt.
    }
    Err(LaunchError::PortsExhausted { attempts, last })
}

/// The child's exit, with what SUMO wrote before it died.
fn exited(proc: &mut SumoProcess) -> Option<LaunchError> {
    let status = proc.child.try_wait().ok()??;
    // Let the output readers drain what SUMO wrote before it died.
    std::thread::sleep(Duration::from_millis(50));
    Some(LaunchError::Exited {
        status: status.to_string(),
        tail: proc.stderr_tail(),
    })
}

async fn connect_to(proc: &mut SumoProcess, opts: &LaunchOptions) -> Result<Client, LaunchError> {
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, proc.port));
    let deadline = Instant::now() + opts.connect_timeout;
    let mut delay = Duration::from_millis(5);
    loop {
        if let Some(e) = exited(proc) {
            return Err(e);
        }
        let remaining = deadline.saturating_duration_since(Instant::now());
        if remaining.is_zero() {
            return Err(LaunchError::ConnectTimeout {
                port: proc.port,
                after: opts.connect_timeout,
                tail: proc.stderr_tail(),
            });
        }
        // Connect only once our child listens: connecting to a foreign SUMO would take its
        // only client slot and break the worker that started it. A foreign listener makes our
        // child's bind fail, so waiting ends in its exit.
        let ready = matches!(
            peer::listener_owner(proc.pid(), proc.port),
            Owner::Ours | Owner::Unknown
        );
        if ready {
            let timeout = remaining.min(Duration::from_secs(1));
            match Client::connect(addr, timeout, opts.io_timeout).await {
                Ok(c) => return check_ours(proc, c),
                Err(TraciError::Io { .. } | TraciError::Timeout { .. }) => {}
                Err(error) => return Err(handshake_failed(proc, error)),
            }
        }
        tokio::time::sleep(delay).await;
        delay = (delay * 2).min(Duration::from_millis(100));
    }
}

/// SUMO accepts the connection before it loads the network; a config error then closes it.
/// Reports the exit with SUMO's words rather than "closed".
fn handshake_failed(proc: &mut SumoProcess, error: TraciError) -> LaunchError {
    std::thread::sleep(Duration::from_millis(50));
    exited(proc).unwrap_or_else(|| LaunchError::Handshake {
        error,
        tail: proc.stderr_tail(),
    })
}

/// After the handshake SUMO has accepted our connection: the accepted socket must be our
/// child's. Where `/proc` cannot tell, the connection is taken as it is.
fn check_ours(proc: &SumoProcess, client: Client) -> Result<Client, LaunchError> {
    let Ok((local, remote)) = client.socket_addrs() else {
        return Ok(client);
    };
    match peer::server_end_owner(proc.pid(), local, remote) {
        Owner::Ours | Owner::Unknown => Ok(client),
        Owner::Other | Owner::Nobody => Err(LaunchError::NotOurs {
            port: proc.port,
            pid: proc.pid(),
        }),
    }
}

/// Whether a process with this pid still exists (tests check for orphans with it).
pub fn process_exists(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}
