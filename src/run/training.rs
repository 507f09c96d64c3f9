//! Training a run's DQN: the environment or vector it trains on, the checkpoint plan (new or
//! resumed), and the shaped agent's LLM statistics (`train-llm.json`).

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};

use super::llm_setup::{cached_llm, llm_settings};
use super::resume::Settings;
use super::{write, AgentKind, Result, RunError, RunSpec};
use crate::agent::dqn::Dqn;
use crate::agent::train::{self, CheckpointMeta, CheckpointPlan, EnvAdapter};
use crate::env::Env;
use crate::provision::SumoInstall;
use crate::scenario::Scenario;

pub(super) fn make_env(sumo: &SumoInstall, root: &Path, net: &str, spec: &RunSpec) -> Result<Env> {
    let mut scenario = Scenario::load(net, root)?.with_traffic(&spec.env.traffic)?;
    scenario.output_dir = Some(spec.out.join("sumo-output"));
    // SUMO's warnings (one per collision) go to the run's log, not the terminal.
    let log = spec.out.join("sumo.log");
    let sim = crate::sim::start_logged(
        spec.backend,
        sumo,
        &scenario,
        spec.seed,
        spec.gui,
        Some(&log),
    )?;
    Ok(Env::new(sim, scenario, spec.env.clone(), spec.ego_start)?)
}

pub(super) fn steps_bar(total: u64, done: u64, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total);
    pb.set_position(done);
    pb.set_style(
        ProgressStyle::with_template(
            "train [{bar:30}] {pos}/{len} steps {per_sec} ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb
}

/// Trains (or resumes) the DQN on `spec.train_net`; returns the learner and its log.
pub(super) fn train_rl(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    settings: Settings,
) -> Result<(Dqn, train::TrainLog)> {
    let net = spec
        .train_net
        .as_deref()
        .ok_or_else(|| RunError::Usage("a trained agent needs a training net (--net)".into()))?;
    // A vector's environments start in their own threads; this one is only for one.
    let mut env = match spec.envs {
        1 => Some(make_env(sumo, root, net, spec)?),
        _ => None,
    };
    let train_net = Scenario::load(net, root)?.name;
    let (mut dqn, mut plan) = checkpoint_plan(spec, train_net)?;
    plan.meta.settings = Some(settings);
    let bar = steps_bar(spec.steps, dqn.steps(), spec.quiet);
    let Some(env) = env.as_mut() else {
        let log = train_vector(sumo, root, net, spec, &mut dqn, &mut plan, &bar)?;
        bar.finish_and_clear();
        return Ok((dqn, log));
    };
    let started = plan
        .meta
        .env_episodes
        .as_ref()
        .map_or(0, |e| e.iter().sum());
    let mut adapter =
        EnvAdapter::with_resets(env, spec.seed, spec.train_resets).resumed_after(started);
    let log = if spec.agent == AgentKind::Shaped {
        train_shaped_agent(spec, &mut dqn, &mut plan, |dqn, shaper, plan| {
            train::train_shaped(
                dqn,
                &mut adapter,
                Some(shaper),
                spec.steps,
                Some(plan),
                &bar,
            )
        })?
    } else {
        train::train(&mut dqn, &mut adapter, spec.steps, Some(&mut plan), &bar)?
    };
    bar.finish_and_clear();
    Ok((dqn, log))
}

/// The learner and its checkpoint plan: from the checkpoint in `spec.out` when resuming
/// (with the rows of `train.csv` written before), else new; the plan's metadata describes
/// this run.
pub(super) fn checkpoint_plan(spec: &RunSpec, train_net: String) -> Result<(Dqn, CheckpointPlan)> {
    let mut earlier = Vec::new();
    let (dqn, meta) = if resuming(spec) {
        let (dqn, meta) = train::load_checkpoint(&spec.out, &spec.env.observation)?;
        earlier = train::resumed_rows(&spec.out, &meta)?;
        (dqn, meta)
    } else {
        let dqn = Dqn::new(spec.dqn.clone())?;
        let meta = CheckpointMeta {
            total_steps: spec.steps,
            ..CheckpointMeta::new(spec.dqn.clone(), spec.env.observation.mode, train_net)
        };
        (dqn, meta)
    };
    let mut plan = CheckpointPlan {
        dir: spec.out.clone(),
        every: spec.checkpoint_every,
        meta,
        train_csv: true,
        earlier,
    };
    plan.meta.total_steps = spec.steps;
    plan.meta.agent = Some(spec.agent.name().into());
    plan.meta.scheme = (spec.agent == AgentKind::Shaped).then_some(spec.scheme);
    plan.meta.envs = Some(spec.envs as u64);
    plan.meta.llm = (spec.agent == AgentKind::Shaped).then(|| llm_settings(spec));
    Ok((dqn, plan))
}

/// The shaped agent's training (`train` runs it with the shaper), its LLM's statistics
/// written to `train-llm.json` whether it finished or stopped: what was spent is worth
/// knowing.
pub(super) fn train_shaped_agent(
    spec: &RunSpec,
    dqn: &mut Dqn,
    plan: &mut CheckpointPlan,
    train: impl FnOnce(
        &mut Dqn,
        &mut dyn train::Shaper,
        &mut CheckpointPlan,
    ) -> train::Result<train::TrainLog>,
) -> Result<train::TrainLog> {
    let mut scorer = crate::agent::llm_scorer::LlmScorer::new(
        cached_llm(spec)?.with_workers(spec.llm_in_flight),
        crate::llm::prompt::Template::load(crate::llm::prompt::PromptKind::Shaping, &spec.prompts)?,
        spec.llm_mode,
        spec.on_llm_error,
    );
    let started = std::time::Instant::now();
    let mut shaper = crate::agent::shaping::LlmShaper::new(&mut scorer, spec.scheme);
    let result = train(dqn, &mut shaper, plan);
    let wall_s = result
        .as_ref()
        .map_or(started.elapsed().as_secs_f64(), |l| l.wall_s);
    let stats = scorer.llm.stats.report();
    let mut json = serde_json::json!({
        "llm": stats,
        "scheme": spec.scheme,
        "in_flight": spec.llm_in_flight,
        "envs": spec.envs,
        "finished": result.is_ok(),
        "train_steps": dqn.steps(),
        "train_wall_s": wall_s,
        "llm_calls_per_step": if dqn.steps() > 0 { stats.calls as f64 / dqn.steps() as f64 } else { 0.0 },
        "llm_wait_s": stats.wait_s,
        "llm_wait_share": if wall_s > 0.0 { stats.wait_s / wall_s } else { 0.0 },
    });
    json["earlier"] = earlier_llm_stats(&spec.out.join("train-llm.json"), spec.resume);
    write(
        &spec.out.join("train-llm.json"),
        json.to_string().as_bytes(),
    )?;
    Ok(result?)
}

/// `--envs N` (N > 1): RL-only DQN training on a vector of N TraCI environments.
pub(super) fn train_vector(
    sumo: &SumoInstall,
    root: &Path,
    net: &str,
    spec: &RunSpec,
    dqn: &mut Dqn,
    plan: &mut CheckpointPlan,
    bar: &ProgressBar,
) -> Result<train::TrainLog> {
    if !matches!(spec.agent, AgentKind::Rl | AgentKind::Shaped) || spec.gui {
        return Err(RunError::Usage(format!(
            "--envs {} trains the rl and shaped agents without --gui; use --envs 1",
            spec.envs
        )));
    }
    let vspec = crate::env::vector::VecEnvSpec {
        backend: spec.backend,
        sumo: sumo.clone(),
        scenario: Scenario::load(net, root)?.with_traffic(&spec.env.traffic)?,
        cfg: spec.env.clone(),
        start: spec.ego_start,
        log: Some(spec.out.join("sumo.log")),
    };
    let vector = crate::env::vector::launch(vspec, spec.envs, spec.seed)?;
    let started = plan.meta.env_episodes.clone().unwrap_or_default();
    let mut adapter =
        train::VecEnvAdapter::resumed_after(vector, spec.seed, spec.train_resets, started);
    if spec.agent == AgentKind::Shaped {
        return train_shaped_agent(spec, dqn, plan, |dqn, shaper, plan| {
            let total = spec.steps;
            train::train_vec_shaped(dqn, &mut adapter, Some(shaper), total, Some(plan), bar)
        });
    }
    Ok(train::train_vec(
        dqn,
        &mut adapter,
        spec.steps,
        Some(plan),
        bar,
    )?)
}

/// Whether this run continues the training whose checkpoint is in `spec.out`.
pub(super) fn resuming(spec: &RunSpec) -> bool {
    spec.resume && spec.out.join(train::META_FILE).is_file()
}

/// The LLM statistics of the processes a resumed run continues (their `train-llm.json`s, the
/// oldest first), so a resume adds its own instead of replacing them.
pub(super) fn earlier_llm_stats(path: &Path, resume: bool) -> serde_json::Value {
    let previous = std::fs::read(path)
        .ok()
        .filter(|_| resume)
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok());
    let Some(mut previous) = previous else {
        return serde_json::json!([]);
    };
    let mut earlier = match previous.get_mut("earlier").map(serde_json::Value::take) {
        Some(serde_json::Value::Array(a)) => a,
        _ => Vec::new(),
    };
    if let Some(o) = previous.as_object_mut() {
        o.remove("earlier");
    }
    earlier.push(previous);
    serde_json::Value::Array(earlier)
}
