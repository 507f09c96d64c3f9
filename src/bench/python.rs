//! The Python package's rows of `bench` (`python/bench.py` under a given interpreter).

use std::path::Path;
use std::process::{Command, Stdio};

use crate::provision::SumoInstall;

use super::BenchError;

/// One row of `python/bench.py`: what was measured, on which net, and the value.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct PythonRow {
    pub net: String,
    pub measurement: String,
    pub value: f64,
}

/// Runs `python/bench.py` under `python` on `net` (`runs` random episodes for the
/// environment rows, 1000 x `runs` steps for each SB3 loop) and reads its JSON rows.
pub fn python_rows(
    python: &Path,
    root: &Path,
    sumo: &SumoInstall,
    net: &str,
    runs: u64,
) -> Result<Vec<PythonRow>, BenchError> {
    let script = root.join("python").join("bench.py");
    let mut cmd = Command::new(python);
    crate::traci::launcher::die_with_parent(&mut cmd);
    cmd.arg(&script)
        .args(["--net", net, "--episodes", &runs.to_string()])
        .args(["--sb3-steps", &(1000 * runs).to_string()]);
    if let Some(home) = &sumo.home {
        cmd.env("SUMO_HOME", home);
    }
    let out = cmd.stderr(Stdio::piped()).output().map_err(|e| {
        BenchError::Run(format!(
            "cannot run {} {}: {e}",
            python.display(),
            script.display()
        ))
    })?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = err.lines().rev().take(8).collect();
        return Err(BenchError::Run(format!(
            "{} {} failed ({}); is the package installed there (pip install ./python)?\n{}",
            python.display(),
            script.display(),
            out.status,
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        )));
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        // SUMO's Python `traci` prints its connection retries on stdout too.
        .filter(|l| l.trim_start().starts_with('{'))
        .map(|l| {
            serde_json::from_str(l).map_err(|e| {
                BenchError::Run(format!("{}: not a bench row: {e}: {l}", script.display()))
            })
        })
        .collect()
}

/// The Python package's rows as a Markdown table.
pub fn format_python_rows(rows: &[PythonRow]) -> String {
    let mut out = String::from("| Python package | net | value |\n|---|---|---:|\n");
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {:.2} |\n",
            r.measurement, r.net, r.value
        ));
    }
    out
}
