//! The sweep file (`configs/paper.toml`, `configs/smoke.toml`) and its expansion into cells:
//! one cell per (family, agent, LLM, scheme, training steps, seed), each evaluated on every
//! evaluation net. Unknown keys and duplicate cells are errors naming the key or the cell.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::agent::shaping::Scheme;
use crate::eval::metrics::BASELINE_AGENTS;

#[derive(Debug, thiserror::Error)]
pub enum GridError {
    #[error("{path}: {detail}")]
    File { path: PathBuf, detail: String },
    #[error("{path}: group {group} ({family}): {detail}")]
    Group {
        path: PathBuf,
        group: usize,
        family: String,
        detail: String,
    },
    #[error(
        "{path}: cell {name:?} appears twice (groups {first} and {second}); cell names are made \
         of the family, the LLM's label, the scheme, the steps and the seed, with every other \
         character than a-z, 0-9, '-' and '.' as '_': give colliding LLMs distinct labels in \
         [llms]"
    )]
    Duplicate {
        path: PathBuf,
        name: String,
        first: usize,
        second: usize,
    },
}

/// The `[sweep]` table: what every cell shares unless its group says otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    pub name: String,
    /// The default output directory (relative to the project root).
    #[serde(default)]
    pub out: Option<PathBuf>,
    pub train_net: String,
    pub eval_nets: Vec<String>,
    #[serde(default = "default_episodes")]
    pub episodes: u64,
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Extra command-line flags for every cell (e.g. `["--llm-mode", "logprobs"]`).
    #[serde(default)]
    pub args: Vec<String>,
}

fn default_episodes() -> u64 {
    100
}

fn default_seeds() -> Vec<u64> {
    vec![42]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// DQN on the environment reward.
    Rl,
    /// The LLM picks every action.
    Llm,
    /// DQN with LLM-shaped rewards.
    Hybrid,
    /// Reference policies (idle, random).
    Baseline,
}

impl Family {
    pub fn name(self) -> &'static str {
        match self {
            Family::Rl => "rl",
            Family::Llm => "llm",
            Family::Hybrid => "hybrid",
            Family::Baseline => "baseline",
        }
    }
}

/// One `[[group]]`: a family and the lists it is crossed over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Group {
    pub family: Family,
    /// Baseline agents: "idle", "random", "sumo".
    #[serde(default)]
    pub agents: Vec<String>,
    #[serde(default)]
    pub llms: Vec<String>,
    #[serde(default)]
    pub schemes: Vec<Scheme>,
    #[serde(default)]
    pub steps: Vec<u64>,
    #[serde(default)]
    pub seeds: Option<Vec<u64>>,
    #[serde(default)]
    pub episodes: Option<u64>,
    #[serde(default)]
    pub eval_nets: Option<Vec<String>>,
    /// The net this group's agents train on (default: the sweep's `train_net`); part of the
    /// cells' names, so that one grid can train on every net.
    #[serde(default)]
    pub train_net: Option<String>,
    #[serde(default)]
    pub args: Vec<String>,
    /// Trained models to evaluate instead of training (checkpoint directories, e.g. from
    /// `import-sb3`): one cell each, seeded in turn by `seeds` (one per model) or 0, 1, ...;
    /// `steps`, `llms` and `schemes` then describe the models (at most one value each).
    #[serde(default)]
    pub models: Vec<PathBuf>,
    /// What the models were trained on, as tables show it (default: the sweep's train_net),
    /// e.g. "highway-fast (authors)" to keep them apart from ours.
    #[serde(default)]
    pub trained_on: Option<String>,
}

/// One `[[traffic]]`: a level of the evaluation's traffic axis. Every cell is evaluated on
/// every net at every level, into `eval/<net>@<name>/`; absent fields keep the net's own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrafficLevel {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demand_scale: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truck_share: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_spread: Option<f64>,
}

impl TrafficLevel {
    /// The eval flags of this level.
    pub fn args(&self) -> Vec<String> {
        [
            ("--demand-scale", self.demand_scale),
            ("--truck-share", self.truck_share),
            ("--sigma", self.sigma),
            ("--speed-spread", self.speed_spread),
        ]
        .into_iter()
        .filter_map(|(f, v)| v.map(|v| [f.to_owned(), v.to_string()]))
        .flatten()
        .collect()
    }

    fn traffic(&self) -> crate::traffic::Traffic {
        let d = crate::traffic::Traffic::default();
        crate::traffic::Traffic {
            demand_scale: self.demand_scale.unwrap_or(d.demand_scale),
            truck_share: self.truck_share,
            sigma: self.sigma,
            speed_spread: self.speed_spread.unwrap_or(d.speed_spread),
        }
    }
}

/// Every (net, traffic level, directory under `eval/`) of a cell evaluating `nets` at the
/// `traffic` levels (none: each net once, at its own traffic).
pub fn evaluations<'a>(
    nets: &'a [String],
    traffic: &'a [TrafficLevel],
) -> Vec<(&'a str, Option<&'a TrafficLevel>, String)> {
    let levels: Vec<Option<&TrafficLevel>> = if traffic.is_empty() {
        vec![None]
    } else {
        traffic.iter().map(Some).collect()
    };
    nets.iter()
        .flat_map(|net| {
            levels
                .iter()
                .map(move |l| (net.as_str(), *l, eval_dir_name(net, *l)))
        })
        .collect()
}

/// The directory name of `net`'s evaluation at traffic `level` under a cell's `eval/`.
pub fn eval_dir_name(net: &str, level: Option<&TrafficLevel>) -> String {
    let base = crate::eval::net_dir_name(net);
    match level {
        Some(l) => format!("{base}@{}", l.name),
        None => base,
    }
}

/// A published number to show beside ours: matches every cell whose fields equal the given
/// ones (absent fields match anything).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperEntry {
    pub family: Family,
    #[serde(default)]
    pub llm: Option<String>,
    #[serde(default)]
    pub scheme: Option<Scheme>,
    #[serde(default)]
    pub steps: Option<u64>,
    pub net: String,
    /// Success rate, percent.
    pub sr: f64,
    pub lc: f64,
    pub speed: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    pub sweep: SweepSection,
    /// Display names of the LLMs, by spec (e.g. "ollama:qwen3:14b" = "Qwen3-14B").
    #[serde(default)]
    pub llms: BTreeMap<String, String>,
    #[serde(default)]
    pub group: Vec<Group>,
    /// The evaluation's traffic axis (none: the nets' own traffic, into `eval/<net>/`).
    #[serde(default)]
    pub traffic: Vec<TrafficLevel>,
    #[serde(default)]
    pub paper: Vec<PaperEntry>,
}

/// The paper's numbers for one evaluation net.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaperValue {
    pub sr: f64,
    pub lc: f64,
    pub speed: f64,
}

/// One unit of work: train (if the agent trains), then evaluate on every net. Written as
/// `cell.json` in the cell's directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub name: String,
    pub family: Family,
    /// The `--agent` value: rl, llm, shaped, idle, random.
    pub agent: String,
    pub llm: Option<String>,
    pub llm_label: Option<String>,
    pub scheme: Option<Scheme>,
    pub train_steps: Option<u64>,
    pub train_net: Option<String>,
    pub seed: u64,
    pub eval_nets: Vec<String>,
    pub episodes: u64,
    /// Extra flags (the sweep's, then the group's).
    pub args: Vec<String>,
    /// The paper's values per evaluation net, where the sweep file gives them.
    #[serde(default)]
    pub paper: BTreeMap<String, PaperValue>,
    /// A trained model this cell evaluates instead of training one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<PathBuf>,
    /// The traffic levels every net is evaluated at (empty: the net's own).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub traffic: Vec<TrafficLevel>,
}

impl Cell {
    pub fn trains(&self) -> bool {
        self.train_steps.is_some() && self.model.is_none()
    }

    /// Every evaluation: (net, traffic level, directory name under `eval/`).
    pub fn evals(&self) -> Vec<(&str, Option<&TrafficLevel>, String)> {
        evaluations(&self.eval_nets, &self.traffic)
    }
}

/// A name fit for a directory: lower case, `[a-z0-9-_.]` only.
fn slug(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        match c {
            'a'..='z' | '0'..='9' | '-' | '.' => out.push(c),
            'A'..='Z' => out.push(c.to_ascii_lowercase()),
            _ => out.push('_'),
        }
    }
    out.trim_matches('_').to_owned()
}

/// A sweep name: `[A-Za-z0-9._-]+`, not `.` and without `..`, so it is one plain directory
/// name under `runs/`.
fn check_slug(field: &str, name: &str) -> Result<(), String> {
    let plain = name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if name.is_empty() || !plain || name == "." || name.contains("..") {
        return Err(format!(
            "{field} {name:?}: expected a plain name of letters, digits, '-', '_' and '.' \
             (no '/', no '..')"
        ));
    }
    Ok(())
}

fn check_episodes(field: &str, n: u64) -> Result<(), String> {
    let max = crate::eval::MAX_EPISODES;
    if !(1..=max).contains(&n) {
        return Err(format!(
            "{field} = {n}: expected 1 ..= {max} episodes per net"
        ));
    }
    Ok(())
}

/// Refuses a string with a control character (a newline ends a line of a Slurm script or
/// a log; NUL cuts a file name).
fn no_control<'a>(field: &str, values: impl IntoIterator<Item = &'a String>) -> Result<(), String> {
    match values.into_iter().find(|v| v.chars().any(char::is_control)) {
        Some(v) => Err(format!(
            "{field}: {v:?} holds a control character (newline, tab, ...)"
        )),
        None => Ok(()),
    }
}

/// `20000` -> `20k`.
fn steps_label(n: u64) -> String {
    if n >= 1000 && n.is_multiple_of(1000) {
        format!("{}k", n / 1000)
    } else {
        n.to_string()
    }
}

/// The label of an LLM spec: the sweep's `[llms]` name, else the model part of the spec.
fn llm_label(file: &SweepFile, spec: &str) -> String {
    if let Some(l) = file.llms.get(spec) {
        return l.clone();
    }
    let model = spec.split_once(':').map_or(spec, |(_, m)| m);
    model.rsplit_once('@').map_or(model, |(m, _)| m).to_owned()
}

/// The lists a group is crossed over: agents, LLMs, schemes, training steps.
type Axes = (
    Vec<String>,
    Vec<Option<String>>,
    Vec<Option<Scheme>>,
    Vec<Option<u64>>,
);

impl SweepFile {
    pub fn load(path: &Path) -> Result<SweepFile, GridError> {
        let text = std::fs::read_to_string(path).map_err(|e| GridError::File {
            path: path.to_path_buf(),
            detail: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<SweepFile, GridError> {
        let f: SweepFile = toml::from_str(text).map_err(|e| GridError::File {
            path: path.to_path_buf(),
            detail: e.to_string().trim().to_owned(),
        })?;
        f.validate().map_err(|detail| GridError::File {
            path: path.to_path_buf(),
            detail,
        })?;
        Ok(f)
    }

    /// Checks what every cell inherits: the name is a plain slug (it names the output
    /// directory under `runs/` and the Slurm job), no string holds a control character (they
    /// end up in command lines, file names and scripts), episode counts are in
    /// 1 ..= [`crate::eval::MAX_EPISODES`], and published numbers are finite.
    fn validate(&self) -> Result<(), String> {
        let s = &self.sweep;
        check_slug("sweep.name", &s.name)?;
        if s.eval_nets.is_empty() {
            return Err("sweep.eval_nets is empty".into());
        }
        check_episodes("sweep.episodes", s.episodes)?;
        let out = s.out.as_ref().map(|o| o.to_string_lossy().into_owned());
        no_control("sweep.out", out.iter())?;
        no_control("sweep.train_net", [&s.train_net])?;
        no_control("sweep.eval_nets", &s.eval_nets)?;
        no_control("sweep.args", &s.args)?;
        no_control("llms", self.llms.keys().chain(self.llms.values()))?;
        for (i, g) in self.group.iter().enumerate() {
            let at = |f: &str| format!("group {} ({}): {f}", i + 1, g.family.name());
            if let Some(e) = g.episodes {
                check_episodes(&at("episodes"), e)?;
            }
            if g.eval_nets.as_ref().is_some_and(Vec::is_empty) {
                return Err(at("eval_nets is empty"));
            }
            no_control(&at("agents"), &g.agents)?;
            no_control(&at("llms"), &g.llms)?;
            no_control(&at("eval_nets"), g.eval_nets.iter().flatten())?;
            no_control(&at("train_net"), g.train_net.iter())?;
            no_control(&at("args"), &g.args)?;
        }
        let traffic_flags = [
            "--demand-scale",
            "--truck-share",
            "--sigma",
            "--speed-spread",
        ];
        let all_args = s.args.iter().chain(self.group.iter().flat_map(|g| &g.args));
        if let Some(f) = all_args.filter(|_| !self.traffic.is_empty()).find(|a| {
            traffic_flags
                .iter()
                .any(|t| a.split('=').next() == Some(*t))
        }) {
            return Err(format!(
                "args: {f} and [[traffic]] levels both set the traffic; put it in the levels"
            ));
        }
        let mut names = BTreeSet::new();
        for (i, t) in self.traffic.iter().enumerate() {
            let at = format!("traffic level {} ({:?})", i + 1, t.name);
            check_slug(&format!("{at}: name"), &t.name)?;
            if !names.insert(&t.name) {
                return Err(format!("{at}: the name appears twice"));
            }
            t.traffic()
                .validate()
                .map_err(|(field, detail)| format!("{at}: {}: {detail}", &field[8..]))?;
        }
        for (i, p) in self.paper.iter().enumerate() {
            let at = format!("paper entry {}", i + 1);
            no_control(&format!("{at}: net"), [&p.net])?;
            no_control(&format!("{at}: llm"), p.llm.iter())?;
            if let Some(x) = [p.sr, p.lc, p.speed].into_iter().find(|x| !x.is_finite()) {
                return Err(format!("{at}: {x} is not a finite number"));
            }
        }
        Ok(())
    }

    /// Replaces the URL of every LLM spec (`--llm-url`), keeping the model.
    pub fn set_llm_url(&mut self, url: &str) {
        let url = url.trim_end_matches('/');
        let relabel: BTreeMap<String, String> = std::mem::take(&mut self.llms)
            .into_iter()
            .map(|(k, v)| (with_url(&k, url), v))
            .collect();
        self.llms = relabel;
        for g in &mut self.group {
            for l in &mut g.llms {
                *l = with_url(l, url);
            }
        }
        for p in &mut self.paper {
            if let Some(l) = &mut p.llm {
                if l.contains(':') {
                    *l = with_url(l, url);
                }
            }
        }
    }

    /// Every cell of the grid, sorted by name.
    pub fn cells(&self, path: &Path) -> Result<Vec<Cell>, GridError> {
        let mut cells: Vec<(usize, Cell)> = Vec::new();
        for (gi, g) in self.group.iter().enumerate() {
            let group = gi + 1;
            let bad = |detail: &str| GridError::Group {
                path: path.to_path_buf(),
                group,
                family: g.family.name().into(),
                detail: detail.to_owned(),
            };
            if !g.models.is_empty() {
                for c in self.model_cells(g).map_err(|d| bad(&d))? {
                    cells.push((group, c));
                }
                continue;
            }
            if g.trained_on.is_some() {
                return Err(bad(
                    "trained_on describes models = [...]; this group has none",
                ));
            }
            let seeds = g.seeds.clone().unwrap_or_else(|| self.sweep.seeds.clone());
            if seeds.is_empty() {
                return Err(bad("no seeds"));
            }
            let (agents, llms, schemes, steps) = axes(g, &bad)?;
            for agent in &agents {
                for llm in &llms {
                    for scheme in &schemes {
                        for st in &steps {
                            for &seed in &seeds {
                                cells.push((
                                    group,
                                    self.cell(g, agent, llm.as_deref(), *scheme, *st, seed),
                                ));
                            }
                        }
                    }
                }
            }
        }
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for (g, c) in &cells {
            if let Some(first) = seen.insert(c.name.clone(), *g) {
                return Err(GridError::Duplicate {
                    path: path.to_path_buf(),
                    name: c.name.clone(),
                    first,
                    second: *g,
                });
            }
        }
        let mut out: Vec<Cell> = cells.into_iter().map(|(_, c)| c).collect();
        out.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(out)
    }

    fn cell(
        &self,
        g: &Group,
        agent: &str,
        llm: Option<&str>,
        scheme: Option<Scheme>,
        steps: Option<u64>,
        seed: u64,
    ) -> Cell {
        let s = &self.sweep;
        let label = llm.map(|l| llm_label(self, l));
        let mut parts: Vec<String> = vec![g.family.name().into()];
        if g.family == Family::Baseline {
            parts.push(agent.to_owned());
        }
        if let Some(l) = &label {
            parts.push(slug(l));
        }
        if let Some(sc) = scheme {
            parts.push(format!("{sc:?}").to_lowercase());
        }
        if let (Some(t), Some(_)) = (&g.train_net, steps) {
            parts.push(slug(t));
        }
        if let Some(n) = steps {
            parts.push(steps_label(n));
        }
        parts.push(format!("s{seed}"));
        let eval_nets = g.eval_nets.clone().unwrap_or_else(|| s.eval_nets.clone());
        let mut paper = BTreeMap::new();
        for p in &self.paper {
            let llm_ok = match (&p.llm, llm, &label) {
                (None, _, _) => true,
                (Some(want), Some(spec), Some(lab)) => want == spec || want == lab,
                _ => false,
            };
            if p.family == g.family
                && llm_ok
                && p.scheme.is_none_or(|x| Some(x) == scheme)
                && p.steps.is_none_or(|x| Some(x) == steps)
                && eval_nets.contains(&p.net)
            {
                paper.insert(
                    p.net.clone(),
                    PaperValue {
                        sr: p.sr,
                        lc: p.lc,
                        speed: p.speed,
                    },
                );
            }
        }
        let mut args = s.args.clone();
        args.extend(g.args.iter().cloned());
        Cell {
            name: parts.join("-"),
            family: g.family,
            agent: agent.to_owned(),
            llm: llm.map(str::to_owned),
            llm_label: label,
            scheme,
            train_steps: steps,
            train_net: steps.map(|_| g.train_net.clone().unwrap_or_else(|| s.train_net.clone())),
            seed,
            eval_nets,
            episodes: g.episodes.unwrap_or(s.episodes),
            args,
            paper,
            model: None,
            traffic: self.traffic.clone(),
        }
    }

    /// The cells of a group of trained `models`: one per model, evaluated with `--model`.
    fn model_cells(&self, g: &Group) -> Result<Vec<Cell>, String> {
        if g.family == Family::Baseline || g.family == Family::Llm || !g.agents.is_empty() {
            return Err("models = [...] are rl or hybrid DQN checkpoints (no agents)".into());
        }
        for (what, n) in [
            ("steps", g.steps.len()),
            ("llms", g.llms.len()),
            ("schemes", g.schemes.len()),
        ] {
            if n > 1 {
                return Err(format!("{what} describes the models: at most one value"));
            }
        }
        let seeds: Vec<u64> = match &g.seeds {
            Some(s) if s.len() != g.models.len() => {
                return Err(format!(
                    "{} seeds for {} models: give one seed per model, or none",
                    s.len(),
                    g.models.len()
                ))
            }
            Some(s) => s.clone(),
            None => (0..g.models.len() as u64).collect(),
        };
        let models = g.models.iter().map(|m| m.to_string_lossy().into_owned());
        no_control("models", &models.collect::<Vec<_>>())?;
        let mut out = Vec::new();
        for (model, seed) in g.models.iter().zip(seeds) {
            let llm = g.llms.first().map(String::as_str);
            let mut c = self.cell(
                g,
                "rl",
                llm,
                g.schemes.first().copied(),
                g.steps.first().copied(),
                seed,
            );
            let stem = model
                .file_name()
                .map_or("model".into(), |n| slug(&n.to_string_lossy()));
            let (rest, seed_part) = c.name.rsplit_once('-').unwrap_or((&c.name, ""));
            c.name = format!("{rest}-{stem}-{seed_part}");
            c.train_net = Some(
                g.trained_on
                    .clone()
                    .unwrap_or_else(|| self.sweep.train_net.clone()),
            );
            c.model = Some(model.clone());
            out.push(c);
        }
        Ok(out)
    }
}

/// The lists group `g` is crossed over, as its family takes them; `bad` makes the error for
/// a list it lacks or should not have.
fn axes(g: &Group, bad: &dyn Fn(&str) -> GridError) -> Result<Axes, GridError> {
    let axes: Axes = match g.family {
        Family::Rl => {
            if !g.llms.is_empty() || !g.schemes.is_empty() || !g.agents.is_empty() {
                return Err(bad("rl groups take steps only (no llms, schemes, agents)"));
            }
            (
                vec!["rl".into()],
                vec![None],
                vec![None],
                opt_steps(&g.steps).ok_or_else(|| bad("rl needs steps = [...], each >= 1"))?,
            )
        }
        Family::Llm => {
            if g.llms.is_empty() {
                return Err(bad("llm needs llms = [...]"));
            }
            if !g.schemes.is_empty() || !g.steps.is_empty() || !g.agents.is_empty() {
                return Err(bad("llm groups take llms only (no schemes, steps, agents)"));
            }
            (
                vec!["llm".into()],
                g.llms.iter().cloned().map(Some).collect(),
                vec![None],
                vec![None],
            )
        }
        Family::Hybrid => {
            if g.llms.is_empty() || g.schemes.is_empty() {
                return Err(bad("hybrid needs llms = [...] and schemes = [...]"));
            }
            if !g.agents.is_empty() {
                return Err(bad("hybrid groups take no agents"));
            }
            (
                vec!["shaped".into()],
                g.llms.iter().cloned().map(Some).collect(),
                g.schemes.iter().copied().map(Some).collect(),
                opt_steps(&g.steps).ok_or_else(|| bad("hybrid needs steps = [...], each >= 1"))?,
            )
        }
        Family::Baseline => {
            if g.agents.is_empty() {
                return Err(bad(
                    "baseline needs agents = [\"idle\", \"random\", \"sumo\"]",
                ));
            }
            if let Some(a) = g
                .agents
                .iter()
                .find(|a| !BASELINE_AGENTS.contains(&a.as_str()))
            {
                return Err(bad(&format!(
                    "unknown baseline agent {a:?} (idle, random or sumo)"
                )));
            }
            if !g.llms.is_empty() || !g.schemes.is_empty() || !g.steps.is_empty() {
                return Err(bad("baseline groups take agents only"));
            }
            (g.agents.clone(), vec![None], vec![None], vec![None])
        }
    };
    Ok(axes)
}

fn opt_steps(steps: &[u64]) -> Option<Vec<Option<u64>>> {
    if steps.is_empty() || steps.contains(&0) {
        return None;
    }
    let unique: BTreeSet<u64> = steps.iter().copied().collect();
    Some(unique.into_iter().map(Some).collect())
}

fn with_url(spec: &str, url: &str) -> String {
    let Some((backend, rest)) = spec.split_once(':') else {
        return spec.to_owned();
    };
    let model = rest.rsplit_once('@').map_or(rest, |(m, _)| m);
    format!("{backend}:{model}@{url}")
}

/// Shard `k` of `n` (1-based): every n-th cell of the sorted grid, so shards are disjoint
/// and together cover it.
pub fn shard(cells: Vec<Cell>, k: usize, n: usize) -> Vec<Cell> {
    cells
        .into_iter()
        .enumerate()
        .filter(|(i, _)| i % n == k - 1)
        .map(|(_, c)| c)
        .collect()
}

/// Parses `K/N` with 1 <= K <= N.
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("--shard {s:?}: expected K/N with 1 <= K <= N, e.g. 2/4");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
[sweep]
name = "t"
train_net = "highway-fast"
eval_nets = ["highway", "merge"]
"#;

    fn cells(extra: &str) -> Result<Vec<Cell>, GridError> {
        let p = Path::new("t.toml");
        SweepFile::parse(&format!("{BASE}{extra}"), p)?.cells(p)
    }

    #[test]
    fn expansion_counts_and_names() {
        let c = cells(
            r#"
[llms]
"ollama:qwen3:14b" = "Qwen3-14B"
[[group]]
family = "rl"
steps = [20000, 50000]
seeds = [1, 2]
[[group]]
family = "hybrid"
llms = ["ollama:qwen3:14b", "ollama:gemma3:12b"]
schemes = ["dense", "centered"]
steps = [20000]
[[group]]
family = "baseline"
agents = ["idle"]
[[paper]]
family = "rl"
steps = 20000
net = "highway"
sr = 63
lc = 9.01
speed = 0.83
"#,
        )
        .unwrap();
        assert_eq!(c.len(), 4 + 4 + 1);
        let names: Vec<&str> = c.iter().map(|c| c.name.as_str()).collect();
        assert!(names.contains(&"rl-20k-s1"), "{names:?}");
        assert!(
            names.contains(&"hybrid-qwen3-14b-dense-20k-s42"),
            "{names:?}"
        );
        assert!(
            names.contains(&"hybrid-gemma3_12b-centered-20k-s42"),
            "{names:?}"
        );
        assert!(names.contains(&"baseline-idle-s42"), "{names:?}");
        let rl = c.iter().find(|c| c.name == "rl-20k-s1").unwrap();
        assert_eq!(rl.paper["highway"].sr, 63.0);
        assert!(!rl.paper.contains_key("merge"));
        let rl50 = c.iter().find(|c| c.name == "rl-50k-s1").unwrap();
        assert!(rl50.paper.is_empty());
        assert_eq!(rl.train_net.as_deref(), Some("highway-fast"));
        let idle = c.iter().find(|c| c.agent == "idle").unwrap();
        assert!(!idle.trains());
    }

    #[test]
    fn duplicates_and_unknown_keys_are_rejected() {
        let e = cells(
            "[[group]]\nfamily = \"rl\"\nsteps = [100]\n[[group]]\nfamily = \"rl\"\nsteps = [100]\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("rl-100-s42") && e.contains("twice"), "{e}");
        let e = cells("[[group]]\nfamily = \"rl\"\nstep = [100]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("step"), "{e}");
        let e = cells("[[group]]\nfamily = \"hybrid\"\nllms = [\"ollama:x\"]\nsteps = [1]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("group 1") && e.contains("schemes"), "{e}");
        let e = cells("[[group]]\nfamily = \"baseline\"\nagents = [\"fast\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"fast\""), "{e}");
    }

    #[test]
    fn names_are_slugs_and_strings_hold_no_control_characters() {
        let p = Path::new("t.toml");
        let rl = "[[group]]\nfamily = \"rl\"\nsteps = [100]\n";
        for name in ["../../x", "a/b", "..", ".", "", "a\\nb", "x y"] {
            let text = format!("{}{rl}", BASE.replace("\"t\"", &format!("\"{name}\"")));
            let e = SweepFile::parse(&text, p).unwrap_err().to_string();
            assert!(e.contains("sweep.name"), "{name:?}: {e}");
        }
        let e = SweepFile::parse(&format!("{BASE}args = [\"--quiet\\n--x\"]\n{rl}"), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sweep.args") && e.contains("control"), "{e}");
        let e = SweepFile::parse(&format!("{BASE}{rl}llms = [\"ollama:a\\rb\"]\n"), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("group 1 (rl): llms"), "{e}");
        let e = SweepFile::parse(&format!("{BASE}episodes = 0\n{rl}"), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sweep.episodes = 0"), "{e}");
        SweepFile::parse(
            &format!("{}{rl}", BASE.replace("\"t\"", "\"paper-v1.2_b\"")),
            p,
        )
        .unwrap();
    }

    #[test]
    fn shards_are_disjoint_and_cover_the_grid() {
        let c = cells("[[group]]\nfamily = \"rl\"\nsteps = [1, 2, 3, 4, 5]\n").unwrap();
        let mut all: Vec<String> = Vec::new();
        for k in 1..=3 {
            all.extend(shard(c.clone(), k, 3).into_iter().map(|c| c.name));
        }
        all.sort();
        let mut want: Vec<String> = c.iter().map(|c| c.name.clone()).collect();
        want.sort();
        assert_eq!(all, want);
        assert_eq!(parse_shard("2/4"), Ok((2, 4)));
        for bad in ["0/4", "5/4", "x", "1/0"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn llm_url_override_keeps_models_and_labels() {
        let p = Path::new("t.toml");
        let mut f = SweepFile::parse(
            &format!(
                "{BASE}[llms]\n\"openai:m@http://a:1\" = \"M\"\n[[group]]\nfamily = \"llm\"\nllms = [\"openai:m@http://a:1\"]\n"
            ),
            p,
        )
        .unwrap();
        f.set_llm_url("http://b:2/");
        let c = f.cells(p).unwrap();
        assert_eq!(c[0].llm.as_deref(), Some("openai:m@http://b:2"));
        assert_eq!(c[0].llm_label.as_deref(), Some("M"));
    }

    #[test]
    fn models_and_traffic_levels() {
        let c = cells(
            r#"
[[traffic]]
name = "0.5x"
demand_scale = 0.5
[[traffic]]
name = "trucks"
truck_share = 0.4
[[group]]
family = "hybrid"
llms = ["Qwen3-14B"]
schemes = ["dense"]
steps = [20000]
trained_on = "highway-fast (authors)"
models = ["m/q0", "m/q1"]
"#,
        )
        .unwrap();
        assert_eq!(c.len(), 2);
        let q = &c[0];
        assert_eq!(q.name, "hybrid-qwen3-14b-dense-20k-q0-s0");
        assert!(!q.trains() && q.model.is_some());
        assert_eq!(q.train_net.as_deref(), Some("highway-fast (authors)"));
        let dirs: Vec<String> = q.evals().into_iter().map(|e| e.2).collect();
        assert_eq!(
            dirs,
            [
                "highway@0.5x",
                "highway@trucks",
                "merge@0.5x",
                "merge@trucks"
            ]
        );
        assert_eq!(q.traffic[1].args(), ["--truck-share", "0.4"]);

        for (extra, want) in [
            ("[[traffic]]\nname = \"a b\"\n", "name"),
            ("[[traffic]]\nname = \"x\"\nsigma = 2.0\n", "sigma"),
            (
                "[[traffic]]\nname = \"x\"\n[[traffic]]\nname = \"x\"\n",
                "twice",
            ),
            ("[[traffic]]\nname = \"x\"\nscale = 2.0\n", "scale"),
            (
                "[[traffic]]\nname = \"x\"\n[[group]]\nfamily = \"rl\"\nsteps = [1]\nargs = [\"--sigma\", \"0.1\"]\n",
                "--sigma and [[traffic]]",
            ),
            (
                "[[group]]\nfamily = \"rl\"\nmodels = [\"a\"]\nseeds = [1, 2]\n",
                "one seed per model",
            ),
            (
                "[[group]]\nfamily = \"rl\"\nsteps = [1, 2]\nmodels = [\"a\"]\n",
                "at most one",
            ),
            (
                "[[group]]\nfamily = \"rl\"\nsteps = [1]\ntrained_on = \"x\"\n",
                "trained_on",
            ),
        ] {
            let e = cells(extra).unwrap_err().to_string();
            assert!(e.contains(want), "{extra}: {e}");
        }
    }
}
