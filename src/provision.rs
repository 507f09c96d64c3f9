//! Finding SUMO, and installing the pinned version into the project's `.venv` when none is
//! found (or the `.venv` holds another version). Order: `--sumo-home DIR`, `$SUMO_HOME`,
//! `sumo` on `PATH`, the project's `.venv`. Every provisioning step has a time limit.

use std::ffi::OsString;
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use wait_timeout::ChildExt;

/// The SUMO release this project is developed and tested against.
pub const PINNED_VERSION: &str = "1.28.0";
/// What provisioning installs from PyPI.
pub const PINNED_PACKAGES: [&str; 4] = [
    "eclipse-sumo==1.28.0",
    "libsumo==1.28.0",
    "sumolib==1.28.0",
    "traci==1.28.0",
];
/// Seconds each provisioning step (`python3 -m venv`, `pip install`) may take.
pub const PIP_TIMEOUT_ENV: &str = "SUMO_LLM_RL_PIP_TIMEOUT";
/// A slow mirror takes minutes for the ~250 MB; a blackholed index never ends.
const DEFAULT_PIP_TIMEOUT: Duration = Duration::from_secs(15 * 60);

#[derive(Debug, thiserror::Error)]
pub enum ProvisionError {
    #[error("--sumo-home {path}: {reason}")]
    BadFlag { path: PathBuf, reason: String },
    #[error("$SUMO_HOME={path}: {reason}")]
    BadEnv { path: PathBuf, reason: String },
    #[error(
        "no SUMO found (looked at --sumo-home, $SUMO_HOME, `sumo` on PATH and {venv}) and \
         provisioning is disabled (--no-provision). Install the pinned version with:\n  \
         python3 -m venv {venv} && {venv}/bin/pip install {packages}"
    )]
    NotFound { venv: String, packages: String },
    #[error("provisioning SUMO failed at `{step}`: {detail}")]
    Failed { step: String, detail: String },
    #[error(
        "provisioning SUMO stopped: `{step}` did not finish within {} s (set ${PIP_TIMEOUT_ENV} \
         to a number of seconds to wait longer); it was killed and the lock released. A pip \
         that hangs usually cannot reach its package index: check the network, proxy or \
         PIP_INDEX_URL",
        after.as_secs()
    )]
    TimedOut { step: String, after: Duration },
    #[error("${PIP_TIMEOUT_ENV}={value:?}: expected a whole number of seconds above 0")]
    BadTimeout { value: String },
    #[error(
        "{venv} holds SUMO {found}, not the pinned {PINNED_VERSION}, and provisioning is \
         disabled (--no-provision). Reinstall the pinned version with:\n  \
         {venv}/bin/pip install {packages}\nor choose a SUMO with --sumo-home"
    )]
    WrongVersion {
        venv: String,
        found: String,
        packages: String,
    },
    #[error("cannot run {binary} --version: {detail}")]
    Version { binary: PathBuf, detail: String },
    #[error(
        "`{binary} --version` did not answer within {} s; it was killed. That SUMO hangs: \
         choose another with --sumo-home, or remove it",
        after.as_secs()
    )]
    VersionHung { binary: PathBuf, after: Duration },
    #[error(
        "{} is held by {holder}, which is provisioning SUMO into {venv}, and did not finish \
         within {} s; wait for it, or stop it and run again",
        lock.display(),
        after.as_secs()
    )]
    LockHeld {
        lock: PathBuf,
        venv: String,
        holder: String,
        after: Duration,
    },
}

/// How long `sumo --version` may take (it answers at once; one that hangs is not SUMO).
pub const VERSION_TIMEOUT: Duration = Duration::from_secs(10);

/// Where a SUMO installation was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Origin {
    Flag,
    EnvSumoHome,
    Path,
    Venv,
    Provisioned,
    /// Picked explicitly by a test or a caller.
    Explicit,
}

/// A usable SUMO: its binaries, its home (for `tools/`, `data/`), its version.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SumoInstall {
    pub origin: Origin,
    pub bin_dir: PathBuf,
    pub home: Option<PathBuf>,
    /// `sumo --version`'s number, e.g. `1.28.0`.
    pub version: String,
    /// The interpreter of the venv SUMO came from, when it came from one (it has `traci`,
    /// `sumolib` and `libsumo`).
    pub python: Option<PathBuf>,
}

impl SumoInstall {
    pub fn sumo(&self) -> PathBuf {
        self.bin_dir.join("sumo")
    }

    pub fn sumo_gui(&self) -> PathBuf {
        self.bin_dir.join("sumo-gui")
    }

    pub fn netconvert(&self) -> PathBuf {
        self.bin_dir.join("netconvert")
    }

    /// Builds an install from a directory that is either a SUMO home (with `bin/sumo`) or a
    /// directory holding `sumo` itself, or from the path of a `sumo` binary.
    pub fn from_path(path: &Path, origin: Origin) -> Result<Self, String> {
        let (bin_dir, home) = if path.is_file() {
            let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
            let home = dir
                .parent()
                .filter(|h| h.join("data").is_dir())
                .map(Path::to_path_buf);
            (dir, home)
        } else if path.join("bin").join("sumo").is_file() {
            (path.join("bin"), Some(path.to_path_buf()))
        } else if path.join("sumo").is_file() {
            (path.to_path_buf(), None)
        } else if path.exists() {
            return Err("has neither bin/sumo nor sumo in it".into());
        } else {
            return Err("does not exist".into());
        };
        let bin_dir = bin_dir.canonicalize().unwrap_or(bin_dir);
        let home = home.map(|h| h.canonicalize().unwrap_or(h));
        let sumo = bin_dir.join("sumo");
        let version = sumo_version(&sumo).map_err(|e| e.to_string())?;
        let python = home.as_deref().and_then(venv_python_of_home);
        Ok(SumoInstall {
            origin,
            bin_dir,
            home,
            version,
            python,
        })
    }
}

/// Inputs of the search; the environment is passed in so tests can control it.
#[derive(Debug, Clone)]
pub struct Discovery {
    pub sumo_home_flag: Option<PathBuf>,
    pub env_sumo_home: Option<OsString>,
    pub env_path: Option<OsString>,
    pub project_root: PathBuf,
    pub allow_provision: bool,
}

impl Discovery {
    /// The search as the binary does it, from the process environment.
    pub fn from_env(sumo_home_flag: Option<PathBuf>, allow_provision: bool) -> Self {
        Discovery {
            sumo_home_flag,
            env_sumo_home: std::env::var_os("SUMO_HOME").filter(|s| !s.is_empty()),
            env_path: std::env::var_os("PATH"),
            project_root: project_root(),
            allow_provision,
        }
    }

    pub fn find(&self) -> Result<SumoInstall, ProvisionError> {
        if let Some(p) = &self.sumo_home_flag {
            return SumoInstall::from_path(p, Origin::Flag).map_err(|reason| {
                ProvisionError::BadFlag {
                    path: p.clone(),
                    reason,
                }
            });
        }
        if let Some(h) = &self.env_sumo_home {
            let p = PathBuf::from(h);
            return SumoInstall::from_path(&p, Origin::EnvSumoHome)
                .map_err(|reason| ProvisionError::BadEnv { path: p, reason });
        }
        if let Some(sumo) = self.env_path.as_ref().and_then(|p| which_in("sumo", p)) {
            if let Ok(i) = SumoInstall::from_path(&sumo, Origin::Path) {
                return Ok(i);
            }
            tracing::warn!(path = %sumo.display(), "`sumo` on PATH does not run; ignoring it");
        }
        let venv = self.project_root.join(".venv").display().to_string();
        let packages = PINNED_PACKAGES.join(" ");
        let found = match venv_sumo_home(&self.project_root.join(".venv")) {
            Some(home) => match SumoInstall::from_path(&home, Origin::Venv) {
                Ok(i) => Some(i),
                // A SUMO there that does not run (or hangs) is named, not taken for none.
                Err(reason) if !self.allow_provision => {
                    return Err(ProvisionError::Failed {
                        step: format!("check the SUMO in {}", home.display()),
                        detail: reason,
                    })
                }
                Err(reason) => {
                    eprintln!("sumo-llm-rl: the SUMO in {}: {reason}", home.display());
                    None
                }
            },
            None => None,
        };
        match (found, self.allow_provision) {
            (Some(i), _) if i.version == PINNED_VERSION => Ok(i),
            (Some(i), false) => Err(ProvisionError::WrongVersion {
                venv,
                found: i.version,
                packages,
            }),
            (None, false) => Err(ProvisionError::NotFound { venv, packages }),
            (_, true) => provision_venv(&self.project_root),
        }
    }
}

/// The project's root: `$SUMO_LLM_RL_ROOT`, else the checkout this binary was built from.
pub fn project_root() -> PathBuf {
    std::env::var_os("SUMO_LLM_RL_ROOT")
        .filter(|s| !s.is_empty())
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
}

fn which_in(name: &str, path: &OsString) -> Option<PathBuf> {
    std::env::split_paths(path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// `.venv/lib/python3.X/site-packages/sumo` under `root`, if present.
pub fn venv_sumo_home(venv: &Path) -> Option<PathBuf> {
    let lib = venv.join("lib");
    let mut entries: Vec<PathBuf> = fs::read_dir(&lib)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("python"))
        })
        .collect();
    entries.sort();
    entries
        .into_iter()
        .map(|p| p.join("site-packages").join("sumo"))
        .find(|h| h.join("bin").join("sumo").is_file())
}

fn venv_python_of_home(home: &Path) -> Option<PathBuf> {
    // .venv/lib/python3.X/site-packages/sumo -> .venv/bin/python
    let venv = home.parent()?.parent()?.parent()?.parent()?;
    let py = venv.join("bin").join("python");
    py.is_file().then_some(py)
}

/// The SUMO in `root/.venv`, if one is installed there and runs (whatever its version).
pub fn venv_install(root: &Path, origin: Origin) -> Option<SumoInstall> {
    let home = venv_sumo_home(&root.join(".venv"))?;
    SumoInstall::from_path(&home, origin).ok()
}

/// The pinned SUMO for tests and benchmarks: the project's `.venv`, provisioned if needed;
/// never whatever is on `PATH`.
pub fn pinned(root: &Path) -> Result<SumoInstall, ProvisionError> {
    match venv_install(root, Origin::Venv) {
        Some(i) if i.version == PINNED_VERSION => Ok(i),
        _ => provision_venv(root),
    }
}

/// The time limit of each provisioning step, from `$SUMO_LLM_RL_PIP_TIMEOUT` (seconds).
pub fn pip_timeout() -> Result<Duration, ProvisionError> {
    let Some(v) = std::env::var_os(PIP_TIMEOUT_ENV).filter(|v| !v.is_empty()) else {
        return Ok(DEFAULT_PIP_TIMEOUT);
    };
    let value = v.to_string_lossy().into_owned();
    match value.trim().parse::<u64>() {
        Ok(n) if n > 0 => Ok(Duration::from_secs(n)),
        _ => Err(ProvisionError::BadTimeout { value }),
    }
}

/// Creates `root/.venv` with `python3 -m venv` and installs the pinned packages (replacing
/// another version found there). Safe when several processes try at once: they serialise on
/// a lock file and the later ones find the finished install.
pub fn provision_venv(root: &Path) -> Result<SumoInstall, ProvisionError> {
    let timeout = pip_timeout()?;
    let venv = root.join(".venv");
    let lock_path = root.join(".venv.lock");
    // The holder runs at most two steps of `timeout` each (venv, pip), plus the checks.
    let wait = timeout
        .saturating_mul(2)
        .saturating_add(VERSION_TIMEOUT * 2);
    let _lock = crate::fsutil::lock(&lock_path, wait).map_err(|e| match e {
        crate::fsutil::LockError::Held { .. } => ProvisionError::LockHeld {
            lock: lock_path.clone(),
            venv: venv.display().to_string(),
            holder: e.holder(),
            after: wait,
        },
        crate::fsutil::LockError::Io(e) => ProvisionError::Failed {
            step: format!("lock {}", lock_path.display()),
            detail: e.to_string(),
        },
    })?;
    match venv_install(root, Origin::Venv) {
        Some(i) if i.version == PINNED_VERSION => return Ok(i),
        Some(i) => eprintln!(
            "sumo-llm-rl: {} holds SUMO {}, not the pinned {PINNED_VERSION}; installing the \
             pinned packages over it",
            venv.display(),
            i.version
        ),
        None => eprintln!(
            "sumo-llm-rl: no SUMO found; installing the pinned SUMO {PINNED_VERSION} into {} \
             (one-time, ~250 MB from PyPI)",
            venv.display()
        ),
    }
    if !venv.join("bin").join("python").is_file() {
        eprintln!(
            "sumo-llm-rl: creating {} with `python3 -m venv`",
            venv.display()
        );
        run_step(
            Command::new("python3").arg("-m").arg("venv").arg(&venv),
            timeout,
        )?;
    }
    let py = venv.join("bin").join("python");
    eprintln!(
        "sumo-llm-rl: pip install {} (this takes a minute)",
        PINNED_PACKAGES.join(" ")
    );
    run_step(
        Command::new(&py)
            .args(["-m", "pip", "install", "--disable-pip-version-check", "-q"])
            .args(PINNED_PACKAGES),
        timeout,
    )?;
    let mut install =
        venv_install(root, Origin::Provisioned).ok_or_else(|| ProvisionError::Failed {
            step: "locate sumo after pip install".into(),
            detail: format!(
                "{}/lib/python*/site-packages/sumo/bin/sumo is missing or does not run",
                venv.display()
            ),
        })?;
    if install.version != PINNED_VERSION {
        return Err(ProvisionError::Failed {
            step: "check the version after pip install".into(),
            detail: format!(
                "{} reports SUMO {}, expected the pinned {PINNED_VERSION}",
                install.sumo().display(),
                install.version
            ),
        });
    }
    install.origin = Origin::Provisioned;
    eprintln!(
        "sumo-llm-rl: SUMO {} ready in {}",
        install.version,
        install.bin_dir.display()
    );
    Ok(install)
}

/// Runs one provisioning step with a time limit; its output is kept for the error.
fn run_step(cmd: &mut Command, timeout: Duration) -> Result<(), ProvisionError> {
    let step = format!("{cmd:?}");
    let failed = |detail: String| ProvisionError::Failed {
        step: step.clone(),
        detail,
    };
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    crate::traci::launcher::die_with_parent(cmd);
    let mut child = cmd.spawn().map_err(|e| failed(e.to_string()))?;
    // Both pipes are drained while we wait, so a chatty step cannot block on a full pipe.
    let stdout = drain(child.stdout.take());
    let stderr = drain(child.stderr.take());
    let status = match child.wait_timeout(timeout) {
        Ok(Some(status)) => status,
        Ok(None) => {
            let _ = child.kill();
            let _ = child.wait();
            return Err(ProvisionError::TimedOut {
                step,
                after: timeout,
            });
        }
        Err(e) => return Err(failed(e.to_string())),
    };
    if status.success() {
        return Ok(());
    }
    let mut text = stderr.join().unwrap_or_default();
    text.push_str(&stdout.join().unwrap_or_default());
    let tail: Vec<&str> = text.lines().rev().take(20).collect();
    Err(failed(format!(
        "{status}\n{}",
        tail.into_iter().rev().collect::<Vec<_>>().join("\n")
    )))
}

fn drain(pipe: Option<impl Read + Send + 'static>) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        if let Some(mut p) = pipe {
            let _ = p.read_to_end(&mut bytes);
        }
        String::from_utf8_lossy(&bytes).into_owned()
    })
}

/// Runs `sumo --version` and returns the version number (`1.28.0`).
pub fn sumo_version(binary: &Path) -> Result<String, ProvisionError> {
    let err = |detail: String| ProvisionError::Version {
        binary: binary.to_path_buf(),
        detail,
    };
    let mut child = Command::new(binary)
        .arg("--version")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| err(e.to_string()))?;
    let stdout = drain(child.stdout.take());
    match child.wait_timeout(VERSION_TIMEOUT) {
        Ok(Some(_)) => {}
        Ok(None) => {
            let _ = child.kill();
            let _ = child.wait();
            return Err(ProvisionError::VersionHung {
                binary: binary.to_path_buf(),
                after: VERSION_TIMEOUT,
            });
        }
        Err(e) => return Err(err(e.to_string())),
    }
    let text = stdout.join().unwrap_or_default();
    parse_version(&text).ok_or_else(|| err(format!("unrecognised output {:?}", first_line(&text))))
}

fn first_line(s: &str) -> &str {
    s.lines().next().unwrap_or("")
}

/// The first token of `sumo --version`'s first line that starts with a digit:
/// "Eclipse SUMO sumo 1.28.0" and "Eclipse SUMO sumo Version 1.15.0" both work.
pub fn parse_version(text: &str) -> Option<String> {
    first_line(text)
        .split_whitespace()
        .find(|t| t.starts_with(|c: char| c.is_ascii_digit()))
        .map(|t| t.trim_start_matches('v').to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_both_version_banners() {
        assert_eq!(
            parse_version("Eclipse SUMO sumo 1.28.0\n Build features: x").as_deref(),
            Some("1.28.0")
        );
        assert_eq!(
            parse_version("Eclipse SUMO sumo Version 1.15.0\n").as_deref(),
            Some("1.15.0")
        );
        assert_eq!(parse_version("garbage"), None);
    }

    #[test]
    fn bad_flag_names_the_path() {
        let d = Discovery {
            sumo_home_flag: Some(PathBuf::from("/nonexistent/sumo-home")),
            env_sumo_home: None,
            env_path: None,
            project_root: PathBuf::from("/nonexistent"),
            allow_provision: false,
        };
        let e = d.find().unwrap_err().to_string();
        assert!(e.contains("/nonexistent/sumo-home"), "{e}");
        assert!(e.contains("does not exist"), "{e}");
    }

    #[test]
    fn no_provision_is_a_clear_error_with_the_command() {
        let d = Discovery {
            sumo_home_flag: None,
            env_sumo_home: None,
            env_path: Some(OsString::from("/nonexistent-bin")),
            project_root: PathBuf::from("/nonexistent-root"),
            allow_provision: false,
        };
        let e = d.find().unwrap_err().to_string();
        assert!(e.contains("--no-provision"), "{e}");
        assert!(e.contains("pip install eclipse-sumo==1.28.0"), "{e}");
        assert!(e.contains("/nonexistent-root/.venv"), "{e}");
    }
}
