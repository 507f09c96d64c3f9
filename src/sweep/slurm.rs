//! The Slurm job-array script of a sweep: one array task per shard, each running
//! `sweep --shard K/N` into its own directory; `report` merges the shards afterwards.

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

fn quote(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        s.to_owned()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The script. `exe`, `root`, `config` and `out` should be absolute (the job runs elsewhere);
/// `extra` are flags passed on to every shard (e.g. `--llm-url`).
pub fn script(
    exe: &Path,
    root: &Path,
    config: &Path,
    out: &Path,
    extra: &[String],
    o: &SlurmOptions,
) -> String {
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!("#SBATCH --job-name={}\n", quote(&o.job_name)));
    s.push_str(&format!("#SBATCH --array=1-{}\n", o.shards.max(1)));
    s.push_str("#SBATCH --ntasks=1\n");
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", o.cpus.max(1)));
    s.push_str(&format!("#SBATCH --mem={}\n", quote(&o.mem)));
    s.push_str(&format!("#SBATCH --time={}\n", quote(&o.time)));
    if let Some(p) = &o.partition {
        s.push_str(&format!("#SBATCH --partition={}\n", quote(p)));
    }
    s.push_str(&format!(
        "#SBATCH --output={}/slurm-%A_%a.out\n",
        quote(&out.display().to_string())
    ));
    s.push_str("# Written by `sumo-llm-rl sweep --emit-slurm`. Submit with: sbatch THIS_FILE\n");
    s.push_str(&format!(
        "# Afterwards: {} report {}/shard-*\n",
        quote(&exe.display().to_string()),
        quote(&out.display().to_string())
    ));
    s.push_str("set -euo pipefail\n");
    s.push_str(&format!("cd {}\n", quote(&root.display().to_string())));
    s.push_str("K=${SLURM_ARRAY_TASK_ID:?this script runs as a Slurm array task}\n");
    let mut cmd = vec![
        quote(&exe.display().to_string()),
        "sweep".into(),
        quote(&config.display().to_string()),
        "--out".into(),
        format!("{}/shard-$K", quote(&out.display().to_string())),
        "--shard".into(),
        format!("$K/{}", o.shards.max(1)),
        "--jobs".into(),
        o.cpus.max(1).to_string(),
        "--quiet".into(),
    ];
    cmd.extend(extra.iter().map(|a| quote(a)));
    s.push_str(&format!("exec {}\n", cmd.join(" ")));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_array_with_one_task_per_shard() {
        let o = SlurmOptions {
            shards: 3,
            cpus: 2,
            mem: "8G".into(),
            time: "12:00:00".into(),
            partition: Some("cpu".into()),
            job_name: "paper".into(),
        };
        let s = script(
            Path::new("/p/target/release/sumo-llm-rl"),
            Path::new("/p"),
            Path::new("/p/configs/paper.toml"),
            Path::new("/scratch/my runs"),
            &["--llm-url".into(), "http://gpu1:11434".into()],
            &o,
        );
        assert!(s.starts_with("#!/bin/bash\n"));
        for want in [
            "#SBATCH --array=1-3",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --mem=8G",
            "#SBATCH --time=12:00:00",
            "#SBATCH --partition=cpu",
            "--shard $K/3",
            "'/scratch/my runs'/shard-$K",
            "--llm-url http://gpu1:11434",
        ] {
            assert!(s.contains(want), "{want} missing:\n{s}");
        }
    }
}
