//! The pictures of a run: every run directory gets `train.{png,svg}`, `eval/<net>/episodes.{png,svg}`
//! and `report.html` from real short runs on SUMO; `replay` re-simulates recorded episodes
//! exactly (and names the first step that differs from a tampered record); `show` draws one
//! episode. Content is checked where it can be (labels and counts in the SVGs, links that
//! resolve, frame counts), never pixels.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{bin, pinned_home, run};

/// One short DQN run on highway-fast (1,500 steps: learning starts at 1,000, so the loss
/// column fills), evaluated for 3 episodes, shared by the tests that read it.
fn trained_run() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        run(bin()
            .args([
                "--net",
                "highway-fast",
                "--steps",
                "1500",
                "--episodes",
                "3",
            ])
            .args(["--quiet", "--sumo-home"])
            .arg(pinned_home())
            .arg("--out")
            .arg(d.path()));
        d
    })
    .path()
}

/// A random-policy evaluation on highway (episodes with collisions), shared.
fn random_run() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        run(bin()
            .args(["--net", "highway", "--agent", "random", "--episodes", "4"])
            .args(["--quiet", "--sumo-home"])
            .arg(pinned_home())
            .arg("--out")
            .arg(d.path()));
        d
    })
    .path()
}

/// A PNG's width and height, checking its signature.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is no PNG",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The `href`/`src` targets of an HTML page.
fn references(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["href=\"", "src=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let end = rest.find('"').unwrap();
            out.push(rest[..end].to_string());
        }
    }
    out
}

/// The termination of each episode of an `episodes.csv` (its last row's `done`).
fn terminations(csv: &Path) -> Vec<String> {
    let mut r = csv::Reader::from_path(csv).unwrap();
    let h = r.headers().unwrap().clone();
    let done = h.iter().position(|c| c == "done").unwrap();
    let mut out = Vec::new();
    for row in r.records() {
        let row = row.unwrap();
        if !row[done].is_empty() {
            out.push(row[done].to_string());
        }
    }
    out
}

#[test]
fn a_trained_run_gets_learning_curves_episode_figures_and_a_report_page() {
    let dir = trained_run();
    // The loss column: empty before learning starts at step 1,000, filled after.
    let mut r = csv::Reader::from_path(dir.join("train.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let (loss, end) = (
        h.iter().position(|c| c == "loss").expect("a loss column"),
        h.iter().position(|c| c == "end_step").unwrap(),
    );
    let rows: Vec<csv::StringRecord> = r.records().map(|r| r.unwrap()).collect();
    let first: u64 = rows[0][end].parse().unwrap();
    assert!(first < 1000 && rows[0][loss].is_empty(), "{:?}", rows[0]);
    let last = rows.last().unwrap();
    assert!(last[loss].parse::<f64>().unwrap() > 0.0, "{last:?}");

    let (w, h) = png_size(&dir.join("train.png"));
    assert!(w >= 800 && h >= 800, "{w}x{h}");
    let svg = read(&dir.join("train.svg"));
    for label in [
        "Return",
        "Success (%)",
        "Length (steps)",
        "Epsilon",
        "TD loss",
    ] {
        assert!(svg.contains(label), "train.svg lacks the panel {label:?}");
    }
    assert!(svg.contains(&format!("Training: {} episodes", rows.len())));

    let net = dir.join("eval/highway-fast");
    png_size(&net.join("episodes.png"));
    let svg = read(&net.join("episodes.svg"));
    let ends = terminations(&net.join("episodes.csv"));
    assert_eq!(ends.len(), 3);
    for reason in ["collision", "time_limit"] {
        let n = ends.iter().filter(|e| *e == reason).count();
        if n > 0 {
            assert!(
                svg.contains(&format!("{reason}: {n}")),
                "{reason}: {n} not in the legend"
            );
        }
    }
    assert!(svg.contains("Episode mean speed") && svg.contains("Lane changes per episode"));

    let html = read(&dir.join("report.html"));
    let refs = references(&html);
    for f in [
        "train.png",
        "train.csv",
        "eval/highway-fast/episodes.png",
        "eval/highway-fast/episodes.csv",
        "config.toml",
    ] {
        assert!(
            refs.iter().any(|r| r == f),
            "report.html does not reference {f}"
        );
    }
    for r in &refs {
        assert!(
            dir.join(r).is_file(),
            "report.html references {r}, which is not there"
        );
    }
    for agent in ["this run", "idle (baseline)", "random (baseline)"] {
        assert!(
            html.contains(&format!("<td>highway-fast</td><td>{agent}</td><td>3</td>")),
            "the metrics table: {html}"
        );
    }
}

#[test]
fn an_evaluation_only_run_gets_its_figures_and_no_training_curves() {
    let dir = random_run();
    assert!(!dir.join("train.png").exists());
    png_size(&dir.join("eval/highway/episodes.png"));
    let html = read(&dir.join("report.html"));
    assert!(!html.contains("train.png"));
    for r in references(&html) {
        assert!(dir.join(&r).is_file(), "{r}");
    }
}

#[test]
fn training_logs_without_the_loss_column_still_read() {
    let d = tempfile::tempdir().unwrap();
    let p: PathBuf = d.path().join("train.csv");
    std::fs::write(
        &p,
        "episode,end_step,length,episode_return,env_return,termination\n0,8,8,6.5,6.5,collision\n",
    )
    .unwrap();
    let rows = sumo_llm_rl::agent::train::read_train_csv(&p).unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].loss, None);
}

/// Episode numbers of `csv` whose last step is a collision, and their lengths.
fn collided(csv: &Path) -> Vec<(u64, usize)> {
    let mut r = csv::Reader::from_path(csv).unwrap();
    let h = r.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (ep, step, done) = (col("episode"), col("step"), col("done"));
    r.records()
        .map(|r| r.unwrap())
        .filter(|r| &r[done] == "collision")
        .map(|r| (r[ep].parse().unwrap(), r[step].parse().unwrap()))
        .collect()
}

fn replay_cmd(run: &Path, episode: u64) -> std::process::Command {
    let mut c = bin();
    c.args([
        "replay",
        "--net",
        "highway",
        "--episode",
        &episode.to_string(),
    ])
    .args(["--quiet", "--sumo-home"])
    .arg(pinned_home())
    .arg("--run")
    .arg(run);
    c
}

#[test]
fn a_replay_reproduces_a_collision_exactly_and_records_sumos_fcd() {
    let dir = random_run();
    let csv = dir.join("eval/highway/episodes.csv");
    let &(episode, steps) = collided(&csv)
        .first()
        .expect("a random policy on highway collides in one of 4 episodes");
    let out = run(replay_cmd(dir, episode).arg("--record-fcd"));
    assert!(
        out.contains(&format!("{steps} steps replayed, every one equal"))
            && out.contains("collision"),
        "{out}"
    );
    // SUMO's own trajectory of the ego passes through every recorded position.
    let fcd = read(&dir.join(format!("eval/highway/replay-{episode}.fcd.xml")));
    let doc = roxmltree::Document::parse(&fcd).expect("a complete FCD file");
    let ego: Vec<(f64, f64, f64)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("vehicle") && n.attribute("id") == Some("ego"))
        .map(|n| {
            let t = n
                .parent()
                .unwrap()
                .attribute("time")
                .unwrap()
                .parse()
                .unwrap();
            let f = |a: &str| n.attribute(a).unwrap().parse::<f64>().unwrap();
            (t, f("x"), f("y"))
        })
        .collect();
    let mut r = csv::Reader::from_path(&csv).unwrap();
    let mut checked = 0;
    for rec in r.deserialize::<sumo_llm_rl::env::StepRecord>() {
        let rec = rec.unwrap();
        if rec.episode != episode || rec.collision {
            continue;
        }
        // SUMO labels a step's FCD with the time the step began (highway: 0.1 s steps),
        // TraCI with the time it ended.
        let at = ego
            .iter()
            .find(|e| (e.0 + 0.1 - rec.time).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no FCD of the ego at {}", rec.time));
        assert!(
            (at.1 - rec.x).abs() < 0.011 && (at.2 - rec.y).abs() < 0.011,
            "step {}: FCD {at:?}, recorded ({}, {})",
            rec.step,
            rec.x,
            rec.y
        );
        checked += 1;
    }
    assert_eq!(checked, steps - 1);
}

#[test]
fn a_tampered_record_makes_the_replay_name_the_first_differing_step() {
    let dir = random_run();
    let tampered = tempfile::tempdir().unwrap();
    std::fs::copy(dir.join("config.toml"), tampered.path().join("config.toml")).unwrap();
    let net = tampered.path().join("eval/highway");
    std::fs::create_dir_all(&net).unwrap();
    let csv = read(&dir.join("eval/highway/episodes.csv"));
    let mut lines: Vec<String> = csv.lines().map(str::to_owned).collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let speed = header.iter().position(|c| *c == "speed").unwrap();
    // Episode 0, step 3: the speed 0.5 m/s off.
    let row = lines
        .iter()
        .position(|l| l.starts_with("0,0,3,"))
        .expect("episode 0 has a step 3");
    let mut cells: Vec<String> = lines[row].split(',').map(str::to_owned).collect();
    cells[speed] = format!("{}", cells[speed].parse::<f64>().unwrap() + 0.5);
    lines[row] = cells.join(",");
    std::fs::write(net.join("episodes.csv"), lines.join("\n") + "\n").unwrap();
    let out = replay_cmd(tampered.path(), 0).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a tampered record replayed: {err}");
    assert!(
        err.contains("episode 0 differs from its replay at step 3: `speed`"),
        "{err}"
    );
    // The untampered record replays.
    run(&mut replay_cmd(dir, 0));
    // An episode that is not there is named.
    let out = replay_cmd(dir, 99).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("episode 99") && err.contains("no such episode"),
        "{err}"
    );
}

#[test]
fn show_draws_an_episode_its_neighbours_and_an_animation_with_a_frame_per_step() {
    let dir = random_run();
    let net = dir.join("eval/highway");
    let &(k, steps) = collided(&net.join("episodes.csv")).last().unwrap();
    let show = || {
        let mut c = bin();
        c.args([
            "show",
            "--net",
            "highway",
            "--episode",
            &k.to_string(),
            "--quiet",
        ])
        .arg("--sumo-home")
        .arg(pinned_home())
        .arg("--run")
        .arg(dir);
        c
    };
    let out = run(&mut show());
    let neighbours = net.join(format!("neighbours-{k}.csv"));
    assert!(out.contains(&neighbours.display().to_string()), "{out}");
    let mut r = csv::Reader::from_path(&neighbours).unwrap();
    let rows: Vec<sumo_llm_rl::report::records::NeighbourRow> =
        r.deserialize().map(|r| r.unwrap()).collect();
    assert!(
        rows.len() > steps,
        "{} neighbour rows for {steps} steps",
        rows.len()
    );
    assert!(rows
        .iter()
        .all(|n| n.id != "ego" && (1..=steps as u32).contains(&n.step)));

    let anim = read(&net.join(format!("episode-{k}.anim.svg")));
    roxmltree::Document::parse(&anim).expect("the animation is well-formed SVG");
    let frames: Vec<u32> = anim
        .match_indices("class=\"frame\" data-step=\"")
        .map(|(i, m)| {
            let rest = &anim[i + m.len()..];
            rest[..rest.find('"').unwrap()].parse().unwrap()
        })
        .collect();
    assert_eq!(
        frames,
        (1..=steps as u32).collect::<Vec<_>>(),
        "one frame per step, in order"
    );
    assert_eq!(
        anim.matches("COLLISION").count(),
        1,
        "the collision step is marked once"
    );

    let ts = read(&net.join(format!("episode-{k}.svg")));
    for label in [
        "Speed (m/s)",
        "TTC (s",
        "2 s",
        "Reward",
        "Action",
        &format!("{steps} steps, collision"),
    ] {
        assert!(ts.contains(label), "the time series lacks {label:?}");
    }
    png_size(&net.join(format!("episode-{k}.png")));
    let st = read(&net.join(format!("spacetime-{k}.svg")));
    assert!(st.contains("lane 0: x (m)"), "space-time panels per lane");
    png_size(&net.join(format!("spacetime-{k}.png")));

    // A second look reads the neighbours recorded the first time; a damaged file is named.
    let out = run(&mut show());
    assert!(!out.contains("neighbours-"), "{out}");
    let text = read(&neighbours);
    std::fs::write(&neighbours, text.replacen(',', ",x", 12)).unwrap();
    let out = show().output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains(&format!("neighbours-{k}.csv"))
            && err.contains("row"),
        "{err}"
    );
    std::fs::write(&neighbours, text).unwrap();
}

#[test]
fn the_sweep_report_draws_learning_curves_over_seeds_and_lists_replayable_worst_episodes() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("sweep");
    let grid = d.path().join("pics.toml");
    std::fs::write(
        &grid,
        format!(
            "[sweep]\nname = \"pics\"\nout = {:?}\ntrain_net = \"highway-fast\"\neval_nets = [\"highway\"]\n\
             episodes = 3\nseeds = [1, 2]\nargs = [\"--dqn\", \"learning_starts=50\"]\n\n\
             [[group]]\nfamily = \"rl\"\nsteps = [300]\n\n[[group]]\nfamily = \"baseline\"\nagents = [\"random\"]\n",
            out.display().to_string()
        ),
    )
    .unwrap();
    run(bin()
        .arg("sweep")
        .arg(&grid)
        .args(["--jobs", "2", "--quiet", "--sumo-home"])
        .arg(pinned_home()));
    let report = out.join("report");
    let svg = read(&report.join("fig_learning.svg"));
    let mut rl: Vec<String> = std::fs::read_dir(out.join("cells"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("rl-"))
        .collect();
    rl.sort();
    assert_eq!(rl.len(), 2, "{rl:?}");
    let config = rl[0].rsplit_once("-s").unwrap().0;
    assert!(
        svg.contains(&format!("{config} (2 seeds)")),
        "fig_learning.svg lacks {config} (2 seeds)"
    );
    // An RL-only sweep has no hybrid curves, and so no hybrid panel.
    assert!(svg.contains("RL-only") && !svg.contains("Hybrid RL+LLM"));
    png_size(&report.join("fig_learning.png"));

    // Per cell the three lowest returns, lowest first, each replayable as written.
    let md = read(&report.join("worst_episodes.md"));
    let cell = out.join("cells").join(&rl[0]);
    let steps =
        sumo_llm_rl::report::records::read_steps(&cell.join("eval/highway/episodes.csv")).unwrap();
    let mut eps = sumo_llm_rl::report::records::summarise(&steps);
    eps.sort_by(|a, b| a.ret.total_cmp(&b.ret));
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with(&format!("| {} |", rl[0])))
        .collect();
    assert_eq!(rows.len(), 3, "{md}");
    for (row, e) in rows.iter().zip(&eps) {
        assert!(
            row.contains(&format!("| highway | {} |", e.episode)),
            "{row} is not episode {}",
            e.episode
        );
    }
    let cmd = rows[0].split('`').nth(1).unwrap();
    let args: Vec<&str> = cmd
        .split_whitespace()
        .skip(1)
        .filter(|a| *a != "--gui")
        .collect();
    let out = run(bin().args(&args).arg("--sumo-home").arg(pinned_home()));
    assert!(out.contains("every one equal"), "{out}");
}

#[test]
fn record_neighbours_during_evaluation_writes_what_show_would_replay() {
    let d = tempfile::tempdir().unwrap();
    run(bin()
        .args(["--net", "highway", "--agent", "random", "--episodes", "2"])
        .args(["--record", "neighbours", "--quiet", "--sumo-home"])
        .arg(pinned_home())
        .arg("--out")
        .arg(d.path()));
    let net = d.path().join("eval/highway");
    let recorded =
        sumo_llm_rl::report::records::read_neighbours(&net.join("neighbours.csv")).unwrap();
    let steps = sumo_llm_rl::report::records::read_steps(&net.join("episodes.csv")).unwrap();
    for r in &recorded {
        assert!(
            steps
                .iter()
                .any(|s| s.episode == r.episode && s.step == r.step && s.time == r.time),
            "{r:?} is at no recorded step"
        );
    }
    // The same vehicles, to the bit, as a checked replay of episode 1 finds.
    std::fs::rename(net.join("neighbours.csv"), net.join("recorded.csv")).unwrap();
    let mut show = bin();
    show.args([
        "show",
        "--net",
        "highway",
        "--episode",
        "1",
        "--quiet",
        "--sumo-home",
    ])
    .arg(pinned_home())
    .arg("--run")
    .arg(d.path());
    run(&mut show);
    let replayed =
        sumo_llm_rl::report::records::read_neighbours(&net.join("neighbours-1.csv")).unwrap();
    let ep1: Vec<_> = recorded.into_iter().filter(|r| r.episode == 1).collect();
    assert!(!ep1.is_empty());
    assert_eq!(ep1, replayed);
}

#[test]
fn a_shaped_runs_page_shows_the_shaping_and_the_llms_share() {
    let d = tempfile::tempdir().unwrap();
    for f in ["train.csv", "model.json", "config.toml"] {
        std::fs::copy(trained_run().join(f), d.path().join(f)).unwrap();
    }
    // What a shaped training writes beside its log (src/run.rs), with its own numbers.
    std::fs::write(
        d.path().join("train-llm.json"),
        r#"{"llm":{"requests":25,"calls":7,"cache_hit_rate":0.72},"llm_calls_per_step":0.0047,
            "llm_wait_s":3.5,"llm_wait_share":0.125,"finished":true}"#,
    )
    .unwrap();
    sumo_llm_rl::report::write_run_report(d.path()).unwrap();
    let svg = read(&d.path().join("train.svg"));
    assert!(svg.contains("Shaping (return - env.)"));
    let html = read(&d.path().join("report.html"));
    assert!(
        html.contains("25 requests, 7 server calls, cache hit rate 0.720")
            && html.contains("a share of 0.125"),
        "{html}"
    );
    assert!(references(&html).iter().any(|r| r == "train-llm.json"));
    // A damaged file is named, not skipped.
    std::fs::write(d.path().join("train-llm.json"), "{not json").unwrap();
    let err = sumo_llm_rl::report::write_run_report(d.path())
        .unwrap_err()
        .to_string();
    assert!(err.contains("train-llm.json"), "{err}");
}

#[test]
fn replay_and_show_check_the_runs_configuration_as_a_run_would() {
    // A run directory whose config.toml says `target_speeds = []` (hand-edited, or written by
    // something else): named, not an index out of bounds.
    let dir = random_run();
    let bad = tempfile::tempdir().unwrap();
    let mut config: toml::Table = read(&dir.join("config.toml")).parse().unwrap();
    config["env"]["actions"]["target_speeds"] = toml::Value::Array(Vec::new());
    std::fs::write(bad.path().join("config.toml"), config.to_string()).unwrap();
    let net = bad.path().join("eval/highway");
    std::fs::create_dir_all(&net).unwrap();
    std::fs::copy(
        dir.join("eval/highway/episodes.csv"),
        net.join("episodes.csv"),
    )
    .unwrap();
    let replay = replay_cmd(bad.path(), 0).output().unwrap();
    let show = bin()
        .args([
            "show",
            "--net",
            "highway",
            "--episode",
            "0",
            "--quiet",
            "--run",
        ])
        .arg(bad.path())
        .output()
        .unwrap();
    for out in [replay, show] {
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{err}");
        assert!(
            err.contains("target_speeds") && err.contains("config.toml"),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}
