//! The Slurm round trip for real (opt-in; `.ci/run` runs it with `--ignored`): installs
//! Debian's Slurm and munge if they are missing, starts a single-node cluster on this machine
//! (munged, slurmctld, slurmd; private sockets, ports and state under a temporary directory),
//! submits the job-array script `sweep --emit-slurm` writes for configs/smoke.toml with two
//! shards against the test LLM, waits for both array tasks, and checks the merged report.
//! Needs root (the daemons and apt).

// A test here is one table of cases or one scripted scene list, read top to bottom.
#![allow(clippy::too_many_lines)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Daemons that die with the test.
struct Cluster {
    dir: tempfile::TempDir,
    children: Vec<Child>,
    munge_pid: PathBuf,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        if let Ok(pid) = std::fs::read_to_string(&self.munge_pid) {
            let _ = Command::new("kill").arg(pid.trim()).status();
        }
    }
}

impl Cluster {
    fn conf(&self) -> PathBuf {
        self.dir.path().join("slurm.conf")
    }

    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.conf());
        c
    }
}

fn have(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn install_slurm() {
    if have("sbatch") && have("slurmctld") && have("slurmd") && have("munged") {
        return;
    }
    let ok = Command::new("apt-get")
        .args([
            "install",
            "-y",
            "--no-install-recommends",
            "slurmctld",
            "slurmd",
            "slurm-client",
            "munge",
        ])
        .env("DEBIAN_FRONTEND", "noninteractive")
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "apt-get install slurmctld slurmd slurm-client munge failed (root needed)"
    );
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn start_cluster() -> Cluster {
    install_slurm();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for sub in ["state", "spool", "munge"] {
        std::fs::create_dir_all(d.join(sub)).unwrap();
    }
    let host = String::from_utf8(Command::new("hostname").arg("-s").output().unwrap().stdout)
        .unwrap()
        .trim()
        .to_owned();
    let socket = d.join("munge/munge.socket");
    let munge_pid = d.join("munge/munged.pid");
    let key = Path::new("/etc/munge/munge.key");
    if !key.is_file() {
        let ok = Command::new("mungekey")
            .arg("--create")
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "no munge key and mungekey --create failed");
    }
    let ok = Command::new("munged")
        .arg("--force")
        .arg("-S")
        .arg(&socket)
        .arg(format!("--pid-file={}", munge_pid.display()))
        .arg(format!(
            "--log-file={}",
            d.join("munge/munged.log").display()
        ))
        .arg(format!("--seed-file={}", d.join("munge/seed").display()))
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "munged did not start");
    let conf = format!(
        "ClusterName=sumotest\n\
         SlurmctldHost={host}\n\
         SlurmUser=root\n\
         SlurmdUser=root\n\
         SlurmctldPort={ctld}\n\
         SlurmdPort={slurmd}\n\
         AuthType=auth/munge\n\
         AuthInfo=socket={socket}\n\
         StateSaveLocation={d}/state\n\
         SlurmdSpoolDir={d}/spool\n\
         SlurmctldPidFile={d}/slurmctld.pid\n\
         SlurmdPidFile={d}/slurmd.pid\n\
         ProctrackType=proctrack/linuxproc\n\
         TaskPlugin=task/none\n\
         ReturnToService=2\n\
         SchedulerType=sched/backfill\n\
         SelectType=select/cons_tres\n\
         SelectTypeParameters=CR_CPU\n\
         MpiDefault=none\n\
         JobAcctGatherType=jobacct_gather/none\n\
         AccountingStorageType=accounting_storage/none\n\
         SlurmctldLogFile={d}/slurmctld.log\n\
         SlurmdLogFile={d}/slurmd.log\n\
         NodeName={host} CPUs=2 RealMemory=4000 State=UNKNOWN\n\
         PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
        ctld = free_port(),
        slurmd = free_port(),
        socket = socket.display(),
        d = d.display(),
    );
    std::fs::write(d.join("slurm.conf"), conf).unwrap();
    let mut cluster = Cluster {
        dir,
        children: Vec::new(),
        munge_pid,
    };
    let ctld = cluster
        .cmd("slurmctld")
        .args(["-D", "-i"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    cluster.children.push(ctld);
    let slurmd = cluster
        .cmd("slurmd")
        .args(["-D", "-N", &host])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    cluster.children.push(slurmd);
    let t = Instant::now();
    loop {
        let out = cluster.cmd("sinfo").args(["-h", "-o", "%t"]).output();
        if let Ok(o) = out {
            if String::from_utf8_lossy(&o.stdout).trim() == "idle" {
                break;
            }
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the node did not come up; see {}",
            cluster.dir.path().display()
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    cluster
}

#[test]
#[ignore = "starts a Slurm cluster (root, apt); .ci/run runs it with --ignored"]
fn the_emitted_job_array_runs_the_smoke_grid_and_the_shards_merge() {
    let cluster = start_cluster();
    let server = common::llm::start();
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    let script = work.path().join("smoke.sbatch");
    let r = common::bin()
        .args([
            "sweep",
            "configs/smoke.toml",
            "--shards",
            "2",
            "--slurm-cpus",
            "1",
        ])
        .args(["--slurm-mem", "1G", "--slurm-time", "00:30:00"])
        .arg("--emit-slurm")
        .arg(&script)
        .arg("--out")
        .arg(&out)
        .arg("--llm-url")
        .arg(&server.url)
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .current_dir(common::root())
        .output()
        .unwrap();
    common::ok(&r);

    // Submitted as is; --wait returns when every array task has ended.
    let mut job = cluster
        .cmd("sbatch")
        .arg("--wait")
        .arg(&script)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let status = loop {
        if let Some(s) = job.try_wait().unwrap() {
            break s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(1200),
            "the job array did not finish in 20 minutes"
        );
        std::thread::sleep(Duration::from_secs(1));
    };
    let logs: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(std::result::Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with("slurm-"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .collect();
    assert!(
        status.success(),
        "sbatch --wait: {status}\n{}",
        logs.join("\n---\n")
    );
    assert_eq!(logs.len(), 2, "one output file per array task");

    // The shards split the grid: together they hold each of the 7 cells once.
    let mut cells: Vec<String> = Vec::new();
    for k in 1..=2 {
        let dir = out.join(format!("shard-{k}")).join("cells");
        for e in std::fs::read_dir(&dir).unwrap() {
            let e = e.unwrap();
            assert!(
                e.path().join("done.json").is_file(),
                "{}",
                e.path().display()
            );
            cells.push(e.file_name().to_string_lossy().into_owned());
        }
    }
    cells.sort();
    let n = cells.len();
    cells.dedup();
    assert_eq!((n, cells.len()), (7, 7), "{cells:?}");

    let report = work.path().join("report");
    let r = common::bin()
        .arg("report")
        .arg(out.join("shard-1"))
        .arg(out.join("shard-2"))
        .arg("--out")
        .arg(&report)
        .output()
        .unwrap();
    common::ok(&r);
    let tables = std::fs::read_to_string(report.join("tables.md")).unwrap();
    assert!(tables.contains("7 finished cells"), "{tables}");
    assert!(tables.contains("SmolLM2-135M"), "{tables}");
    for f in [
        "table_rl.tex",
        "table_llm.tex",
        "table_hybrid.tex",
        "results.csv",
        "fig_tradeoff.png",
        "fig_schemes.svg",
        "fig_rl_steps.png",
    ] {
        assert!(report.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(report.join("results.csv")).unwrap();
    // One row per (cell, eval net): 7 cells x 2 nets, plus the header.
    assert_eq!(csv.lines().count(), 1 + 14, "{csv}");
}

/// A grid of one idle cell, for `--dry-run` (nothing simulated).
fn idle_grid(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join("grid.toml");
    let toml = format!(
        "[sweep]\nname = {name:?}\ntrain_net = \"highway-fast\"\neval_nets = [\"highway-fast\"]\n\
         episodes = 1\nseeds = [42]\n\n[[group]]\nfamily = \"baseline\"\nagents = [\"idle\"]\n"
    );
    std::fs::write(&path, toml).unwrap();
    path
}

#[test]
fn hostile_slurm_values_are_refused_naming_the_flag_and_no_script_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("s.sbatch");
    let grid = idle_grid(dir.path(), "plain");
    let emit = |grid: &Path, out: &str, flags: &[&str]| {
        common::bin()
            .arg("sweep")
            .arg(grid)
            .arg("--emit-slurm")
            .arg(&script)
            .args(["--out", out])
            .args(flags)
            .output()
            .unwrap()
    };
    let out = dir.path().join("out").display().to_string();
    let cases: &[(&[&str], &str)] = &[
        (&["--slurm-mem", "8G\nid"], "--slurm-mem"),
        (&["--slurm-mem", "8G;touch x"], "--slurm-mem"),
        (&["--slurm-mem", "`id`"], "--slurm-mem"),
        (&["--slurm-time", "24:00:00\r"], "--slurm-time"),
        (&["--slurm-time", "1:00 $(id)"], "--slurm-time"),
        (
            &["--slurm-partition", "cpu\n#SBATCH --uid=0"],
            "--slurm-partition",
        ),
        (&["--slurm-partition", "'a'"], "--slurm-partition"),
        (&["--llm-url", "http://gpu1:8080\nid"], "flag passed"),
    ];
    for (flags, field) in cases {
        let r = emit(&grid, &out, flags);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{flags:?} accepted");
        assert!(err.contains(field), "{flags:?}: {err}");
        assert!(!err.contains("panicked"), "{flags:?}: {err}");
        assert!(!script.exists(), "{flags:?} wrote a script");
    }
    let r = emit(&grid, &format!("{out}\ntouch /tmp/pwned"), &[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("--out"), "{err}");
    // A sweep name that would end the job-name line (the grid itself may refuse it first).
    let sub = dir.path().join("hostile");
    std::fs::create_dir(&sub).unwrap();
    let r = emit(&idle_grid(&sub, "x\ntouch /tmp/pwned"), &out, &[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("name"), "{err}");
    assert!(!err.contains("panicked") && !script.exists(), "{err}");
}

#[test]
fn a_script_under_paths_with_spaces_quotes_and_shell_syntax_runs_them_inert() {
    // Every path the script names lies under a directory whose name is shell syntax; the
    // script is run by bash for real as array task 1 of 2, with `--dry-run` passed on so the
    // sweep lists its cells instead of running them.
    let tmp = tempfile::tempdir().unwrap();
    let hostile = "it's \"q\" $(touch PWNED) `touch PWNED`; touch PWNED #100% \\ x";
    let dir = tmp.path().join(hostile);
    std::fs::create_dir(&dir).unwrap();
    let exe = dir.join("sumo llm rl");
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_sumo-llm-rl"), &exe).unwrap();
    let grid = idle_grid(&dir, "plain");
    let out = dir.join("out");
    let o = sumo_llm_rl::sweep::slurm::SlurmOptions {
        shards: 2,
        cpus: 1,
        mem: "1G".into(),
        time: "0-00:10:00".into(),
        partition: None,
        job_name: format!("sumo-llm-rl-{hostile}"),
    };
    let paths = sumo_llm_rl::sweep::slurm::Paths {
        exe: &exe,
        root: &dir,
        config: &grid,
        out: &out,
    };
    let extra = ["--dry-run".to_string(), "--seed".into(), "7".into()];
    let text = sumo_llm_rl::sweep::slurm::script(paths, &extra, &o).unwrap();
    let script = tmp.path().join("job.sbatch");
    std::fs::write(&script, &text).unwrap();
    let syntax = Command::new("bash")
        .arg("-n")
        .arg(&script)
        .output()
        .unwrap();
    assert!(syntax.status.success(), "bash -n: {syntax:?}\n{text}");
    // sbatch's reading of the #SBATCH lines: quoted, escaped, `%` doubled, patterns kept.
    assert!(
        text.contains(r#"#SBATCH --job-name="sumo-llm-rl-it's \"q\" $(touch PWNED)"#),
        "{text}"
    );
    assert!(
        text.contains(r#"PWNED #100%% \\ x/out/slurm-%A_%a.out""#),
        "{text}"
    );
    let r = Command::new("bash")
        .arg(&script)
        .env("SLURM_ARRAY_TASK_ID", "1")
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(
        r.status.success(),
        "{stdout}{}\n{text}",
        String::from_utf8_lossy(&r.stderr)
    );
    // Task 1 of 2 got the grid's only cell, read from the hostile config path.
    assert!(stdout.contains("todo\t"), "{stdout}");
    // The task id is the one word left bare; anything but a number stops the script.
    let r = Command::new("bash")
        .arg(&script)
        .env("SLURM_ARRAY_TASK_ID", "1 --x; touch PWNED")
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("not a task number"),
        "{err}"
    );
    let pwned: Vec<_> = common::files_under(tmp.path())
        .into_iter()
        .filter(|p| p.file_name().is_some_and(|n| n == "PWNED"))
        .collect();
    assert!(pwned.is_empty(), "the shell ran part of a path: {pwned:?}");
    assert!(!common::root().join("PWNED").exists());
}
