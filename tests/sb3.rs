//! `import-sb3`: models made by real Stable-Baselines3 (PyPI, in the reference venv) become
//! our checkpoints with the same Q-values (to 1e-5) and greedy actions on 100 observations;
//! architectures our DQN is not are clear errors; an imported model evaluates on SUMO.

mod common;

use std::collections::HashMap;
use std::path::Path;

use serde::Deserialize;
use sumo_llm_rl::agent::train::load_checkpoint;
use sumo_llm_rl::env::ObsMode;

#[derive(Deserialize)]
struct Reference {
    q: Vec<Vec<f32>>,
    actions: Vec<usize>,
}

#[derive(Deserialize)]
struct Made {
    observations: Vec<[f32; 4]>,
    models: HashMap<String, Reference>,
}

fn import(zip: &Path, out: &Path) -> std::process::Output {
    common::bin()
        .arg("import-sb3")
        .arg(zip)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn sb3_models_import_with_their_q_values_and_bad_ones_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let made = common::reference::run_script("sb3_models.py", &[dir.path().to_str().unwrap()], "");
    let made: Made = serde_json::from_str(&made).unwrap();
    assert_eq!(made.observations.len(), 100);
    for name in ["paper", "small"] {
        let out = dir.path().join(format!("{name}-ours"));
        let o = import(&dir.path().join(format!("{name}.zip")), &out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (dqn, meta) = load_checkpoint(&out, ObsMode::Paper).unwrap();
        assert_eq!(meta.steps, 400, "SB3's num_timesteps");
        let reference = &made.models[name];
        let mut worst = 0f32;
        for (k, obs) in made.observations.iter().enumerate() {
            let ours = dqn.q.q_values(obs, &dqn.device).unwrap();
            for (a, b) in ours.iter().zip(&reference.q[k]) {
                worst = worst.max((a - b).abs());
            }
            assert_eq!(
                dqn.q.greedy(obs, &dqn.device).unwrap(),
                reference.actions[k],
                "{name}: greedy action of observation {k}"
            );
        }
        assert!(worst < 1e-5, "{name}: Q-values differ by {worst}");
        // The target network came along (it differs from the online one after training).
        let o = [25.0, 3.0, 4.0, 5.0];
        assert_ne!(
            dqn.q.q_values(&o, &dqn.device).unwrap(),
            dqn.target.q_values(&o, &dqn.device).unwrap(),
            "{name}: the target network is SB3's, not a copy"
        );
    }
    for (zip, needle) in [
        ("wrong_obs.zip", "observation_space"),
        ("wrong_actions.zip", "action_space"),
        ("tanh.zip", "activation_fn"),
    ] {
        let o = import(&dir.path().join(zip), &dir.path().join("bad"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{zip} was accepted");
        assert!(err.contains(zip) && err.contains(needle), "{zip}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // Not a zip at all, a zip without a model, a truncated model.
    let junk = dir.path().join("junk.zip");
    std::fs::write(&junk, b"not a zip").unwrap();
    let truncated = dir.path().join("truncated.zip");
    let bytes = std::fs::read(dir.path().join("paper.zip")).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    for (zip, needle) in [(&junk, "not a zip"), (&truncated, "truncated.zip")] {
        let o = import(zip, &dir.path().join("bad"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(needle), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // Sim-to-sim: the imported highway-env-style policy drives on SUMO.
    let run = dir.path().join("eval");
    let o = common::bin()
        .args(["eval", "--model"])
        .arg(dir.path().join("paper-ours"))
        .args(["--eval-nets", "highway-fast", "--episodes", "2", "--quiet"])
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("eval/highway-fast/metrics.json")).unwrap())
            .unwrap();
    assert_eq!(m["episodes"], 2);
}
