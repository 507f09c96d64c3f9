//! The Slurm job-array script of a sweep: one array task per shard, each running
//! `sweep --shard K/N` into its own directory; `report` merges the shards afterwards.
//!
//! Every value that reaches the script is checked here, whatever validated it before: a
//! newline ends an `#SBATCH` comment and runs the rest as shell, so control characters are
//! refused, Slurm's own values must have Slurm's syntax, and every shell word is quoted.

use std::path::Path;

/// Resources of one array task.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    pub shards: usize,
    pub cpus: usize,
    /// `--mem`, e.g. "8G".
    pub mem: String,
    /// `--time`, e.g. "24:00:00".
    pub time: String,
    pub partition: Option<String>,
    pub job_name: String,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SlurmError {
    #[error("{field} {value:?} contains the control character {ch:?}; it would end a line of the Slurm script")]
    Control {
        field: String,
        value: String,
        ch: char,
    },
    #[error("{field} {value:?} is not valid: expected {expected}")]
    Syntax {
        field: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("{field} {path:?} is not valid UTF-8; the Slurm script needs a path it can spell")]
    NotUtf8 { field: &'static str, path: String },
}

/// Refuses control characters (newline, CR, NUL, escape, ...) in `value`.
fn plain(field: &str, value: &str) -> Result<(), SlurmError> {
    match value.chars().find(|c| c.is_control()) {
        Some(ch) => Err(SlurmError::Control {
            field: field.to_owned(),
            value: value.to_owned(),
            ch,
        }),
        None => Ok(()),
    }
}

fn path_str<'a>(field: &'static str, p: &'a Path) -> Result<&'a str, SlurmError> {
    let s = p.to_str().ok_or_else(|| SlurmError::NotUtf8 {
        field,
        path: p.display().to_string(),
    })?;
    plain(field, s)?;
    Ok(s)
}

fn digits(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit())
}

/// `--mem`: a whole number with an optional K, M, G or T suffix (Slurm's default unit is M).
pub fn check_mem(mem: &str) -> Result<(), SlurmError> {
    plain("--slurm-mem", mem)?;
    let n = mem.strip_suffix(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
    if digits(n.unwrap_or(mem)) {
        Ok(())
    } else {
        Err(SlurmError::Syntax {
            field: "--slurm-mem",
            value: mem.to_owned(),
            expected: "a whole number with an optional K, M, G or T suffix, e.g. 8G",
        })
    }
}

/// `--time`: one of Slurm's forms M, M:S, H:M:S, D-H, D-H:M, D-H:M:S, or UNLIMITED.
pub fn check_time(time: &str) -> Result<(), SlurmError> {
    plain("--slurm-time", time)?;
    let fields = |s: &str, max: usize| {
        let parts: Vec<&str> = s.split(':').collect();
        parts.len() <= max && parts.iter().all(|p| digits(p))
    };
    let ok = match time.split_once('-') {
        _ if matches!(time, "UNLIMITED" | "INFINITE") => true,
        Some((days, rest)) => digits(days) && fields(rest, 3),
        None => fields(time, 3),
    };
    if ok {
        Ok(())
    } else {
        Err(SlurmError::Syntax {
            field: "--slurm-time",
            value: time.to_owned(),
            expected: "Slurm's M, M:S, H:M:S, D-H, D-H:M or D-H:M:S (e.g. 24:00:00) or UNLIMITED",
        })
    }
}

/// `--partition`: comma-separated partition names of letters, digits, `_`, `-` and `.`.
pub fn check_partition(p: &str) -> Result<(), SlurmError> {
    plain("--slurm-partition", p)?;
    let name = |n: &str| {
        !n.is_empty()
            && n.chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
    };
    if p.split(',').all(name) {
        Ok(())
    } else {
        Err(SlurmError::Syntax {
            field: "--slurm-partition",
            value: p.to_owned(),
            expected: "partition names of letters, digits, '_', '-' and '.', comma-separated",
        })
    }
}

/// One shell word: bare when it cannot mean anything else, single-quoted otherwise.
fn quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        s.to_owned()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Text for inside a double-quoted `#SBATCH` value. sbatch reads these lines itself, not the
/// shell: it strips the quotes, takes a backslash as an escape (inside quotes too) and ends
/// the line at an unquoted `#`; in `--output`, `%` starts a file-name pattern unless doubled.
fn sbatch_escape(s: &str, pattern: bool) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '"' | '\\' => out.extend(['\\', c]),
            '%' if pattern => out.push_str("%%"),
            _ => out.push(c),
        }
    }
    out
}

/// The paths the script names; all should be absolute (the job runs elsewhere).
#[derive(Debug, Clone, Copy)]
pub struct Paths<'a> {
    pub exe: &'a Path,
    pub root: &'a Path,
    pub config: &'a Path,
    pub out: &'a Path,
}

fn check_options(o: &SlurmOptions) -> Result<(), SlurmError> {
    plain("the Slurm job name (from the sweep name)", &o.job_name)?;
    check_mem(&o.mem)?;
    check_time(&o.time)?;
    if let Some(p) = &o.partition {
        check_partition(p)?;
    }
    Ok(())
}

/// The script, or an error naming the first value that cannot go into it safely. `extra` are
/// flags passed on to every shard (e.g. `--llm-url`).
pub fn script(p: Paths, extra: &[String], o: &SlurmOptions) -> Result<String, SlurmError> {
    check_options(o)?;
    let exe = path_str("the program path", p.exe)?;
    let root = path_str("the project directory", p.root)?;
    let config = path_str("the sweep file", p.config)?;
    let out = path_str("--out", p.out)?;
    for a in extra {
        plain("a flag passed to the shards", a)?;
    }
    let shards = o.shards.max(1);
    let cpus = o.cpus.max(1);
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "#SBATCH --job-name=\"{}\"\n",
        sbatch_escape(&o.job_name, false)
    ));
    s.push_str(&format!("#SBATCH --array=1-{shards}\n"));
    s.push_str("#SBATCH --ntasks=1\n");
    s.push_str(&format!("#SBATCH --cpus-per-task={cpus}\n"));
    s.push_str(&format!("#SBATCH --mem={}\n", o.mem));
    s.push_str(&format!("#SBATCH --time={}\n", o.time));
    if let Some(part) = &o.partition {
        s.push_str(&format!("#SBATCH --partition={part}\n"));
    }
    // %A_%a: the array job's id and the task's index, Slurm's patterns (not escaped).
    s.push_str(&format!(
        "#SBATCH --output=\"{}/slurm-%A_%a.out\"\n",
        sbatch_escape(out, true)
    ));
    s.push_str("# Written by `sumo-llm-rl sweep --emit-slurm`. Submit with: sbatch THIS_FILE\n");
    s.push_str(&format!(
        "# Afterwards: {} report {}/shard-*\n",
        quote(exe),
        quote(out)
    ));
    s.push_str("set -euo pipefail\n");
    s.push_str(&format!("cd {}\n", quote(root)));
    s.push_str("K=${SLURM_ARRAY_TASK_ID:?this script runs as a Slurm array task}\n");
    // Checked once here, so the bare $K below is one word.
    s.push_str(
        "case $K in ''|*[!0-9]*) echo \"SLURM_ARRAY_TASK_ID=$K is not a task number\" >&2; exit 2;; esac\n",
    );
    let mut cmd = vec![
        quote(exe),
        "sweep".into(),
        quote(config),
        "--out".into(),
        format!("{}/shard-$K", quote(out)),
        "--shard".into(),
        format!("$K/{shards}"),
        "--jobs".into(),
        cpus.to_string(),
        "--quiet".into(),
    ];
    cmd.extend(extra.iter().map(|a| quote(a)));
    s.push_str(&format!("exec {}\n", cmd.join(" ")));
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options() -> SlurmOptions {
        SlurmOptions {
            shards: 3,
            cpus: 2,
            mem: "8G".into(),
            time: "12:00:00".into(),
            partition: Some("cpu".into()),
            job_name: "paper".into(),
        }
    }

    fn paths(out: &Path) -> Paths<'_> {
        Paths {
            exe: Path::new("/p/target/release/sumo-llm-rl"),
            root: Path::new("/p"),
            config: Path::new("/p/configs/paper.toml"),
            out,
        }
    }

    #[test]
    fn an_array_with_one_task_per_shard() {
        let s = script(
            paths(Path::new("/scratch/my runs")),
            &["--llm-url".into(), "http://gpu1:11434".into()],
            &options(),
        )
        .unwrap();
        assert!(s.starts_with("#!/bin/bash\n"));
        for want in [
            "#SBATCH --array=1-3",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --mem=8G",
            "#SBATCH --time=12:00:00",
            "#SBATCH --partition=cpu",
            "#SBATCH --output=\"/scratch/my runs/slurm-%A_%a.out\"",
            "--shard $K/3",
            "'/scratch/my runs'/shard-$K",
            "--llm-url http://gpu1:11434",
        ] {
            assert!(s.contains(want), "{want} missing:\n{s}");
        }
    }

    #[test]
    fn slurm_values_must_have_slurm_syntax() {
        for ok in ["8G", "512", "16000M", "1t", "0"] {
            assert_eq!(check_mem(ok), Ok(()), "{ok}");
        }
        for bad in ["", "8 G", "8GB", "-1", "8G;id", "1.5G"] {
            assert!(check_mem(bad).is_err(), "{bad}");
        }
        for ok in [
            "30",
            "30:00",
            "24:00:00",
            "2-0",
            "2-12:00",
            "2-12:00:00",
            "UNLIMITED",
        ] {
            assert_eq!(check_time(ok), Ok(()), "{ok}");
        }
        for bad in ["", "1:2:3:4", "1h", "-1", "2-", "a-1", "12:00:00 ", "1::0"] {
            assert!(check_time(bad).is_err(), "{bad}");
        }
        for ok in ["cpu", "gpu-a100,cpu", "long_q.1"] {
            assert_eq!(check_partition(ok), Ok(()), "{ok}");
        }
        for bad in ["", "cpu,", "a b", "cpu;id", "$(id)"] {
            assert!(check_partition(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn control_characters_are_refused_with_the_field_named() {
        let p = paths(Path::new("/out"));
        let mut o = options();
        o.job_name = "sumo-llm-rl-x\nid".into();
        let e = script(p, &[], &o).unwrap_err().to_string();
        assert!(e.contains("job name") && e.contains("'\\n'"), "{e}");
        let mut o = options();
        o.time = "1:00\r".into();
        let e = script(p, &[], &o).unwrap_err().to_string();
        assert!(e.contains("--slurm-time") && e.contains("'\\r'"), "{e}");
        let e = script(p, &["--llm-url".into(), "http://a\0b".into()], &options())
            .unwrap_err()
            .to_string();
        assert!(e.contains("flag passed") && e.contains("'\\0'"), "{e}");
        let e = script(paths(Path::new("/out\n/x")), &[], &options())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--out") && e.contains("'\\n'"), "{e}");
    }

    #[test]
    fn sbatch_values_escape_quotes_backslashes_and_patterns() {
        assert_eq!(
            sbatch_escape("a \"b\" \\ 100%", true),
            r#"a \"b\" \\ 100%%"#
        );
        assert_eq!(sbatch_escape("x#y%", false), "x#y%");
        assert_eq!(quote(""), "''");
        assert_eq!(quote("it's"), "'it'\\''s'");
    }
}
