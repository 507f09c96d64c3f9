//! The files a scenario tells SUMO to write, sent into a directory of each simulation's own:
//! the `.sumocfg`'s output options (`<output>`'s `*-output` and `*-dump`, `<report>`'s logs)
//! as command-line overrides, and the detector outputs its additional files name (`file=` of
//! induction loops, lane-area and entry-exit detectors, edge and lane data, route probes;
//! `output=` of calibrators) through a rewritten copy of each such file. So `--jobs N` and
//! `--envs N` never write one file twice, and a run writes nothing beside the scenario.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::{Result, Scenario, ScenarioError};

/// The `.sumocfg` options that name a file SUMO writes.
pub fn is_output_option(section: &str, tag: &str) -> bool {
    match section {
        "output" => tag.ends_with("-output") || tag.ends_with("-dump"),
        "report" => matches!(tag, "log" | "message-log" | "error-log"),
        _ => false,
    }
}

/// The additional-file elements that write a file, and the attribute naming it.
fn output_attribute(tag: &str) -> Option<&'static str> {
    match tag {
        "inductionLoop"
        | "e1Detector"
        | "instantInductionLoop"
        | "laneAreaDetector"
        | "e2Detector"
        | "entryExitDetector"
        | "e3Detector"
        | "edgeData"
        | "laneData"
        | "edgeRelation"
        | "tazRelation"
        | "routeProbe"
        | "vTypeProbe" => Some("file"),
        "calibrator" => Some("output"),
        _ => None,
    }
}

/// The byte ranges of the output file names in an additional file's text.
fn output_ranges(text: &str) -> std::result::Result<Vec<std::ops::Range<usize>>, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| e.to_string())?;
    Ok(doc
        .descendants()
        .filter_map(|n| {
            let a = n.attribute_node(output_attribute(n.tag_name().name())?)?;
            (!a.value().trim().is_empty()).then(|| a.range_value())
        })
        .collect())
}

/// The additional files among `files` that name a detector output.
pub fn detector_files(files: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(f).map_err(|error| ScenarioError::Read {
            path: f.clone(),
            error,
        })?;
        let ranges = output_ranges(&text).map_err(|detail| ScenarioError::Xml {
            path: f.clone(),
            detail,
        })?;
        if !ranges.is_empty() {
            out.push(f.clone());
        }
    }
    Ok(out)
}

/// `text` with every output file name replaced by the same file name in `dir`.
pub fn redirect_text(text: &str, dir: &Path) -> std::result::Result<String, String> {
    let mut out = text.to_owned();
    let mut ranges = output_ranges(text)?;
    ranges.sort_by_key(|r| std::cmp::Reverse(r.start));
    for r in ranges {
        let target = moved_into(dir, &text[r.clone()], "output.xml");
        out.replace_range(r, &xml_escape(&target));
    }
    Ok(out)
}

/// The file `file` names, in `dir` (`fallback` where it names no file).
fn moved_into(dir: &Path, file: &str, fallback: &str) -> String {
    let name = Path::new(file.trim())
        .file_name()
        .map_or_else(|| fallback.into(), std::ffi::OsStr::to_os_string);
    dir.join(name).display().to_string()
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
}

impl Scenario {
    /// Sends this scenario's outputs into a fresh directory of their own (one per simulation
    /// started): `args` (the SUMO options after the launcher's) gains the output overrides,
    /// and its `--additional-files` list (added where absent) names the rewritten copies of
    /// the detector files instead of the originals. Nothing changes where the scenario writes
    /// nothing.
    pub fn redirect_outputs(&self, args: &mut Vec<String>) -> Result<()> {
        static STARTED: AtomicU64 = AtomicU64::new(0);
        if self.outputs.is_empty() && self.detector_files.is_empty() {
            return Ok(());
        }
        let base = self
            .output_dir
            .clone()
            .unwrap_or_else(|| std::env::temp_dir().join("sumo-llm-rl-output"));
        let n = STARTED.fetch_add(1, Ordering::Relaxed);
        let dir = base.join(format!("{}-{}-{n}", self.name, std::process::id()));
        let io = |what: String| move |error| ScenarioError::Io { what, error };
        std::fs::create_dir_all(&dir).map_err(io(format!("creating {}", dir.display())))?;
        for (opt, file) in &self.outputs {
            args.extend([format!("--{opt}"), moved_into(&dir, file, opt)]);
        }
        let mut swaps = Vec::new();
        for f in &self.detector_files {
            let text = std::fs::read_to_string(f).map_err(|error| ScenarioError::Read {
                path: f.clone(),
                error,
            })?;
            let copy = dir.join(format!(
                "detectors-{}",
                f.file_name()
                    .map_or_else(|| "add.xml".into(), |n| n.to_string_lossy())
            ));
            let redirected = redirect_text(&text, &dir).map_err(|detail| ScenarioError::Xml {
                path: f.clone(),
                detail,
            })?;
            std::fs::write(&copy, redirected).map_err(io(format!("writing {}", copy.display())))?;
            swaps.push((canonical(f), copy));
        }
        if !swaps.is_empty() {
            swap_additional(args, &self.additional, &swaps);
        }
        Ok(())
    }
}

fn canonical(p: &Path) -> PathBuf {
    p.canonicalize().unwrap_or_else(|_| p.to_path_buf())
}

/// Replaces the files in `swaps` in `args`' `--additional-files` list, or adds the list
/// (`additional` with the replacements) where `args` has none.
fn swap_additional(args: &mut Vec<String>, additional: &[PathBuf], swaps: &[(PathBuf, PathBuf)]) {
    let swap = |f: &str| {
        let c = canonical(Path::new(f));
        swaps
            .iter()
            .find(|(orig, _)| *orig == c)
            .map_or_else(|| f.to_owned(), |(_, copy)| copy.display().to_string())
    };
    if let Some(i) = args.iter().position(|a| a == "--additional-files") {
        if let Some(list) = args.get_mut(i + 1) {
            *list = list.split(',').map(swap).collect::<Vec<_>>().join(",");
            return;
        }
    }
    let list: Vec<String> = additional
        .iter()
        .map(|p| swap(&p.display().to_string()))
        .collect();
    args.extend(["--additional-files".to_owned(), list.join(",")]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detector_outputs_are_rewritten_into_the_directory_inputs_are_not() {
        let xml = r#"<additional>
            <inductionLoop id="d" lane="e_0" pos="10" period="60" file="out/loops.xml"/>
            <edgeData id="ed" file="edges.xml"/>
            <rerouter id="r" edges="e" file="input.xml"/>
        </additional>"#;
        let out = redirect_text(xml, Path::new("/run/sim-1")).unwrap();
        assert!(out.contains(r#"file="/run/sim-1/loops.xml""#), "{out}");
        assert!(out.contains(r#"file="/run/sim-1/edges.xml""#), "{out}");
        assert!(
            out.contains(r#"file="input.xml""#),
            "a rerouter's file is an input: {out}"
        );
        assert!(output_ranges("<additional/>").unwrap().is_empty());
    }

    #[test]
    fn the_additional_list_names_the_copies() {
        let d = tempfile::tempdir().unwrap();
        let (a, b) = (d.path().join("a.add.xml"), d.path().join("b.add.xml"));
        std::fs::write(&a, "").unwrap();
        std::fs::write(&b, "").unwrap();
        let swaps = [(canonical(&b), PathBuf::from("/sim/detectors-b.add.xml"))];
        let mut args = vec!["--scale".to_owned(), "1".to_owned()];
        swap_additional(&mut args, &[a.clone(), b.clone()], &swaps);
        assert_eq!(args[2], "--additional-files");
        assert_eq!(args[3], format!("{},/sim/detectors-b.add.xml", a.display()));
        let mut args = vec![
            "--additional-files".to_owned(),
            format!("{},/x/ego.xml", b.display()),
        ];
        swap_additional(&mut args, &[], &swaps);
        assert_eq!(args[1], "/sim/detectors-b.add.xml,/x/ego.xml");
    }
}
