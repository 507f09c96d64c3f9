//! The reference code the paper used, for real: highway-env, Gymnasium and Stable-Baselines3
//! (with PyTorch), and rliable for the statistics over seeds, from PyPI, pinned, in a venv under `target/reference-venv/` that the test
//! harness makes once (outside git) and that every test comparing against them shares.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// What the venv holds: the versions the comparisons were made against.
pub const PACKAGES: &[&str] = &[
    "highway-env==1.12.1",
    "gymnasium==1.4.0",
    "stable-baselines3==2.9.2",
    "rliable==1.2.0",
    // arch (rliable's bootstrap) does not import under pandas 3.
    "pandas==2.3.3",
];

fn venv() -> PathBuf {
    super::root().join("target").join("reference-venv")
}

fn ready(python: &Path) -> bool {
    python.is_file()
        && Command::new(python)
            .args([
                "-c",
                "import highway_env, gymnasium, stable_baselines3, rliable.library",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
}

/// The venv's python, installing the reference packages first if they are not there.
pub fn python() -> PathBuf {
    let dir = venv();
    std::fs::create_dir_all(dir.parent().unwrap()).unwrap();
    let lock = std::fs::File::create(dir.with_extension("lock")).unwrap();
    lock.lock().unwrap();
    let python = dir.join("bin").join("python");
    if !ready(&python) {
        super::run(Command::new("python3").arg("-m").arg("venv").arg(&dir));
        super::run(
            Command::new(&python)
                .args(["-m", "pip", "install", "-q", "--disable-pip-version-check"])
                .args(PACKAGES),
        );
        assert!(ready(&python), "the reference packages do not import");
    }
    python
}

/// Runs `tests/python/<script>` in the reference venv with `input` on stdin; its stdout.
pub fn run_script(script: &str, args: &[&str], input: &str) -> String {
    use std::io::Write;
    let path = super::root().join("tests").join("python").join(script);
    let mut child = Command::new(python())
        .arg(&path)
        .args(args)
        .env("PYTHONWARNINGS", "ignore")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_owned();
    let feeder = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().unwrap();
    feeder.join().unwrap().unwrap();
    assert!(
        out.status.success(),
        "{script} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}
