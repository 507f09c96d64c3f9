//! The report step on a fixed, hand-written sweep in tests/data/report: two shards (one
//! overlapping cell, one unfinished cell) with RL at 20k/50k steps (50k with two seeds),
//! LLM-only for two models, hybrid for one model under three schemes, and an idle baseline.

use std::fs;
use std::path::{Path, PathBuf};

use sumo_llm_rl::report::{report, ReportError, ReportSummary};

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/report")
}

fn shards() -> Vec<PathBuf> {
    vec![data().join("shard-a"), data().join("shard-b")]
}

fn run(inputs: &[PathBuf]) -> (tempfile::TempDir, ReportSummary) {
    let out = tempfile::tempdir().unwrap();
    let summary = report(inputs, out.path()).unwrap();
    (out, summary)
}

fn read(dir: &Path, name: &str) -> String {
    fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            fs::copy(e.path(), dest).unwrap();
        }
    }
}

/// The Markdown table under `## title`, up to the next section.
fn section<'a>(md: &'a str, title: &str) -> &'a str {
    let start = md
        .find(&format!("## {title}\n"))
        .unwrap_or_else(|| panic!("no section {title}"));
    let rest = &md[start + 3..];
    &rest[..rest.find("\n## ").unwrap_or(rest.len())]
}

#[test]
fn merges_shards_and_counts_cells() {
    let (out, s) = run(&shards());
    // 4 finished in shard-a, 5 in shard-b plus an identical copy of one of shard-a's.
    assert_eq!(s.cells_read, 9);
    assert_eq!(s.cells_unfinished, 1);
    // rl 20k, rl 50k, two LLM-only, three hybrid schemes, idle.
    assert_eq!(s.configurations, 8);
    let mut names: Vec<String> = s
        .files_written
        .iter()
        .map(|p| {
            assert!(p.starts_with(out.path()), "{p:?}");
            assert!(p.is_file(), "{p:?}");
            p.file_name().unwrap().to_string_lossy().into_owned()
        })
        .collect();
    names.sort();
    let expected = [
        "configurations.csv",
        "fig_learning.png",
        "fig_learning.svg",
        "fig_rl_steps.png",
        "fig_rl_steps.svg",
        "fig_schemes.png",
        "fig_schemes.svg",
        "fig_tradeoff.png",
        "fig_tradeoff.svg",
        "results.csv",
        "seeds.md",
        "table_baseline.tex",
        "table_hybrid.tex",
        "table_llm.tex",
        "table_rl.tex",
        "tables.md",
        "worst_episodes.md",
    ];
    assert_eq!(names, expected);
    // Atomic writes leave no temporary files behind.
    assert_eq!(fs::read_dir(out.path()).unwrap().count(), expected.len());
}

#[test]
fn rl_table_shows_ci_seed_spread_and_paper_values() {
    let (out, _) = run(&shards());
    let md = read(out.path(), "tables.md");
    let rl = section(&md, "RL-only");
    assert!(
        rl.contains(
            "| Environment | Steps | Seeds | SR (%) | 95% CI | SR no coll. (%) | Avg LC | Speed |"
        ),
        "{rl}"
    );
    // One seed: the value with the evaluation's own Wilson CI; the paper's value beside the
    // no-collision rate, its own definition.
    assert!(
        rl.contains(
            "| Highway | 20k | 1 | 79 | [70.0, 85.8] | 79 (63) | 3.08 (9.01) | 0.61 (0.83) |"
        ),
        "{rl}"
    );
    // Two seeds (the unfinished third is left out): mean ± sample std, pooled-episode CI.
    assert!(
        rl.contains(
            "| Highway | 50k | 2 | 87.0 ± 2.8 | [81.6, 91.0] | 87.0 ± 2.8 (89) | 2.20 ± 0.28 (4.47) | 0.62 ± 0.03 (0.68) |"
        ),
        "{rl}"
    );
    // The paper names only SR for merge at 50k. Stopping at the acceleration lane's end fails
    // our SR, not the no-collision one.
    assert!(
        rl.contains(
            "| Merge | 50k | 2 | 78.0 ± 2.8 | [71.8, 83.2] | 87.0 ± 1.4 (73) | 1.10 ± 0.14 | 0.52 ± 0.03 |"
        ),
        "{rl}"
    );
    // Rows in the paper's order: eval net, then steps.
    let h20 = rl.find("| Highway | 20k").unwrap();
    let h50 = rl.find("| Highway | 50k").unwrap();
    let m20 = rl.find("| Merge | 20k").unwrap();
    assert!(h20 < h50 && h50 < m20);
    let all = section(&md, "All configurations");
    assert!(
        all.contains("| rl | rl | - | - | 50k | highway-fast | Highway | 42 43 |"),
        "{all}"
    );
}

#[test]
fn llm_and_hybrid_tables_put_models_and_schemes_side_by_side() {
    let (out, _) = run(&shards());
    let md = read(out.path(), "tables.md");
    let llm = section(&md, "LLM-only");
    assert!(
        llm.contains(
            "| Environment | Gemma3-12B SR (%) | Gemma3-12B SR no coll. (%) | Gemma3-12B Avg LC | Gemma3-12B Speed | Qwen3-14B SR (%) |"
        ),
        "{llm}"
    );
    assert!(
        llm.contains("| Highway | 92 | 92 (91) | 0.00 (0.00) | 0.07 (0.07) | 88 | 88 (87) | 0.05 (0.06) | 0.22 (0.23) |"),
        "{llm}"
    );
    assert!(
        llm.contains("| Merge | 76 | 76 | 0.00 | 0.14 | 35 | 35 | 0.02 | 0.50 |"),
        "{llm}"
    );

    let hy = section(&md, "Hybrid RL+LLM");
    assert!(
        hy.contains("| Environment | Steps | LLM | Dense SR (%) | Dense SR no coll. (%) | Dense Avg LC | Dense Speed | Averaged SR (%)"),
        "{hy}"
    );
    assert!(
        hy.contains(
            "| Highway | 20k | Qwen3-14B | 93 | 93 (92) | 4.80 (5.01) | 0.55 (0.57) | 74 | 74 | 4.50 | 0.78 | 95 | 95 | 2.60 | 0.51 |"
        ),
        "{hy}"
    );
    assert!(
        hy.contains(
            "| Merge | 20k | Qwen3-14B | 70 | 70 | 1.40 | 0.66 | 47 | 47 | 1.10 | 0.80 | 71 | 71 | 0.90 | 0.56 |"
        ),
        "{hy}"
    );
    let base = section(&md, "Baselines");
    assert!(
        base.contains("| Highway | idle | 1 | 97 | [91.5, 99.0] | 97 | 0.00 | 0.00 |"),
        "{base}"
    );
}

/// Specials outside `\`-escapes, ignoring the generated comment line.
fn unescaped(tex: &str, ch: char) -> bool {
    tex.lines().filter(|l| !l.starts_with('%')).any(|l| {
        let b: Vec<char> = l.chars().collect();
        (0..b.len()).any(|i| b[i] == ch && (i == 0 || b[i - 1] != '\\'))
    })
}

#[test]
fn latex_tables_are_booktabs_fragments() {
    let (out, _) = run(&shards());
    for name in [
        "table_rl.tex",
        "table_llm.tex",
        "table_hybrid.tex",
        "table_baseline.tex",
    ] {
        let tex = read(out.path(), name);
        for needle in [
            "\\begin{tabular}",
            "\\toprule",
            "\\midrule",
            "\\bottomrule",
            "\\end{tabular}",
        ] {
            assert!(tex.contains(needle), "{name} lacks {needle}:\n{tex}");
        }
        // `&` separates columns, so only `%` and `_` must never appear bare.
        assert!(
            !unescaped(&tex, '%') && !unescaped(&tex, '_'),
            "{name}:\n{tex}"
        );
        let open = tex.matches('{').count() - tex.matches("\\{").count();
        let close = tex.matches('}').count() - tex.matches("\\}").count();
        assert_eq!(open, close, "{name} braces:\n{tex}");
    }
    let rl = read(out.path(), "table_rl.tex");
    assert!(rl.contains("\\begin{tabular}{cccccccc}"), "{rl}");
    assert!(
        rl.contains("SR (\\%) & 95\\% CI & SR no coll. (\\%) & Avg LC & Speed \\\\"),
        "{rl}"
    );
    assert!(
        rl.contains("Highway & 50k & 2 & 87.0 $\\pm$ 2.8 & [81.6, 91.0] & 87.0 $\\pm$ 2.8 (89) & 2.20 $\\pm$ 0.28 (4.47) & 0.62 $\\pm$ 0.03 (0.68) \\\\"),
        "{rl}"
    );
    let hy = read(out.path(), "table_hybrid.tex");
    assert!(
        hy.contains("\\multicolumn{3}{c}{} & \\multicolumn{4}{c}{Dense} & \\multicolumn{4}{c}{Averaged} & \\multicolumn{4}{c}{Centered} \\\\"),
        "{hy}"
    );
    assert!(
        hy.contains("\\cmidrule(lr){4-7}\\cmidrule(lr){8-11}\\cmidrule(lr){12-15}"),
        "{hy}"
    );
    assert!(hy.contains("\\begin{table*}"), "{hy}");
    assert!(
        hy.contains("Highway & 20k & Qwen3-14B & 93 & 93 (92) & 4.80 (5.01)"),
        "{hy}"
    );
}

#[test]
fn results_csv_has_a_row_per_cell_and_eval_net() {
    let (out, _) = run(&shards());
    let mut r = csv::Reader::from_path(out.path().join("results.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };
    let rows: Vec<csv::StringRecord> = r.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 18, "9 cells x 2 eval nets");
    let find = |cell: &str, net: &str| {
        rows.iter()
            .find(|r| &r[col("cell")] == cell && &r[col("eval_net")] == net)
            .unwrap_or_else(|| panic!("no row {cell} {net}"))
    };
    let rl = find("rl-20k-s42", "highway");
    for (c, v) in [
        ("family", "rl"),
        ("train_steps", "20000"),
        ("seed", "42"),
        ("success_rate", "0.79"),
        ("sr_ci_low", "0.7002"),
        ("sr_ci_high", "0.8583"),
        ("lc_commanded", "3.08"),
        ("lc_executed", "2.46"),
        ("speed_score", "0.614"),
        ("mean_speed", "26.14"),
        ("collisions_rear_end", "10"),
        ("collisions_lane_change", "11"),
        ("paper_sr_pct", "63.0"),
        ("llm_calls", ""),
    ] {
        assert_eq!(&rl[col(c)], v, "{c}");
    }
    let llm = find("llm-qwen3_14b-s42", "merge");
    for (c, v) in [
        ("llm", "ollama:qwen3:14b"),
        ("llm_label", "Qwen3-14B"),
        ("llm_calls", "100"),
        ("llm_cache_hit_rate", "0.17"),
        ("llm_fallbacks", "3"),
        ("success_rate", "0.35"),
        ("paper_sr_pct", ""),
    ] {
        assert_eq!(&llm[col(c)], v, "{c}");
    }
    assert!(
        !rows.iter().any(|r| &r[col("cell")] == "rl-50k-s44"),
        "unfinished cell listed"
    );

    let conf = read(out.path(), "configurations.csv");
    assert!(
        conf.lines()
            .any(|l| l.starts_with("rl,rl,,,,50000,highway-fast,highway,2,42 43,200,")),
        "{conf}"
    );
}

#[test]
fn figures_are_valid_png_and_svg() {
    let (out, _) = run(&shards());
    for stem in ["fig_tradeoff", "fig_schemes", "fig_rl_steps"] {
        let png = fs::read(out.path().join(format!("{stem}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{stem}.png magic");
        let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert!(
            width >= 800 && height >= 400,
            "{stem}.png is {width}x{height}"
        );
        // A blank white image compresses to almost nothing; drawn text and marks do not.
        assert!(png.len() > 10_000, "{stem}.png is only {} bytes", png.len());
        let svg = read(out.path(), &format!("{stem}.svg"));
        assert!(svg.contains("<svg"), "{stem}.svg");
        assert!(
            svg.contains("Success rate (%)"),
            "{stem}.svg has no SR axis"
        );
    }
    let tradeoff = read(out.path(), "fig_tradeoff.svg");
    for label in [
        "RL-only",
        "LLM-only",
        "Hybrid RL+LLM",
        "Baseline",
        "Speed score",
    ] {
        assert!(tradeoff.contains(label), "fig_tradeoff.svg lacks {label}");
    }
    let schemes = read(out.path(), "fig_schemes.svg");
    for label in [
        "dense",
        "averaged",
        "centered",
        "Qwen3-14B",
        "Lane changes per episode",
    ] {
        assert!(schemes.contains(label), "fig_schemes.svg lacks {label}");
    }
    let steps = read(out.path(), "fig_rl_steps.svg");
    for label in ["Highway", "Merge", "Training steps", "20k", "50k"] {
        assert!(steps.contains(label), "fig_rl_steps.svg lacks {label}");
    }
}

#[test]
fn a_single_cell_input_leaves_other_tables_empty() {
    let (out, s) = run(&[data().join("shard-a/cells/rl-20k-s42")]);
    assert_eq!(
        (s.cells_read, s.cells_unfinished, s.configurations),
        (1, 0, 1)
    );
    let md = read(out.path(), "tables.md");
    assert!(section(&md, "RL-only").contains("79 (63)"));
    for t in ["LLM-only", "Hybrid RL+LLM", "Baselines"] {
        assert!(section(&md, t).contains("_No results._"), "{t}:\n{md}");
    }
    let hy = read(out.path(), "table_hybrid.tex");
    assert!(hy.contains("No results."), "{hy}");
    assert!(out.path().join("fig_schemes.png").is_file());
    assert!(read(out.path(), "fig_schemes.svg").contains("no hybrid results"));
}

fn broken_copy(edit: impl FnOnce(&Path)) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let shard = tmp.path().join("shard-a");
    copy_dir(&data().join("shard-a"), &shard);
    edit(&shard);
    (tmp, shard)
}

#[test]
fn malformed_cell_json_names_file_and_field() {
    let (_tmp, shard) = broken_copy(|shard| {
        let p = shard.join("cells/rl-50k-s42/cell.json");
        let text = fs::read_to_string(&p)
            .unwrap()
            .replace("\"seed\": 42", "\"seed\": \"x\"");
        fs::write(p, text).unwrap();
    });
    let out = tempfile::tempdir().unwrap();
    let err = report(std::slice::from_ref(&shard), out.path()).unwrap_err();
    let path = shard.join("cells/rl-50k-s42/cell.json");
    match &err {
        ReportError::Malformed { path: p, field, .. } => {
            assert_eq!(p, &path);
            assert_eq!(field, "seed");
        }
        other => panic!("{other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("seed"),
        "{msg}"
    );
}

#[test]
fn malformed_metrics_name_file_and_field() {
    let (_tmp, shard) = broken_copy(|shard| {
        let p = shard.join("cells/rl-20k-s42/eval/merge/metrics.json");
        let text = fs::read_to_string(&p)
            .unwrap()
            .replace("\"success_rate\": 0.7,", "\"success_rate\": 70,");
        fs::write(p, text).unwrap();
    });
    let out = tempfile::tempdir().unwrap();
    let msg = report(std::slice::from_ref(&shard), out.path())
        .unwrap_err()
        .to_string();
    let path = shard.join("cells/rl-20k-s42/eval/merge/metrics.json");
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(msg.contains("success_rate"), "{msg}");

    let (_tmp, shard) = broken_copy(|shard| {
        fs::write(
            shard.join("cells/llm-qwen3_14b-s42/eval/highway/metrics.json"),
            "{\"net\": ",
        )
        .unwrap();
    });
    let msg = report(std::slice::from_ref(&shard), out.path())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("llm-qwen3_14b-s42/eval/highway/metrics.json"),
        "{msg}"
    );
}

#[test]
fn conflicting_duplicate_cells_name_both_paths() {
    let (_tmp, shard) = broken_copy(|shard| {
        let p = shard.join("cells/rl-20k-s42/eval/highway/metrics.json");
        let text = fs::read_to_string(&p).unwrap().replace(
            "\"lane_changes_commanded\": 3.08",
            "\"lane_changes_commanded\": 3.1",
        );
        fs::write(p, text).unwrap();
    });
    let out = tempfile::tempdir().unwrap();
    let err = report(&[shard.clone(), data().join("shard-b")], out.path()).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ReportError::Duplicate { .. }), "{msg}");
    assert!(msg.contains("rl-20k-s42"), "{msg}");
    assert!(
        msg.contains(&shard.join("cells/rl-20k-s42").display().to_string()),
        "{msg}"
    );
    assert!(
        msg.contains(
            &data()
                .join("shard-b/cells/rl-20k-s42")
                .display()
                .to_string()
        ),
        "{msg}"
    );
}

#[test]
fn a_directory_without_cells_is_an_error() {
    let empty = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    let err = report(&[empty.path().to_path_buf()], out.path()).unwrap_err();
    assert!(matches!(err, ReportError::NotResultDir { .. }), "{err}");
}

#[test]
fn seeds_md_gives_the_iqm_and_judges_pairs_only_with_a_spread() {
    let (out, _) = run(&shards());
    let md = read(out.path(), "seeds.md");
    assert!(md.contains("| rl 50k | 2 | highway, merge |"), "{md}");
    // Two seeds against IDLE (the same on every seed): judged, and both runs are below it.
    let row = md
        .lines()
        .find(|l| l.starts_with("| rl 50k | baseline idle | 2 / 1 |"))
        .unwrap_or_else(|| panic!("no rl 50k vs IDLE row in {md}"));
    assert!(
        row.contains("| 0.00 |") && row.ends_with("| reverses |"),
        "{row}"
    );
    // One seed on a side: no interval, no verdict.
    let row = md
        .lines()
        .find(|l| l.starts_with("| rl 50k | rl 20k | 2 / 1 |"))
        .unwrap();
    assert!(row.contains("too few seeds"), "{row}");
    assert!(read(out.path(), "tables.md").contains("## Statistics over seeds"));
}

#[test]
fn the_baselines_a_cell_ran_beside_it_are_tabled_and_checked() {
    let d = tempfile::tempdir().unwrap();
    let shard = d.path().join("shard");
    copy_dir(&data().join("shard-a"), &shard);
    let eval = shard.join("cells/rl-20k-s42/eval/highway");
    let metrics: serde_json::Value = serde_json::from_str(&read(&eval, "metrics.json")).unwrap();
    let with = |sr: f64, ret: f64| {
        let mut m = metrics.clone();
        m["success_rate"] = serde_json::json!(sr);
        m["mean_return"] = serde_json::json!(ret);
        m
    };
    let b = serde_json::json!({
        "agents": {
            "idle": with(0.47, 26.48),
            "random": with(0.21, 16.78),
            "sumo": with(1.0, 30.5),
        },
        "kept_in": {},
    });
    fs::write(eval.join("baselines.json"), b.to_string()).unwrap();
    let (out, _) = run(std::slice::from_ref(&shard));
    let md = read(out.path(), "tables.md");
    let table = section(&md, "IDLE, random and SUMO's driver on the same episodes");
    assert!(
        table.contains("| 47 | 21 | 100 | 26.48 | 16.78 | 30.50 |"),
        "{table}"
    );
    // And as rows of the RL table, under the agent's own on the same net.
    let rl = section(&md, "RL-only");
    let idle = rl
        .lines()
        .find(|l| l.contains("| IDLE |"))
        .unwrap_or_default();
    assert!(
        idle.starts_with("| Highway |") && idle.contains("| 47 |"),
        "{rl}"
    );
    assert!(
        !idle.contains("(63)"),
        "the paper's number is the agent's: {idle}"
    );
    assert!(
        rl.lines()
            .any(|l| l.contains("| random |") && l.contains("| 21 |")),
        "{rl}"
    );
    assert!(
        rl.lines()
            .any(|l| l.contains("| SUMO's driver |") && l.contains("| 100 |")),
        "{rl}"
    );
    // A baseline that could not be true is refused by name, as a cell's own metrics are.
    let mut bad = b.clone();
    bad["agents"]["idle"]["success_rate"] = serde_json::json!(7.0);
    fs::write(eval.join("baselines.json"), bad.to_string()).unwrap();
    let e = report(&[shard], out.path()).unwrap_err().to_string();
    assert!(e.contains("baselines.json"), "{e}");
}
