//! The malformed-input corpus: flags, TOML settings, `.sumocfg` and ego files, checkpoints,
//! sweep files and sweep result directories that are wrong in one way each. The real binary
//! runs on every case and must refuse it: a non-zero exit, an error naming the culprit (the
//! flag, field, file or value), and no panic or abort. Almost every case fails before SUMO
//! starts; the checkpoint cases stop when the checkpoint is read, before a simulation.

// A test here is one table of cases or one scripted scene list, read top to bottom.
#![allow(clippy::too_many_lines)]

use crate::common;

use std::fs;
use std::path::{Path, PathBuf};

use sumo_llm_rl::agent::dqn::{Dqn, DqnConfig};
use sumo_llm_rl::agent::train::{save_checkpoint, CheckpointMeta};
use sumo_llm_rl::env::ObsMode;

/// One malformed input: the command line that feeds it, and a text the error must contain.
struct Case {
    name: &'static str,
    args: Vec<String>,
    culprit: String,
}

/// What stderr must never hold: a panic, a backtrace hint, an allocation abort.
const FORBIDDEN: [&str; 4] = [
    "panicked",
    "RUST_BACKTRACE",
    "abort",
    "memory allocation of",
];

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(std::string::ToString::to_string).collect()
}

/// The temporary directory the crafted files live in, and where every run writes.
struct Fixture {
    dir: tempfile::TempDir,
}

impl Fixture {
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn write(&self, name: &str, text: &str) -> String {
        let p = self.path(name);
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(&p, text).unwrap();
        p.display().to_string()
    }

    fn out(&self) -> String {
        self.path("out").display().to_string()
    }
}

/// `train` on highway-fast with `extra` flags (these cases fail before SUMO is needed).
fn train_with(fx: &Fixture, extra: &[&str]) -> Vec<String> {
    let mut a = strings(&[
        "train",
        "--net",
        "highway-fast",
        "--steps",
        "10",
        "-q",
        "--out",
    ]);
    a.push(fx.out());
    a.extend(strings(extra));
    a
}

/// `train` on highway-fast with `--envs envs`, 8 steps (a multiple of 2 and 4) and `extra`.
fn vector_train_with(fx: &Fixture, envs: &str, extra: &[&str]) -> Vec<String> {
    let mut a = strings(&["train", "--net", "highway-fast", "--steps", "8", "-q"]);
    a.extend(strings(&["--envs", envs, "--out"]));
    a.push(fx.out());
    a.extend(strings(extra));
    a
}

/// `eval --agent idle` on `net` with `extra` flags.
fn eval_with(fx: &Fixture, net: &str, extra: &[&str]) -> Vec<String> {
    let mut a = strings(&["eval", "--agent", "idle", "--net", net, "-q", "--out"]);
    a.push(fx.out());
    a.extend(strings(extra));
    a
}

fn case(name: &'static str, args: Vec<String>, culprit: &str) -> Case {
    Case {
        name,
        args,
        culprit: culprit.to_owned(),
    }
}

fn flag_cases(fx: &Fixture) -> Vec<Case> {
    let forty_layers = format!("hidden=[{}]", vec!["1"; 40].join(","));
    vec![
        case(
            "seed past a TOML integer",
            train_with(fx, &["--seed", "9223372036854775808"]),
            "--seed 9223372036854775808: expected 0 ..= 9223372036854775807",
        ),
        case(
            "DQN seed past a TOML integer",
            train_with(fx, &["--dqn", "seed=9223372036854775808"]),
            "seed",
        ),
        case(
            "episodes 0",
            eval_with(fx, "highway-fast", &["--episodes", "0"]),
            "--episodes",
        ),
        case(
            "episodes huge",
            eval_with(fx, "highway-fast", &["--episodes", "100000000000000000"]),
            "--episodes",
        ),
        case(
            "episodes not a number",
            eval_with(fx, "highway-fast", &["--episodes", "many"]),
            "--episodes",
        ),
        case(
            "llm timeout negative",
            eval_with(fx, "highway-fast", &["--llm-timeout=-1"]),
            "--llm-timeout",
        ),
        case(
            "llm timeout NaN",
            eval_with(fx, "highway-fast", &["--llm-timeout", "NaN"]),
            "--llm-timeout",
        ),
        case(
            "llm timeout infinite",
            eval_with(fx, "highway-fast", &["--llm-timeout", "inf"]),
            "--llm-timeout",
        ),
        case(
            "llm timeout past Duration",
            eval_with(fx, "highway-fast", &["--llm-timeout", "1e300"]),
            "--llm-timeout",
        ),
        case(
            "llm requests in flight huge",
            eval_with(fx, "highway-fast", &["--llm-in-flight", "1000000000000"]),
            "--llm-in-flight",
        ),
        case(
            "llm retries huge",
            eval_with(fx, "highway-fast", &["--llm-retries", "4000000000"]),
            "--llm-retries",
        ),
        case(
            "checkpoint every negative",
            train_with(fx, &["--checkpoint-every=-5"]),
            "--checkpoint-every",
        ),
        case("steps 0", train_with(fx, &["--steps", "0"]), "--steps"),
        case(
            "unknown net",
            eval_with(fx, "no-such-net", &[]),
            "no-such-net",
        ),
        case(
            "dqn hidden [0]",
            train_with(fx, &["--dqn", "hidden=[0]"]),
            "hidden",
        ),
        case(
            "dqn hidden 40 layers",
            train_with(fx, &["--dqn", &forty_layers]),
            "hidden",
        ),
        case(
            "dqn hidden wrong type",
            train_with(fx, &["--dqn", "hidden=\"big\""]),
            "hidden",
        ),
        case(
            "dqn buffer too big for memory",
            train_with(fx, &["--dqn", "buffer_size=100000000000000"]),
            "buffer_size",
        ),
        case(
            "dqn train_freq that wraps with --envs 4",
            vector_train_with(fx, "4", &["--dqn", "train_freq=4611686018427387904"]),
            "train_freq",
        ),
        case(
            "checkpoint interval that wraps with --envs 2",
            vector_train_with(fx, "2", &["--checkpoint-every", "18446744073709551615"]),
            "--checkpoint-every",
        ),
        case(
            "dqn buffer 0",
            train_with(fx, &["--dqn", "buffer_size=0"]),
            "buffer_size",
        ),
        case(
            "dqn batch 0",
            train_with(fx, &["--dqn", "batch_size=0"]),
            "batch_size",
        ),
        case(
            "dqn batch over buffer",
            train_with(fx, &["--dqn", "batch_size=100", "--dqn", "buffer_size=10"]),
            "batch_size",
        ),
        case(
            "dqn learning rate NaN",
            train_with(fx, &["--dqn", "learning_rate=nan"]),
            "learning_rate",
        ),
        case(
            "dqn learning rate 0",
            train_with(fx, &["--dqn", "learning_rate=0.0"]),
            "learning_rate",
        ),
        case(
            "dqn gamma 1.5",
            train_with(fx, &["--dqn", "gamma=1.5"]),
            "gamma",
        ),
        case(
            "dqn exploration fraction negative",
            train_with(fx, &["--dqn", "exploration_fraction=-0.1"]),
            "exploration_fraction",
        ),
        case(
            "dqn final eps 2",
            train_with(fx, &["--dqn", "exploration_final_eps=2.0"]),
            "exploration_final_eps",
        ),
        case(
            "dqn train freq 0",
            train_with(fx, &["--dqn", "train_freq=0"]),
            "train_freq",
        ),
        case(
            "dqn gradient steps 0",
            train_with(fx, &["--dqn", "gradient_steps=0"]),
            "gradient_steps",
        ),
        case(
            "dqn target update 0",
            train_with(fx, &["--dqn", "target_update_interval=0"]),
            "target_update_interval",
        ),
        case(
            "dqn huber delta inf",
            train_with(fx, &["--dqn", "huber_delta=inf"]),
            "huber_delta",
        ),
        case(
            "dqn adam eps 0",
            train_with(fx, &["--dqn", "adam_eps=0.0"]),
            "adam_eps",
        ),
        case(
            "dqn max grad norm -1",
            train_with(fx, &["--dqn", "max_grad_norm=-1.0"]),
            "max_grad_norm",
        ),
        case(
            "dqn unknown key",
            train_with(fx, &["--dqn", "hiden=[4]"]),
            "hiden",
        ),
        case(
            "dqn no equals sign",
            train_with(fx, &["--dqn", "gamma"]),
            "--dqn",
        ),
        case(
            "dqn negative integer",
            train_with(fx, &["--dqn", "learning_starts=-5"]),
            "learning_starts",
        ),
    ]
}

fn toml_cases(fx: &Fixture) -> Vec<Case> {
    let env = |name: &'static str, file: &str, text: &str, culprit: &str| {
        let p = fx.write(file, text);
        case(
            name,
            eval_with(fx, "highway-fast", &["--env-config", &p]),
            culprit,
        )
    };
    let dqn = fx.write("dqn-bad.toml", "gamma = [0.9]\n");
    let dqn_syntax = fx.write("dqn-syntax.toml", "gamma = = 1\n");
    vec![
        env(
            "env horizon negative",
            "e1.toml",
            "[observation]\nhorizon_s = -1.0\n",
            "observation.horizon_s",
        ),
        env(
            "env no target speeds",
            "e2.toml",
            "[actions]\ntarget_speeds = []\n",
            "actions.target_speeds",
        ),
        env(
            "env infinite target speed",
            "e3.toml",
            "[actions]\ntarget_speeds = [20.0, inf]\n",
            "actions.target_speeds",
        ),
        env(
            "env collision NaN",
            "e4.toml",
            "[reward]\ncollision = nan\n",
            "reward.collision",
        ),
        env(
            "env normalisation divides by zero",
            "e5.toml",
            "[reward]\ncollision = 0.5\nright_lane = 0.1\nhigh_speed = 0.4\n",
            "reward.collision",
        ),
        env(
            "env merge weight NaN",
            "e6.toml",
            "[merge_reward]\nmerging_speed = nan\n",
            "merge_reward.merging_speed",
        ),
        env(
            "env speed mode not a mode",
            "e7.toml",
            "[ego]\nspeed_mode = 999\n",
            "ego.speed_mode",
        ),
        env(
            "env insert attempts 0",
            "e8.toml",
            "[ego]\ninsert_attempts = 0\n",
            "ego.insert_attempts",
        ),
        env(
            "env context range infinite",
            "e9.toml",
            "[observation]\ncontext_range_m = inf\n",
            "observation.context_range_m",
        ),
        env(
            "env unknown field",
            "e10.toml",
            "[reward]\nhigh_sped = 1.0\n",
            "high_sped",
        ),
        env("env not TOML", "e11.toml", "[observation\n", "e11.toml"),
        env(
            "env merge stuck 0",
            "e12.toml",
            "[ego]\nmerge_stuck_s = 0.0\n",
            "ego.merge_stuck_s",
        ),
        case(
            "env file missing",
            eval_with(
                fx,
                "highway-fast",
                &["--env-config", &fx.path("nope.toml").display().to_string()],
            ),
            "nope.toml",
        ),
        case(
            "dqn file wrong type",
            train_with(fx, &["--dqn-config", &dqn]),
            "gamma",
        ),
        case(
            "dqn file not TOML",
            train_with(fx, &["--dqn-config", &dqn_syntax]),
            "dqn-syntax.toml",
        ),
    ]
}

/// A scenario in the fixture: `<name>.sumocfg` (over the shipped highway-fast network) and
/// its ego file; `cfg` and `ego` replace the good ones where given.
fn scenario_case(
    fx: &Fixture,
    name: &'static str,
    cfg: Option<&str>,
    ego: Option<&str>,
    culprit: &str,
) -> Case {
    let nets = common::root().join("sumo_nets");
    let stem = name.replace(' ', "-");
    let good_cfg = format!(
        "<configuration><input><net-file value=\"{}\"/><route-files value=\"{}\"/></input></configuration>",
        nets.join("highway-fast.net.xml").display(),
        nets.join("highway-fast.rou.xml").display()
    );
    let good_ego = fs::read_to_string(nets.join("highway-fast.ego.toml")).unwrap();
    let cfg_path = fx.write(&format!("nets/{stem}.sumocfg"), cfg.unwrap_or(&good_cfg));
    if ego != Some("") {
        fx.write(&format!("nets/{stem}.ego.toml"), ego.unwrap_or(&good_ego));
    }
    case(name, eval_with(fx, &cfg_path, &[]), culprit)
}

fn scenario_cases(fx: &Fixture) -> Vec<Case> {
    let good_ego =
        fs::read_to_string(common::root().join("sumo_nets/highway-fast.ego.toml")).unwrap();
    let ego = |from: &str, to: &str| {
        assert!(good_ego.contains(from), "{from}");
        good_ego.replace(from, to)
    };
    let net = common::root().join("sumo_nets/highway-fast.net.xml");
    let with_step = |v: &str| {
        format!(
            "<configuration><input><net-file value=\"{}\"/></input><time><step-length value=\"{v}\"/></time></configuration>",
            net.display()
        )
    };
    let (step0, step_tiny) = (with_step("0"), with_step("1e-300"));
    let ego_duration = ego("duration_s = 30.0", "duration_s = 1e300");
    let ego_warmup = ego("warmup_s = 120.0", "warmup_s = nan");
    let ego_lane = ego("depart_lane = 1", "depart_lane = 99");
    let ego_route = ego("route = [\"e_main\", \"e_out\"]", "route = [\"e_nowhere\"]");
    let ego_speed = ego("depart_speed = 25.0", "depart_speed = inf");
    vec![
        scenario_case(
            fx,
            "sumocfg not XML",
            Some("<configuration><input>"),
            None,
            "sumocfg-not-XML.sumocfg",
        ),
        scenario_case(
            fx,
            "sumocfg no net file",
            Some("<configuration/>"),
            None,
            "net-file",
        ),
        scenario_case(
            fx,
            "sumocfg step length 0",
            Some(&step0),
            None,
            "step-length",
        ),
        scenario_case(
            fx,
            "sumocfg step length tiny",
            Some(&step_tiny),
            None,
            "step-length",
        ),
        scenario_case(
            fx,
            "sumocfg net missing",
            Some(
                "<configuration><input><net-file value=\"gone.net.xml\"/></input></configuration>",
            ),
            None,
            "gone.net.xml",
        ),
        scenario_case(
            fx,
            "ego duration huge",
            None,
            Some(&ego_duration),
            "episode.duration_s",
        ),
        scenario_case(
            fx,
            "ego warmup NaN",
            None,
            Some(&ego_warmup),
            "episode.warmup_s",
        ),
        scenario_case(
            fx,
            "ego lane out of range",
            None,
            Some(&ego_lane),
            "depart_lane",
        ),
        scenario_case(fx, "ego unknown edge", None, Some(&ego_route), "e_nowhere"),
        scenario_case(
            fx,
            "ego speed infinite",
            None,
            Some(&ego_speed),
            "depart_speed",
        ),
        scenario_case(fx, "ego file missing", None, Some(""), "ego.toml"),
        scenario_case(
            fx,
            "ego not TOML",
            None,
            Some("[ego"),
            "ego-not-TOML.ego.toml",
        ),
    ]
}

/// A checkpoint directory `name` holding a small network's weights and a `model.json`
/// edited by `meta` (a JSON text replacement, or the whole text when `from` is empty).
fn checkpoint(fx: &Fixture, name: &str) -> PathBuf {
    let dir = fx.path(name);
    let cfg = DqnConfig {
        hidden: vec![8],
        buffer_size: 100,
        ..DqnConfig::default()
    };
    let dqn = Dqn::new(cfg.clone()).unwrap();
    let meta = CheckpointMeta {
        steps: 10,
        total_steps: 10,
        episodes: 1,
        ..CheckpointMeta::new(cfg, ObsMode::Paper, "highway-fast".into())
    };
    save_checkpoint(&dir, &dqn, &meta).unwrap();
    dir
}

fn edit(path: &Path, from: &str, to: &str) {
    let text = fs::read_to_string(path).unwrap();
    assert!(text.contains(from), "{from:?} not in {text}");
    fs::write(path, text.replacen(from, to, 1)).unwrap();
}

fn model_case(fx: &Fixture, name: &'static str, dir: &Path, culprit: &str) -> Case {
    let mut a = strings(&[
        "eval",
        "--net",
        "highway-fast",
        "--episodes",
        "1",
        "-q",
        "--sumo-home",
    ]);
    a.push(common::pinned_home().display().to_string());
    a.extend([
        "--model".into(),
        dir.display().to_string(),
        "--out".into(),
        fx.out(),
    ]);
    a.extend(strings(&["--obs-mode", "paper"]));
    case(name, a, culprit)
}

fn checkpoint_cases(fx: &Fixture) -> Vec<Case> {
    let mut cases = Vec::new();
    let mut add = |name: &'static str, culprit: &str, spoil: &dyn Fn(&Path)| {
        let dir = checkpoint(fx, &format!("ckpt/{}", name.replace(' ', "-")));
        spoil(&dir);
        cases.push(model_case(fx, name, &dir, culprit));
    };
    let weights = |d: &Path| d.join("model.safetensors");
    let meta = |d: &Path| d.join("model.json");
    add("truncated safetensors", "model.safetensors", &|d| {
        let bytes = fs::read(weights(d)).unwrap();
        fs::write(weights(d), &bytes[..bytes.len() / 2]).unwrap();
    });
    add(
        "safetensors header length huge",
        "model.safetensors",
        &|d| {
            fs::write(weights(d), u64::MAX.to_le_bytes()).unwrap();
        },
    );
    add("safetensors empty", "model.safetensors", &|d| {
        fs::write(weights(d), b"").unwrap();
    });
    add("safetensors missing", "model.safetensors", &|d| {
        fs::remove_file(weights(d)).unwrap();
    });
    add("wrong tensor shapes", "q.0.weight", &|d| {
        edit(
            &meta(d),
            "\"hidden\": [\n      8\n    ]",
            "\"hidden\": [16]",
        );
    });
    add("model.json hidden 0", "hidden", &|d| {
        edit(&meta(d), "\"hidden\": [\n      8\n    ]", "\"hidden\": [0]");
    });
    add("model.json buffer too big", "buffer_size", &|d| {
        edit(
            &meta(d),
            "\"buffer_size\": 100",
            "\"buffer_size\": 18446744073709551615",
        );
    });
    add("model.json number past f64", "model.json", &|d| {
        edit(&meta(d), "\"steps\": 10", "\"steps\": 1e400");
    });
    add("model.json wrong type", "model.json", &|d| {
        edit(&meta(d), "\"steps\": 10", "\"steps\": \"many\"");
    });
    add("model.json gamma out of range", "gamma", &|d| {
        edit(&meta(d), "\"gamma\": 0.98", "\"gamma\": 98.0");
    });
    add("model.json deeply nested", "model.json", &|d| {
        let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
        fs::write(meta(d), format!("{{\"format\": {deep}}}")).unwrap();
    });
    add("model.json not JSON", "model.json", &|d| {
        fs::write(meta(d), b"\xff\xfe{").unwrap();
    });
    add("model.json other format", "format 99", &|d| {
        edit(&meta(d), "\"format\": 1", "\"format\": 99");
    });
    cases
}

fn sweep_cases(fx: &Fixture) -> Vec<Case> {
    let base = "[sweep]\nname = \"t\"\ntrain_net = \"highway-fast\"\neval_nets = [\"highway\"]\n";
    let rl = "[[group]]\nfamily = \"rl\"\nsteps = [100]\n";
    let sweep = |name: &'static str, file: &str, text: String, culprit: &str| {
        let p = fx.write(file, &text);
        let a = vec![
            "sweep".into(),
            p,
            "--dry-run".into(),
            "--out".into(),
            fx.out(),
        ];
        case(name, a, culprit)
    };
    let with_args = |args: &str| format!("{base}args = {args}\n{rl}");
    vec![
        sweep(
            "sweep name escapes runs/",
            "s1.toml",
            format!("{}{rl}", base.replace("\"t\"", "\"../../x\"")),
            "sweep.name",
        ),
        sweep(
            "sweep name with newline",
            "s2.toml",
            format!("{}{rl}", base.replace("\"t\"", "\"a\\nb\"")),
            "sweep.name",
        ),
        sweep(
            "sweep episodes huge",
            "s3.toml",
            format!("{base}episodes = 9000000000000000000\n{rl}"),
            "sweep.episodes",
        ),
        sweep("sweep args negative timeout", "s4.toml", with_args("[\"--llm-timeout=-1\"]"), "--llm-timeout"),
        sweep("sweep args infinite timeout", "s5.toml", with_args("[\"--llm-timeout\", \"inf\"]"), "--llm-timeout"),
        sweep("sweep args NaN timeout", "s6.toml", with_args("[\"--llm-timeout=NaN\"]"), "--llm-timeout"),
        sweep("sweep args unknown flag", "s7.toml", with_args("[\"--bogus\"]"), "--bogus"),
        sweep(
            "sweep args repeating the runner's seed, a bad DQN value after it",
            "s7b.toml",
            with_args("[\"--seed\", \"7\", \"--dqn\", \"gamma=5\"]"),
            "--seed is set by the sweep runner",
        ),
        sweep(
            "sweep args with a bad DQN value",
            "s7c.toml",
            with_args("[\"--dqn\", \"gamma=5\"]"),
            "gamma",
        ),
        sweep(
            "sweep args with other eval nets",
            "s7d.toml",
            with_args("[\"--eval-nets\", \"merge\"]"),
            "--eval-nets is set by the sweep runner",
        ),
        sweep(
            "sweep args with --paper",
            "s7e.toml",
            with_args("[\"--paper\"]"),
            "--paper is set by the sweep runner",
        ),
        sweep("sweep args newline", "s8.toml", with_args("[\"--quiet\\n--x\"]"), "sweep.args"),
        sweep(
            "sweep args that only the training child refuses (--jobs)",
            "s8b.toml",
            with_args("[\"--jobs\", \"2\"]"),
            "as its training would run",
        ),
        sweep(
            "sweep args --envs that do not divide the steps",
            "s8c.toml",
            with_args("[\"--envs\", \"3\"]"),
            "a multiple of 3",
        ),
        sweep(
            "sweep group episodes 0",
            "s9.toml",
            format!("{base}{rl}episodes = 0\n"),
            "episodes",
        ),
        sweep(
            "sweep no eval nets",
            "s10.toml",
            format!("{}{rl}", base.replace("[\"highway\"]", "[]")),
            "eval_nets",
        ),
        sweep("sweep steps 0", "s11.toml", format!("{base}[[group]]\nfamily = \"rl\"\nsteps = [0]\n"), "steps"),
        sweep(
            "sweep paper number infinite",
            "s12.toml",
            format!("{base}{rl}[[paper]]\nfamily = \"rl\"\nnet = \"highway\"\nsr = inf\nlc = 1.0\nspeed = 1.0\n"),
            "paper entry 1",
        ),
        sweep(
            "sweep LLM labels that collide once slugged",
            "s14.toml",
            format!("{base}[[group]]\nfamily = \"llm\"\nllms = [\"ollama:a:b\", \"ollama:a_b\"]\n"),
            "appears twice",
        ),
        case(
            "sweep jobs 100000",
            vec!["sweep".into(), fx.write("s15.toml", &format!("{base}{rl}")), "--jobs".into(), "100000".into()],
            "--jobs 100000",
        ),
        case(
            "sweep cell that is a symbolic link",
            vec!["sweep".into(), linked_cell_sweep(fx, &format!("{base}[[group]]\nfamily = \"baseline\"\nagents = [\"idle\"]\n")), "--out".into(), fx.path("linked").display().to_string(), "-q".into()],
            "symbolic link",
        ),
        case(
            "sweep jobs 0",
            vec!["sweep".into(), fx.write("s13.toml", &format!("{base}{rl}")), "--jobs".into(), "0".into()],
            "--jobs",
        ),
    ]
}

/// A sweep file `text` whose output `linked/` has `cells/baseline-idle-s42` as a symbolic
/// link to a directory elsewhere; returns the file's path.
fn linked_cell_sweep(fx: &Fixture, text: &str) -> String {
    let p = fx.write("s16.toml", text);
    let cells = fx.path("linked/cells");
    fs::create_dir_all(&cells).unwrap();
    fs::create_dir_all(fx.path("elsewhere")).unwrap();
    std::os::unix::fs::symlink(fx.path("elsewhere"), cells.join("baseline-idle-s42")).unwrap();
    p
}

/// A finished cell in `dir/cells/rl-20k-s42` (copied from the report test data), with
/// `spoil` applied.
fn result_dir(fx: &Fixture, name: &str, spoil: &dyn Fn(&Path)) -> String {
    let from = common::root().join("tests/data/report/shard-a/cells/rl-20k-s42");
    let cell = fx.path(&format!("results/{name}/cells/rl-20k-s42"));
    for f in [
        "cell.json",
        "done.json",
        "eval/highway/metrics.json",
        "eval/merge/metrics.json",
    ] {
        fs::create_dir_all(cell.join(f).parent().unwrap()).unwrap();
        fs::copy(from.join(f), cell.join(f)).unwrap();
    }
    spoil(&cell);
    fx.path(&format!("results/{name}")).display().to_string()
}

fn report_cases(fx: &Fixture) -> Vec<Case> {
    let mut cases = Vec::new();
    let mut add = |name: &'static str, culprit: &str, spoil: &dyn Fn(&Path)| {
        let dir = result_dir(fx, &name.replace(' ', "-"), spoil);
        let out = fx.path(&format!("report-{}", name.replace(' ', "-")));
        let a = vec![
            "report".into(),
            dir,
            "--out".into(),
            out.display().to_string(),
        ];
        cases.push(case(name, a, culprit));
    };
    let metrics = |c: &Path| c.join("eval/highway/metrics.json");
    add("report cell.json not JSON", "cell.json", &|c| {
        fs::write(c.join("cell.json"), "{").unwrap();
    });
    add("report cell.json wrong type", "seed", &|c| {
        edit(&c.join("cell.json"), "\"seed\": 42", "\"seed\": -42");
    });
    add("report done.json an array", "done.json", &|c| {
        fs::write(c.join("done.json"), "[]").unwrap();
    });
    add("report metrics missing", "merge", &|c| {
        fs::remove_file(c.join("eval/merge/metrics.json")).unwrap();
    });
    add("report metrics huge number", "metrics.json", &|c| {
        edit(&metrics(c), "\"episodes\": 100", "\"episodes\": 1e999");
    });
    add("report metrics episodes 0", "episodes", &|c| {
        edit(&metrics(c), "\"episodes\": 100", "\"episodes\": 0");
    });
    add("report metrics rate over 1", "success_rate", &|c| {
        edit(
            &metrics(c),
            "\"success_rate\": 0.79",
            "\"success_rate\": 79",
        );
    });
    add("report metrics deeply nested", "metrics.json", &|c| {
        let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
        fs::write(metrics(c), format!("{{\"net\": {deep}}}")).unwrap();
    });
    add("report metrics of another net", "net", &|c| {
        edit(&metrics(c), "\"net\": \"highway\"", "\"net\": \"merge\"");
    });
    add("report paper rate over 1", "success_rate_paper", &|c| {
        edit(
            &metrics(c),
            "\"success_rate_paper\": 0.79",
            "\"success_rate_paper\": 5.0",
        );
    });
    add("report interval reversed", "success_ci95", &|c| {
        edit(&metrics(c), "[0.7002, 0.8583]", "[0.8583, 0.7002]");
    });
    add("report speed score huge", "speed_score", &|c| {
        edit(
            &metrics(c),
            "\"speed_score\": 0.614",
            "\"speed_score\": 1e308",
        );
    });
    add(
        "report negative lane changes",
        "lane_changes_commanded",
        &|c| {
            edit(
                &metrics(c),
                "\"lane_changes_commanded\": 3.08",
                "\"lane_changes_commanded\": -1e308",
            );
        },
    );
    add("report episodes past the limit", "episodes", &|c| {
        edit(
            &metrics(c),
            "\"episodes\": 100",
            "\"episodes\": 18446744073709551615",
        );
    });
    let csv = fx.write("results.csv", "net,agent\nhighway,rl\n");
    cases.push(case(
        "report given a CSV",
        vec!["report".into(), csv],
        "results.csv",
    ));
    cases.push(case(
        "report of no sweep",
        vec!["report".into(), fx.path("empty").display().to_string()],
        "empty",
    ));
    cases
}

#[test]
fn every_malformed_input_is_refused_by_name_without_a_panic() {
    let fx = Fixture {
        dir: tempfile::tempdir().unwrap(),
    };
    let mut cases = flag_cases(&fx);
    cases.extend(toml_cases(&fx));
    cases.extend(scenario_cases(&fx));
    cases.extend(checkpoint_cases(&fx));
    cases.extend(sweep_cases(&fx));
    cases.extend(report_cases(&fx));
    assert!(cases.len() >= 40, "{} cases", cases.len());
    let mut failures = Vec::new();
    for c in &cases {
        let out = common::bin()
            .args(&c.args)
            .env("RUST_BACKTRACE", "1")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let mut wrong = Vec::new();
        if out.status.success() {
            wrong.push("exited 0".to_string());
        }
        if !stderr.contains(&c.culprit) {
            wrong.push(format!("does not name {:?}", c.culprit));
        }
        if let Some(f) = FORBIDDEN.iter().find(|f| stderr.contains(*f)) {
            wrong.push(format!("has {f:?}"));
        }
        if !wrong.is_empty() {
            failures.push(format!(
                "{}: {} ({:?})\n{stderr}",
                c.name,
                wrong.join(", "),
                c.args
            ));
        }
    }
    eprintln!("{} malformed inputs tried", cases.len());
    assert!(
        failures.is_empty(),
        "{} of {} cases wrong:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
