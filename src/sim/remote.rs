//! A simulator in another process: [`RemoteSim`] forwards every [`Simulator`] call over the
//! child's stdin and stdout to [`serve_sim`], which runs the real backend there; the same
//! [`WorkerProcess`] carries `env::remote`'s whole environment steps. libsumo runs one
//! simulation per process, so a vector of libsumo environments is a vector of these, one
//! worker process each.
//!
//! The wire is one JSON object per line each way (floats round-trip exactly); the worker
//! moves its own stdout aside first, so whatever SUMO prints lands in its stderr, which the
//! parent keeps the tail of for errors. A worker gets SIGKILL when the thread that started it
//! dies, so none outlives its parent; one that dies is an error naming it and its last output.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};

use serde::{Deserialize, Serialize};

use super::{
    Backend, Frame, Occupant, Result, SimError, SimInfo, Simulator, VehicleInsert, VehicleState,
};
use crate::provision::SumoInstall;

/// How to start a worker: a program and the arguments before nothing else (the worker reads
/// what to simulate from its stdin). The binary's default is itself with `sim-worker`; the
/// Python package sets its interpreter running `sumo_llm_rl._native.sim_worker()`.
#[derive(Debug, Clone)]
pub struct WorkerCommand {
    pub program: PathBuf,
    pub args: Vec<String>,
}

static WORKER: OnceLock<WorkerCommand> = OnceLock::new();

/// Sets how workers are started in this process (the first call wins).
pub fn set_worker_command(cmd: WorkerCommand) {
    let _ = WORKER.set(cmd);
}

fn worker_command() -> Result<WorkerCommand> {
    if let Some(c) = WORKER.get() {
        return Ok(c.clone());
    }
    let program = std::env::current_exe()
        .map_err(|e| SimError::Other(format!("cannot find this program to start a worker: {e}")))?;
    Ok(WorkerCommand {
        program,
        args: vec!["sim-worker".into()],
    })
}

/// What a simulator worker simulates: the first line it reads.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SimInit {
    backend: Backend,
    sumo: SumoInstall,
    sumocfg: PathBuf,
    /// The scenario's traffic (the worker derives SUMO's options from it).
    traffic: crate::traffic::Traffic,
    seed: u64,
    log: Option<PathBuf>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
enum Request {
    Restart(u64),
    RunUntil(f64),
    LaneOccupants(String),
    AddVehicle(VehicleInsert),
    HoldSpeed(String, f64),
    VehicleState(String),
    RemoveVehicle(String),
    WatchEgo(f64),
    SetEgoModes(i32, i32),
    SetEgoSpeed(f64),
    ChangeEgoLane(u8, f64),
    Step,
    Advance(u32),
    Finish,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
enum Answer {
    Unit,
    Occupants(Vec<Occupant>),
    State(Option<VehicleState>),
    Frame(Frame),
    Advanced(u32, Frame),
}

/// A worker's reply: its simulation time after the call, and the answer or the error
/// (`refused`: SUMO declined and the simulation goes on).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Reply {
    time: f64,
    answer: std::result::Result<Answer, WireError>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct WireError {
    message: String,
    refused: bool,
}

/// The worker's first line: the simulator it started, or why it could not.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Hello {
    info: std::result::Result<(String, i32, f64), String>,
}

impl Hello {
    /// What a worker says once it started `sim` (or why it could not).
    pub fn of(sim: std::result::Result<&dyn Simulator, String>) -> Hello {
        Hello {
            info: sim.map(|s| {
                let i = s.info();
                (i.sumo_version.clone(), i.api_version, i.step_length)
            }),
        }
    }
}

impl SimInit {
    /// Worker's simulation of `scenario` on `backend`, SUMO seeded with `seed`.
    pub fn new(
        backend: Backend,
        sumo: &SumoInstall,
        scenario: &crate::scenario::Scenario,
        seed: u64,
        log: Option<&Path>,
    ) -> SimInit {
        SimInit {
            backend,
            sumo: sumo.clone(),
            sumocfg: scenario.sumocfg.clone(),
            traffic: scenario.traffic.clone(),
            seed,
            log: log.map(Path::to_path_buf),
        }
    }

    /// The scenario as the parent had it: loaded from its .sumocfg with the same traffic.
    pub fn scenario(&self) -> Result<crate::scenario::Scenario> {
        let root = crate::provision::project_root();
        crate::scenario::Scenario::load(&self.sumocfg.display().to_string(), &root)
            .and_then(|s| s.with_traffic(&self.traffic))
            .map_err(|e| SimError::Other(e.to_string()))
    }

    /// Starts the simulation of `scenario` (this init's) in this process.
    pub fn start(&self, scenario: &crate::scenario::Scenario) -> Result<Box<dyn Simulator>> {
        super::start_logged(
            self.backend,
            &self.sumo,
            scenario,
            self.seed,
            false,
            self.log.as_deref(),
        )
    }
}

/// A worker process: its pipes and the tail of its stderr. [`RemoteSim`] and
/// `env::remote::RemoteEnv` speak their own protocols over one of these.
pub struct WorkerProcess {
    index: usize,
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    stderr_tail: Arc<Mutex<VecDeque<String>>>,
}

const TAIL_LINES: usize = 20;

impl WorkerProcess {
    /// Starts worker `index` (the command [`set_worker_command`] set, or this program's
    /// `sim-worker`), sends it `init` and reads its [`Hello`]: the simulator's SUMO version,
    /// TraCI API and step length.
    pub fn spawn<T: Serialize>(
        index: usize,
        init: &T,
    ) -> Result<(WorkerProcess, (String, i32, f64))> {
        let wc = worker_command()?;
        let mut cmd = Command::new(&wc.program);
        cmd.args(&wc.args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        crate::traci::launcher::die_with_parent(&mut cmd);
        let mut child = cmd.spawn().map_err(|e| {
            SimError::Other(format!(
                "cannot start simulator worker {index} ({}): {e}",
                wc.program.display()
            ))
        })?;
        let pipes = (child.stdin.take(), child.stdout.take(), child.stderr.take());
        let (Some(stdin), Some(stdout), Some(stderr)) = pipes else {
            return Err(SimError::Other(format!("worker {index}: no pipes")));
        };
        let stderr_tail = Arc::new(Mutex::new(VecDeque::new()));
        keep_tail(stderr, stderr_tail.clone());
        let mut w = WorkerProcess {
            index,
            child,
            stdin,
            stdout: BufReader::new(stdout),
            stderr_tail,
        };
        w.send(init)?;
        let hello: Hello = w.receive()?;
        let info = hello.info.map_err(|e| w.failed(&e))?;
        Ok((w, info))
    }

    /// This worker's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Its index among the workers of a vector.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Writes `msg` as one line.
    pub fn send<T: Serialize>(&mut self, msg: &T) -> Result<()> {
        let mut line = serde_json::to_vec(msg)
            .map_err(|e| SimError::Other(format!("worker {}: {e}", self.index)))?;
        line.push(b'\n');
        if let Err(e) = self
            .stdin
            .write_all(&line)
            .and_then(|()| self.stdin.flush())
        {
            return Err(self.dead(&e.to_string()));
        }
        Ok(())
    }

    /// Reads one line as a `T`.
    pub fn receive<T: for<'de> Deserialize<'de>>(&mut self) -> Result<T> {
        let mut line = String::new();
        match self.stdout.read_line(&mut line) {
            Ok(0) => Err(self.dead("its output ended")),
            Err(e) => Err(self.dead(&e.to_string())),
            Ok(_) => serde_json::from_str(&line).map_err(|e| {
                SimError::Other(format!(
                    "simulator worker {} (pid {}) sent something else than a reply ({e}): {}",
                    self.index,
                    self.child.id(),
                    line.trim_end()
                ))
            }),
        }
    }

    fn failed(&mut self, why: &str) -> SimError {
        SimError::Other(format!(
            "simulator worker {} (pid {}) could not start: {why}",
            self.index,
            self.child.id()
        ))
    }

    /// The error for a worker that is gone: its exit status and last output.
    fn dead(&mut self, what: &str) -> SimError {
        // Its stderr may still be draining into the tail.
        let status = wait_a_little(&mut self.child);
        std::thread::sleep(std::time::Duration::from_millis(50));
        let tail = self
            .stderr_tail
            .lock()
            .map(|t| t.iter().cloned().collect::<Vec<_>>().join("\n"))
            .unwrap_or_default();
        SimError::Other(format!(
            "simulator worker {} (pid {}) died ({what}; {status}); its last output:\n{tail}",
            self.index,
            self.child.id()
        ))
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A simulator running in worker process `index`.
pub struct RemoteSim {
    process: WorkerProcess,
    info: SimInfo,
    time: f64,
}

impl RemoteSim {
    /// Starts worker `index` running `backend` on the scenario, SUMO seeded with `seed`.
    pub fn spawn(
        index: usize,
        backend: Backend,
        sumo: &SumoInstall,
        scenario: &crate::scenario::Scenario,
        seed: u64,
        log: Option<&Path>,
    ) -> Result<RemoteSim> {
        let init = SimInit::new(backend, sumo, scenario, seed, log);
        let (process, (sumo_version, api_version, step_length)) =
            WorkerProcess::spawn(index, &init)?;
        Ok(RemoteSim {
            process,
            info: SimInfo {
                backend: backend.name(),
                sumo_version,
                api_version,
                step_length,
            },
            time: 0.0,
        })
    }

    /// This worker's process id.
    pub fn pid(&self) -> u32 {
        self.process.pid()
    }

    fn call(&mut self, req: Request) -> Result<Answer> {
        self.process.send(&req)?;
        let reply: Reply = self.process.receive()?;
        self.time = reply.time;
        reply.answer.map_err(|e| {
            if e.refused {
                SimError::Refused(e.message)
            } else {
                SimError::Other(format!(
                    "simulator worker {}: {}",
                    self.process.index, e.message
                ))
            }
        })
    }

    fn unit(&mut self, req: Request) -> Result<()> {
        match self.call(req)? {
            Answer::Unit => Ok(()),
            other => Err(self.unexpected(&other)),
        }
    }

    fn frame(&mut self, req: Request) -> Result<Frame> {
        match self.call(req)? {
            Answer::Frame(f) => Ok(f),
            other => Err(self.unexpected(&other)),
        }
    }

    fn unexpected(&self, a: &Answer) -> SimError {
        SimError::Other(format!(
            "simulator worker {} answered out of turn: {a:?}",
            self.process.index
        ))
    }
}

fn wait_a_little(child: &mut Child) -> String {
    for _ in 0..20 {
        if let Ok(Some(s)) = child.try_wait() {
            return s.to_string();
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    "still running".into()
}

fn keep_tail(stderr: impl std::io::Read + Send + 'static, tail: Arc<Mutex<VecDeque<String>>>) {
    std::thread::spawn(move || {
        for line in BufReader::new(stderr)
            .lines()
            .map_while(std::io::Result::ok)
        {
            if let Ok(mut t) = tail.lock() {
                if t.len() == TAIL_LINES {
                    t.pop_front();
                }
                t.push_back(line);
            }
        }
    });
}

impl Simulator for RemoteSim {
    fn info(&self) -> &SimInfo {
        &self.info
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn restart(&mut self, seed: u64) -> Result<()> {
        self.unit(Request::Restart(seed))
    }

    fn run_until(&mut self, t: f64) -> Result<()> {
        self.unit(Request::RunUntil(t))
    }

    fn lane_occupants(&mut self, lane_id: &str) -> Result<Vec<Occupant>> {
        match self.call(Request::LaneOccupants(lane_id.to_owned()))? {
            Answer::Occupants(o) => Ok(o),
            other => Err(self.unexpected(&other)),
        }
    }

    fn add_vehicle(&mut self, spec: &VehicleInsert) -> Result<()> {
        self.unit(Request::AddVehicle(spec.clone()))
    }

    fn hold_speed(&mut self, id: &str, speed: f64) -> Result<()> {
        self.unit(Request::HoldSpeed(id.to_owned(), speed))
    }

    fn vehicle_state(&mut self, id: &str) -> Result<Option<VehicleState>> {
        match self.call(Request::VehicleState(id.to_owned()))? {
            Answer::State(s) => Ok(s),
            other => Err(self.unexpected(&other)),
        }
    }

    fn remove_vehicle(&mut self, id: &str) -> Result<()> {
        self.unit(Request::RemoveVehicle(id.to_owned()))
    }

    fn watch_ego(&mut self, range: f64) -> Result<Frame> {
        self.frame(Request::WatchEgo(range))
    }

    fn set_ego_modes(&mut self, speed_mode: i32, lane_change_mode: i32) -> Result<()> {
        self.unit(Request::SetEgoModes(speed_mode, lane_change_mode))
    }

    fn set_ego_speed(&mut self, speed: f64) -> Result<()> {
        self.unit(Request::SetEgoSpeed(speed))
    }

    fn change_ego_lane(&mut self, lane: u8, duration: f64) -> Result<()> {
        self.unit(Request::ChangeEgoLane(lane, duration))
    }

    fn step(&mut self) -> Result<Frame> {
        self.frame(Request::Step)
    }

    fn finish(&mut self) -> Result<()> {
        self.unit(Request::Finish)
    }

    fn advance(&mut self, n: u32) -> Result<(u32, Frame)> {
        match self.call(Request::Advance(n))? {
            Answer::Advanced(ran, f) => Ok((ran, f)),
            other => Err(self.unexpected(&other)),
        }
    }
}

/// The simulator worker's side, once its first line (`first`, a [`SimInit`]) is read:
/// answers each request of `lines` on `out` until they end. Anything else printing to stdout
/// (SUMO) goes to stderr ([`protocol_stdout`]).
pub fn serve_sim(
    first: &str,
    lines: impl Iterator<Item = std::io::Result<String>>,
    out: &mut impl Write,
) -> std::io::Result<()> {
    let started = serde_json::from_str::<SimInit>(first)
        .map_err(|e| format!("not a worker's first line ({e}): {first}"))
        .and_then(|init| {
            init.scenario()
                .and_then(|sc| init.start(&sc))
                .map_err(|e| e.to_string())
        });
    let mut sim = match started {
        Ok(sim) => {
            write_line(out, &Hello::of(Ok(sim.as_ref())))?;
            sim
        }
        Err(e) => return write_line(out, &Hello::of(Err(e))),
    };
    for line in lines {
        let line = line?;
        let answer = match serde_json::from_str::<Request>(&line) {
            Ok(req) => handle(sim.as_mut(), req).map_err(|e| WireError {
                refused: e.is_refused(),
                message: e.to_string(),
            }),
            Err(e) => Err(WireError {
                message: format!("not a request ({e}): {line}"),
                refused: false,
            }),
        };
        let reply = Reply {
            time: sim.time(),
            answer,
        };
        write_line(out, &reply)?;
    }
    Ok(())
}

fn handle(sim: &mut dyn Simulator, req: Request) -> Result<Answer> {
    Ok(match req {
        Request::Restart(seed) => sim.restart(seed).map(|()| Answer::Unit)?,
        Request::RunUntil(t) => sim.run_until(t).map(|()| Answer::Unit)?,
        Request::LaneOccupants(l) => Answer::Occupants(sim.lane_occupants(&l)?),
        Request::AddVehicle(v) => sim.add_vehicle(&v).map(|()| Answer::Unit)?,
        Request::HoldSpeed(id, s) => sim.hold_speed(&id, s).map(|()| Answer::Unit)?,
        Request::VehicleState(id) => Answer::State(sim.vehicle_state(&id)?),
        Request::RemoveVehicle(id) => sim.remove_vehicle(&id).map(|()| Answer::Unit)?,
        Request::WatchEgo(r) => Answer::Frame(sim.watch_ego(r)?),
        Request::SetEgoModes(a, b) => sim.set_ego_modes(a, b).map(|()| Answer::Unit)?,
        Request::SetEgoSpeed(s) => sim.set_ego_speed(s).map(|()| Answer::Unit)?,
        Request::ChangeEgoLane(l, d) => sim.change_ego_lane(l, d).map(|()| Answer::Unit)?,
        Request::Step => Answer::Frame(sim.step()?),
        Request::Advance(n) => {
            let (ran, f) = sim.advance(n)?;
            Answer::Advanced(ran, f)
        }
        Request::Finish => sim.finish().map(|()| Answer::Unit)?,
    })
}

pub fn write_line<T: Serialize>(out: &mut impl Write, msg: &T) -> std::io::Result<()> {
    let mut line = serde_json::to_vec(msg).map_err(std::io::Error::other)?;
    line.push(b'\n');
    out.write_all(&line)?;
    out.flush()
}

/// The process's stdout for the protocol alone: a duplicate of it is returned and fd 1 is
/// pointed at stderr, so that SUMO's prints cannot interleave with replies.
pub fn protocol_stdout() -> std::io::Result<std::fs::File> {
    use std::os::fd::FromRawFd;
    // SAFETY: dup and dup2 on the process's own standard descriptors; the duplicate is a new
    // descriptor that the returned File owns alone.
    unsafe {
        let fd = libc::dup(1);
        if fd < 0 || libc::dup2(2, 1) < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(std::fs::File::from_raw_fd(fd))
    }
}
