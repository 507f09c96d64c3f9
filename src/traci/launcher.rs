//! Starts a `sumo` (or `sumo-gui`) child with `--remote-port` on a free loopback port and
//! connects to it. The child is killed and reaped when its [`SumoProcess`] is dropped, on
//! error and on panic alike, and (on Linux) also when the thread that started it dies.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::net::{Ipv4Addr, SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::client::Client;
use super::error::TraciError;

/// Lines of SUMO's stderr kept for error messages.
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
    #[error("sumo could not bind a port after {attempts} attempts; its last output:\n{tail}")]
    PortsExhausted { attempts: usize, tail: String },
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
    /// `sumo-gui` only: start the simulation without waiting for the play button.
    pub gui: bool,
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
            gui: false,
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
            // saveState/loadState must restore positions and speeds exactly (default: 2 digits),
            // or a reset from a saved state would not reproduce the trajectory.
            "--save-state.precision".to_owned(),
            "17".to_owned(),
            // ... and the random number generators, so the traffic after a load is the same
            // as after the warm-up that produced the state.
            "--save-state.rng".to_owned(),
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

    /// The last lines SUMO wrote to stderr (warnings, errors).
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

fn spawn(opts: &LaunchOptions, port: u16) -> Result<SumoProcess, LaunchError> {
    let mut cmd = Command::new(&opts.binary);
    cmd.args(opts.args())
        .arg("--remote-port")
        .arg(port.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    for (k, v) in &opts.env {
        cmd.env(k, v);
    }
    if let Some(dir) = opts.config.parent().filter(|d| !d.as_os_str().is_empty()) {
        cmd.current_dir(dir);
    }
    set_parent_death_signal(&mut cmd);
    let mut child = cmd.spawn().map_err(|error| LaunchError::Spawn {
        binary: opts.binary.clone(),
        error,
    })?;
    let tail = Arc::new(Mutex::new(VecDeque::with_capacity(STDERR_TAIL_LINES)));
    if let Some(stderr) = child.stderr.take() {
        let tail = Arc::clone(&tail);
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                tracing::debug!(target: "sumo", "{line}");
                if let Ok(mut t) = tail.lock() {
                    if t.len() == STDERR_TAIL_LINES {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
            }
        });
    }
    Ok(SumoProcess {
        child,
        port,
        stderr_tail: tail,
    })
}

#[cfg(target_os = "linux")]
fn set_parent_death_signal(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe and touches no memory of the parent; it only asks the
    // kernel to SIGKILL this child when the spawning thread exits, so a `sumo` never outlives
    // a harness that was itself killed (SIGKILL skips our Drop).
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn set_parent_death_signal(_cmd: &mut Command) {}

fn looks_like_bind_failure(tail: &str) -> bool {
    let t = tail.to_ascii_lowercase();
    t.contains("address already in use") || t.contains("listening socket")
}

/// Starts SUMO and connects to it. Parallel workers may race for the same free port; when
/// SUMO fails to bind, a new port is tried.
pub async fn launch(opts: &LaunchOptions) -> Result<(SumoProcess, Client), LaunchError> {
    let mut last_tail = String::new();
    for _ in 0..opts.port_attempts.max(1) {
        let port = free_port().map_err(LaunchError::Port)?;
        let mut proc = spawn(opts, port)?;
        match connect_to(&mut proc, opts).await {
            Ok(client) => return Ok((proc, client)),
            Err(LaunchError::Exited { status, tail }) if looks_like_bind_failure(&tail) => {
                tracing::debug!(port, %status, "sumo could not bind; retrying on another port");
                last_tail = tail;
            }
            Err(e) => return Err(e),
        }
    }
    Err(LaunchError::PortsExhausted {
        attempts: opts.port_attempts,
        tail: last_tail,
    })
}

async fn connect_to(proc: &mut SumoProcess, opts: &LaunchOptions) -> Result<Client, LaunchError> {
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, proc.port));
    let deadline = Instant::now() + opts.connect_timeout;
    let mut delay = Duration::from_millis(5);
    loop {
        if let Ok(Some(status)) = proc.child.try_wait() {
            // Let the stderr reader drain what SUMO wrote before it died.
            std::thread::sleep(Duration::from_millis(50));
            return Err(LaunchError::Exited {
                status: status.to_string(),
                tail: proc.stderr_tail(),
            });
        }
        let remaining = deadline.saturating_duration_since(Instant::now());
        if remaining.is_zero() {
            return Err(LaunchError::ConnectTimeout {
                port: proc.port,
                after: opts.connect_timeout,
                tail: proc.stderr_tail(),
            });
        }
        match Client::connect(addr, remaining.min(Duration::from_secs(1)), opts.io_timeout).await {
            Ok(c) => return Ok(c),
            Err(TraciError::Io { .. }) | Err(TraciError::Timeout { .. }) => {
                tokio::time::sleep(delay).await;
                delay = (delay * 2).min(Duration::from_millis(100));
            }
            Err(error) => {
                // SUMO accepts the connection before it loads the network; a config error
                // then closes it. Report the exit with SUMO's words rather than "closed".
                std::thread::sleep(Duration::from_millis(50));
                if let Ok(Some(status)) = proc.child.try_wait() {
                    return Err(LaunchError::Exited {
                        status: status.to_string(),
                        tail: proc.stderr_tail(),
                    });
                }
                return Err(LaunchError::Handshake {
                    error,
                    tail: proc.stderr_tail(),
                });
            }
        }
    }
}

/// Whether a process with this pid still exists (tests check for orphans with it).
pub fn process_exists(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}
