//! What a resume must repeat: every setting that determines training, read back from the
//! resolved `config.toml` (nets and the scoring prompt by content), compared with the
//! checkpoint's before anything is written.

use std::path::Path;

use super::llm_setup::{by_name, llm_settings};
use super::{AgentKind, Result, RunError, RunSpec};
use crate::agent::train::{self, CheckpointMeta};
use crate::scenario::Scenario;

/// Settings by their dotted names in `config.toml`.
pub(super) type Settings = std::collections::BTreeMap<String, String>;

/// Top-level keys of `config.toml` that do not change what training does: where results go,
/// how long it runs and how it is evaluated, the machine's paths, the simulator
/// implementation (TraCI and libsumo give the same records), the profile (its effect is in
/// the resolved values), the LLM's transport, and the net's name (its content is compared).
pub(super) const NOT_TRAINING: &[&str] = &[
    "out",
    "steps",
    "episodes",
    "eval_nets",
    "resume",
    "model",
    "checkpoint_every",
    "llm_timeout_s",
    "llm_in_flight",
    "llm_retries",
    "llm_cache",
    "llm_cache_only",
    "sumo_binary",
    "prompts",
    "profile",
    "backend",
    "train_net",
];

/// Keys that matter to the shaped agent only.
pub(super) const SHAPED_ONLY: &[&str] =
    &["llm", "llm_mode", "llm_decoding", "on_llm_error", "scheme"];

/// Every setting of this run that determines training, from its resolved `config.toml`,
/// with the training net's files and (shaped) the scoring prompt by content hash.
pub(super) fn training_settings(root: &Path, spec: &RunSpec, toml_text: &str) -> Result<Settings> {
    let table: toml::Table = toml_text
        .parse()
        .map_err(|e| RunError::Usage(format!("cannot read back the configuration: {e}")))?;
    let mut out = Settings::new();
    for (k, v) in &table {
        flatten(k, v, &mut out);
    }
    let shaped = spec.agent == AgentKind::Shaped;
    out.retain(|k, _| {
        let top = k.split('.').next().unwrap_or(k);
        !NOT_TRAINING.contains(&top) && (shaped || !SHAPED_ONLY.contains(&top))
    });
    if let Some(net) = &spec.train_net {
        out.insert(
            "train_net_sha256".into(),
            Scenario::load(net, root)?.content_hash()?,
        );
    }
    if shaped {
        let prompt = spec
            .prompts
            .join(crate::llm::prompt::PromptKind::Shaping.file_name());
        let bytes = std::fs::read(&prompt).unwrap_or_default();
        out.insert(
            "shaping_prompt_sha256".into(),
            crate::fsutil::sha256_hex(&bytes),
        );
    }
    Ok(out)
}

pub(super) fn flatten(key: &str, v: &toml::Value, out: &mut Settings) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                flatten(&format!("{key}.{k}"), v, out);
            }
        }
        other => {
            out.insert(key.to_owned(), other.to_string());
        }
    }
}

/// Before a resume rewrites `config.toml`, the part that wrote it keeps its own copy as
/// `config.part-N.toml` (N = 1, 2, ...), so every part's settings stay on record.
pub(super) fn keep_earlier_config(dir: &Path) -> Result<()> {
    let current = dir.join("config.toml");
    if !current.is_file() {
        return Ok(());
    }
    let n = (1..=u32::MAX)
        .find(|n| !dir.join(format!("config.part-{n}.toml")).exists())
        .unwrap_or(u32::MAX);
    let kept = dir.join(format!("config.part-{n}.toml"));
    std::fs::copy(&current, &kept).map_err(|error| RunError::Write { path: kept, error })?;
    Ok(())
}

/// The settings that differ between a checkpoint's and this run's, each named with both
/// values (`(none)` where one side lacks it).
pub(super) fn differing(theirs: &Settings, ours: &Settings) -> Vec<String> {
    let keys: std::collections::BTreeSet<&String> = theirs.keys().chain(ours.keys()).collect();
    let show = |m: &Settings, k: &String| m.get(k).map_or("(none)".to_owned(), Clone::clone);
    // A setting added since a checkpoint was written is absent from it, which means the
    // value every run had before the setting existed.
    let before = |k: &String| ADDED_SINCE.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    let same = |k: &String| match (theirs.get(k), ours.get(k)) {
        (None, Some(v)) => before(k) == Some(v.as_str()),
        (a, b) => a == b,
    };
    keys.into_iter()
        .filter(|k| !same(k))
        .map(|k| format!("{k}: {} -> {}", show(theirs, k), show(ours, k)))
        .collect()
}

/// Settings that determine training but were added after checkpoints were first written,
/// with the value those checkpoints were trained with.
const ADDED_SINCE: &[(&str, &str)] = &[
    ("dqn.double_q", "false"),
    ("dqn.n_steps", "1"),
    ("dqn.select_candidates", "0"),
    ("dqn.select_every", "2500"),
    ("dqn.select_episodes", "30"),
];

/// Refuses a `--resume` whose checkpoint was trained on another net, by another agent or
/// scheme, or with other settings, before anything in the run directory is written.
pub(super) fn check_resume(root: &Path, spec: &RunSpec, settings: &Settings) -> Result<()> {
    let (dir, meta) = train::read_meta(&spec.out)?;
    check_same_agent(root, spec, &dir, &meta)?;
    if meta.obs_mode != spec.env.observation.mode {
        return Err(RunError::Usage(format!(
            "checkpoint in {} was trained with observation mode {:?}, but this run uses {:?} \
             (pass --obs-mode)",
            dir.display(),
            meta.obs_mode,
            spec.env.observation.mode
        )));
    }
    let theirs = meta.envs.unwrap_or(1);
    if theirs != spec.envs as u64 {
        return Err(RunError::Usage(format!(
            "checkpoint in {} was trained with --envs {theirs}, but this run asks for --envs {}; \
             resume with --envs {theirs}",
            dir.display(),
            spec.envs
        )));
    }
    check_resume_llm(&dir, &meta, spec)?;
    // Older checkpoints do not record their settings: only the DQN's can be compared then.
    let diff = meta
        .settings
        .as_ref()
        .map_or_else(Vec::new, |theirs| differing(theirs, settings));
    if !diff.is_empty() {
        return Err(RunError::Usage(format!(
            "checkpoint in {} was trained with other settings than this run asks for \
             (checkpoint -> this run):\n  {}\nresume with the same settings or use another --out",
            dir.display(),
            diff.join("\n  ")
        )));
    }
    if meta.config != spec.dqn {
        return Err(RunError::Usage(format!(
            "{} was trained with other DQN settings than this run's; resume with the same \
             configuration (theirs: {:?})",
            dir.join(train::META_FILE).display(),
            meta.config
        )));
    }
    Ok(())
}

/// A shaped resume must score with what the checkpoint scored with: the first setting that
/// differs is named with both values. Checkpoints that do not record it are not compared.
pub(super) fn check_resume_llm(dir: &Path, meta: &CheckpointMeta, spec: &RunSpec) -> Result<()> {
    let (Some(theirs), AgentKind::Shaped) = (&meta.llm, spec.agent) else {
        return Ok(());
    };
    let ours = llm_settings(spec);
    // Older checkpoints record the prompts' path; their content is compared elsewhere.
    for (name, value) in theirs.iter().filter(|(n, _)| n.as_str() != "prompts") {
        let asked = ours.get(name).map_or("(none)", String::as_str);
        if asked != value {
            return Err(RunError::Usage(format!(
                "checkpoint in {} was shaped with LLM {name} {value:?}, but this run asks for \
                 {asked:?}; resume with the same LLM settings or use another --out",
                dir.display()
            )));
        }
    }
    Ok(())
}

/// The checkpoint's net, agent and scheme against this run's.
fn check_same_agent(root: &Path, spec: &RunSpec, dir: &Path, meta: &CheckpointMeta) -> Result<()> {
    let net = spec
        .train_net
        .as_deref()
        .ok_or_else(|| RunError::Usage("a trained agent needs a training net (--net)".into()))?;
    let net = Scenario::load(net, root)?.name;
    let scheme = |agent: &str, scheme: Option<crate::agent::shaping::Scheme>| match scheme {
        Some(s) if agent == "shaped" => format!(" (scheme {})", by_name(&s)),
        _ => String::new(),
    };
    let asked_scheme = (spec.agent == AgentKind::Shaped).then_some(spec.scheme);
    // Older checkpoints do not record their agent: only their net can be compared.
    let same = meta.train_net == net
        && meta.agent.as_deref().is_none_or(|a| a == spec.agent.name())
        && (meta.agent.is_none() || meta.scheme == asked_scheme);
    if !same {
        let theirs = meta.agent.as_deref().unwrap_or("rl or shaped");
        return Err(RunError::Usage(format!(
            "checkpoint in {} was trained on {} with agent {theirs}{}; this run asks for {net} \
             with agent {}{}; resume with the same settings or use another --out",
            dir.display(),
            meta.train_net,
            scheme(theirs, meta.scheme),
            spec.agent.name(),
            scheme(spec.agent.name(), asked_scheme),
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setting_added_since_the_checkpoint_differs_only_from_its_old_value() {
        let set = |kv: &[(&str, &str)]| -> Settings {
            kv.iter()
                .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
                .collect()
        };
        let theirs = set(&[("dqn.gamma", "0.98")]);
        let ours = set(&[("dqn.gamma", "0.98"), ("dqn.n_steps", "1")]);
        assert!(differing(&theirs, &ours).is_empty());
        let ours = set(&[("dqn.gamma", "0.98"), ("dqn.n_steps", "3")]);
        assert_eq!(differing(&theirs, &ours), ["dqn.n_steps: (none) -> 3"]);
        let ours = set(&[("dqn.gamma", "0.9"), ("env.x", "1")]);
        assert_eq!(differing(&theirs, &ours).len(), 2);
    }
}
