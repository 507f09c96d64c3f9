//! The processes the harness starts: each client reaches its own SUMO even when parallel
//! launches collide on a port, SUMO's output goes to the run's log rather than the terminal,
//! a killed `bench` leaves no SUMO behind, and provisioning neither hangs nor takes a `.venv`
//! of another SUMO version.

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use sumo_llm_rl::traci::launch;

/// Runs on a fresh thread with its own runtime, as each environment does; returns the port
/// its client is connected to and the simulation time its SUMO reports.
fn launch_and_read_time(
    o: sumo_llm_rl::traci::LaunchOptions,
    go: Arc<Barrier>,
) -> Result<(u16, f64), String> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    go.wait();
    let r = rt.block_on(async {
        let (proc, mut c) = launch(&o).await.map_err(|e| e.to_string())?;
        let t = c.time().await.map_err(|e| e.to_string())?;
        let port = c.socket_addrs().map_err(|e| e.to_string())?.1.port();
        Ok::<_, String>((proc, c, port, t))
    });
    // Every SUMO stays up until all clients asked theirs, so a late client could still reach
    // an early one's SUMO.
    go.wait();
    r.map(|(_proc, _c, port, t)| (port, t))
}

#[test]
fn parallel_launches_forced_onto_one_port_each_reach_their_own_sumo() {
    const N: usize = 12;
    let port = std::net::TcpListener::bind(("127.0.0.1", 0))
        .and_then(|l| l.local_addr())
        .unwrap()
        .port();
    let s = common::scenario("highway-fast");
    let go = Arc::new(Barrier::new(N));
    let workers: Vec<_> = (0..N)
        .map(|i| {
            let mut o = sumo_llm_rl::sim::traci::launch_options(common::sumo(), &s.sumocfg, false);
            // Every launch is told to use the same port first: all but one child fail to bind
            // it, while their clients could reach the one that did.
            o.ports = vec![port];
            o.port_attempts = 6;
            o.connect_timeout = Duration::from_secs(20);
            o.io_timeout = Duration::from_secs(10);
            // Each SUMO starts at its own time, so the client can tell whose SUMO it reached.
            o.extra_args = vec!["--begin".into(), (10 * i).to_string()];
            let go = Arc::clone(&go);
            std::thread::spawn(move || launch_and_read_time(o, go))
        })
        .collect();
    let results: Vec<_> = workers.into_iter().map(|w| w.join().unwrap()).collect();
    for (i, r) in results.iter().enumerate() {
        // Two SUMOs may share a port in turn (one closes its listener once its client is in),
        // so the proof is the time each client's SUMO reports.
        let (port, t) = r.as_ref().unwrap_or_else(|e| panic!("launch {i}: {e}"));
        assert_eq!(
            *t,
            (10 * i) as f64,
            "launch {i} reached another SUMO on port {port} (time {t})"
        );
    }
}

#[test]
fn quiet_run_keeps_sumos_warnings_off_the_terminal_and_in_the_run_log() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    // Random actions on merge collide (seed 42: 2 of 3 episodes), and SUMO warns about each.
    let out = common::bin()
        .args([
            "--net",
            "merge",
            "--agent",
            "random",
            "--episodes",
            "3",
            "--quiet",
        ])
        .arg("--out")
        .arg(&run)
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .output()
        .unwrap();
    let terminal = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{terminal}");
    assert!(
        !terminal.contains("Warning:"),
        "SUMO on the terminal:\n{terminal}"
    );
    let log = std::fs::read_to_string(run.join("sumo.log")).unwrap();
    assert!(log.contains("collision participants"), "{log}");
    assert!(log.starts_with("== "), "no launch header: {log}");
}

/// Whether `pid` is a live process (a zombie is dead: nobody may reap it in a container).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !matches!(
            stat.rsplit_once(") ").and_then(|(_, r)| r.chars().next()),
            Some('Z' | 'X') | None
        ),
        Err(_) => false,
    }
}

/// CPU time `pid` has used, in clock ticks (usually 1/100 s).
fn cpu_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit_once(") ")
        .map(|(_, r)| r.split_whitespace().collect())
        .unwrap_or_default();
    // utime and stime, fields 14 and 15 of proc(5), counted from the state (field 3).
    fields
        .get(11..13)
        .map_or(0, |t| t.iter().filter_map(|v| v.parse::<u64>().ok()).sum())
}

/// `pid`'s direct children with their command lines.
fn children(pid: u32) -> Vec<(u32, String)> {
    sumo_llm_rl::traci::peer::children(pid)
        .into_iter()
        .map(|c| {
            let cmd = std::fs::read(format!("/proc/{c}/cmdline")).unwrap_or_default();
            (c, String::from_utf8_lossy(&cmd).replace('\0', " "))
        })
        .collect()
}

/// highway-fast with a warm-up so long that bench's bare SUMO run would outlive the test.
fn long_warmup_scenario(dir: &Path) -> PathBuf {
    let nets = common::root().join("sumo_nets");
    for f in [
        "highway-fast.sumocfg",
        "highway-fast.net.xml",
        "highway-fast.rou.xml",
        "vtypes.add.xml",
    ] {
        std::fs::copy(nets.join(f), dir.join(f)).unwrap();
    }
    let ego = std::fs::read_to_string(nets.join("highway-fast.ego.toml")).unwrap();
    let ego = ego.replace("warmup_s = 120.0", "warmup_s = 80000.0");
    assert!(ego.contains("80000"), "the ego file changed: {ego}");
    std::fs::write(dir.join("highway-fast.ego.toml"), ego).unwrap();
    dir.join("highway-fast.sumocfg")
}

#[test]
fn a_killed_bench_leaves_no_sumo_behind() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = long_warmup_scenario(dir.path());
    let mut bench = common::bin()
        .args(["bench", "--runs", "1", "--nets"])
        .arg(&cfg)
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Its TraCI child comes first, then the bare run (`--end`), which has a long way to go.
    // The kill waits until the bare run is simulating: killed while it still prints its
    // loading messages, it would die of SIGPIPE, fix or no fix.
    let deadline = Instant::now() + Duration::from_secs(300);
    let sumos = loop {
        let kids = children(bench.id());
        if kids
            .iter()
            .any(|(pid, cmd)| cmd.contains("--end") && cpu_ticks(*pid) >= 100)
        {
            break kids;
        }
        assert!(bench.try_wait().unwrap().is_none(), "bench ended early");
        assert!(
            Instant::now() < deadline,
            "no bare SUMO run started: {kids:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    bench.kill().unwrap();
    bench.wait().unwrap();
    let mut survivors = Vec::new();
    for (pid, cmd) in &sumos {
        // The kernel kills them as their parent dies; give them a moment to go.
        let gone_by = Instant::now() + Duration::from_secs(10);
        while alive(*pid) && Instant::now() < gone_by {
            std::thread::sleep(Duration::from_millis(20));
        }
        if alive(*pid) {
            survivors.push(format!("{pid}: {cmd}"));
            // SAFETY: plain kill(2) of a pid this test just saw as bench's child.
            unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
        }
    }
    assert!(
        survivors.is_empty(),
        "outlived the killed bench: {survivors:?}"
    );
}

/// A project root whose `.venv` has a `python` that never finishes: a real pip cannot be made
/// to hang on demand, so this fake injects the fault (a pip stuck on an unreachable index).
fn root_with_hanging_pip() -> tempfile::TempDir {
    let root = tempfile::tempdir().unwrap();
    let bin = root.path().join(".venv").join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let py = bin.join("python");
    std::fs::write(&py, "#!/bin/sh\nexec /bin/sleep 120\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&py, std::fs::Permissions::from_mode(0o755)).unwrap();
    root
}

fn in_root(root: &Path, args: &[&str]) -> (bool, String) {
    let out = common::bin()
        .args(args)
        .env_remove("SUMO_HOME")
        .env("PATH", "/nonexistent-bin")
        .env("SUMO_LLM_RL_ROOT", root)
        .env("SUMO_LLM_RL_PIP_TIMEOUT", "2")
        .output()
        .unwrap();
    (
        out.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    )
}

#[test]
fn a_hanging_pip_times_out_and_releases_the_lock() {
    let root = root_with_hanging_pip();
    let (ok, text) = in_root(root.path(), &["provision"]);
    assert!(!ok, "{text}");
    assert!(text.contains("did not finish within 2 s"), "{text}");
    assert!(text.contains("SUMO_LLM_RL_PIP_TIMEOUT"), "{text}");
    assert!(!text.contains("panicked"), "{text}");
    let lock = std::fs::File::open(root.path().join(".venv.lock")).unwrap();
    lock.try_lock().expect(".venv.lock is still held");

    let bad = tempfile::tempdir().unwrap();
    let out = common::bin()
        .arg("provision")
        .env("SUMO_LLM_RL_ROOT", bad.path())
        .env("SUMO_LLM_RL_PIP_TIMEOUT", "soon")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("SUMO_LLM_RL_PIP_TIMEOUT=\"soon\""), "{err}");
}

/// The `site-packages` directory `python3 -m venv` makes here (`lib/python3.X/...`), asked of
/// the machine's own `python3` rather than written down, so the test follows its version.
fn venv_site_packages(venv: &Path) -> PathBuf {
    let out = common::run(std::process::Command::new("python3").args([
        "-c",
        "import sys; print(f'python{sys.version_info[0]}.{sys.version_info[1]}')",
    ]));
    venv.join("lib").join(out.trim()).join("site-packages")
}

/// A stand-in for another SUMO release in `.venv`: a `sumo` that answers `--version` as
/// Debian's SUMO 1.15 does. Only the version check is under test, and getting a real other
/// release would take a system package or another 250 MB from PyPI.
fn fake_sumo_home(site: &Path, banner: &str) {
    let bin = site.join("sumo").join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::create_dir_all(site.join("sumo").join("data")).unwrap();
    let sumo = bin.join("sumo");
    std::fs::write(&sumo, format!("#!/bin/sh\nprintf '{banner}\\n'\n")).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&sumo, std::fs::Permissions::from_mode(0o755)).unwrap();
}

#[test]
fn a_venv_with_another_sumo_version_is_named_not_used() {
    let root = root_with_hanging_pip();
    let site = venv_site_packages(&root.path().join(".venv"));
    fake_sumo_home(&site, "Eclipse SUMO sumo Version 1.15.0");
    other_version_is_named(root.path(), "1.15.0");
}

/// The same with a real other release: Debian's SUMO, which `.ci/run` installs.
#[test]
#[ignore = "needs Debian's sumo package (/usr/share/sumo); .ci/run runs it with --ignored"]
fn a_venv_with_debians_sumo_is_named_not_used() {
    let debian = Path::new("/usr/share/sumo");
    assert!(debian.join("bin").join("sumo").is_file(), "no {debian:?}");
    let root = root_with_hanging_pip();
    let site = venv_site_packages(&root.path().join(".venv"));
    std::fs::create_dir_all(&site).unwrap();
    std::os::unix::fs::symlink(debian, site.join("sumo")).unwrap();
    // 1.15 on Debian 12; whatever the distribution ships elsewhere (GitHub's runner: 1.18).
    let version = sumo_llm_rl::provision::sumo_version(&debian.join("bin").join("sumo")).unwrap();
    other_version_is_named(root.path(), &version);
}

/// `root`'s `.venv` holds SUMO `version`: refused by name without provisioning, replaced (here
/// the pip hangs) with it.
fn other_version_is_named(root: &Path, version: &str) {
    let named = format!("holds SUMO {version}, not the pinned 1.28.0");
    let (ok, text) = in_root(root, &["sumo", "--no-provision"]);
    assert!(!ok, "{text}");
    assert!(text.contains(&named), "{text}");
    assert!(text.contains("--no-provision"), "{text}");

    // Provisioning allowed: it says so and installs over it (here the pip hangs).
    let (ok, text) = in_root(root, &["sumo"]);
    assert!(!ok, "{text}");
    assert!(text.contains(&named), "{text}");
    assert!(text.contains("did not finish within 2 s"), "{text}");
}

#[test]
fn a_sumo_that_hangs_on_version_is_named_and_a_held_venv_lock_is_waited_for_within_a_limit() {
    // A `sumo` that never answers `--version` (a fault no real SUMO gives on demand).
    let root = root_with_hanging_pip();
    let site = venv_site_packages(&root.path().join(".venv"));
    fake_sumo_home(&site, "x");
    let sumo = site.join("sumo").join("bin").join("sumo");
    std::fs::write(&sumo, "#!/bin/sh\nexec /bin/sleep 120\n").unwrap();
    let t = Instant::now();
    let (ok, text) = in_root(root.path(), &["sumo", "--no-provision"]);
    assert!(!ok, "{text}");
    assert!(
        text.contains(&sumo.display().to_string()) && text.contains("did not answer within"),
        "{text}"
    );
    assert!(t.elapsed() < Duration::from_secs(100), "{:?}", t.elapsed());

    // Another process holds .venv.lock (and never finishes): provisioning waits its limit
    // (two steps of the 2 s pip timeout plus the version checks), then names the holder.
    let empty = root_with_hanging_pip();
    let lock = empty.path().join(".venv.lock");
    let mut holder = std::process::Command::new("python3")
        .args([
            "-c",
            "import fcntl,os,sys,time\n\
             f=open(sys.argv[1],'a+'); fcntl.flock(f, fcntl.LOCK_EX)\n\
             f.truncate(0); f.write(str(os.getpid())); f.flush(); time.sleep(120)",
        ])
        .arg(&lock)
        .spawn()
        .unwrap();
    let t = Instant::now();
    while std::fs::read_to_string(&lock)
        .unwrap_or_default()
        .trim()
        .is_empty()
    {
        assert!(t.elapsed() < Duration::from_secs(30), "flock did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let (ok, text) = in_root(empty.path(), &["provision"]);
    let _ = holder.kill();
    let _ = holder.wait();
    assert!(!ok, "{text}");
    assert!(
        text.contains(".venv.lock is held by process") && text.contains("did not finish within"),
        "{text}"
    );
}
