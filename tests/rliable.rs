//! The report's statistics over seeds against the `rliable` package itself (in the reference
//! venv): the interquartile mean and the probability of improvement exactly, their stratified
//! bootstrap 95 % intervals to within the bootstrap's own noise (the two draw different
//! resamples: ours ChaCha8, rliable NumPy's).

use crate::common;

use sumo_llm_rl::report::stats;

// Fewer than the report's 50,000: rliable takes about a minute per 50,000 here, and the
// intervals of either differ by far less than the tolerances below at this count.
const REPS: usize = 10_000;

fn check(x: &[Vec<f64>], y: &[Vec<f64>]) {
    let input = serde_json::json!({"x": x, "y": y, "reps": REPS}).to_string();
    let out = common::reference::run_script("rliable_stats.py", &[], &input);
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let close = |ours: f64, theirs: f64, tol: f64, what: &str| {
        assert!(
            (ours - theirs).abs() <= tol,
            "{what}: ours {ours}, rliable {theirs}"
        );
    };
    close(stats::iqm(x), f(&r["iqm"]), 1e-12, "IQM");
    close(
        stats::probability_of_improvement(x, y),
        f(&r["poi"]),
        1e-12,
        "probability of improvement",
    );
    let (lo, hi) = stats::iqm_ci(x, REPS);
    close(lo, f(&r["iqm_ci"][0]), 0.02, "IQM CI low");
    close(hi, f(&r["iqm_ci"][1]), 0.02, "IQM CI high");
    let (lo, hi) = stats::probability_of_improvement_ci(x, y, REPS);
    close(lo, f(&r["poi_ci"][0]), 0.03, "PoI CI low");
    close(hi, f(&r["poi_ci"][1]), 0.03, "PoI CI high");
}

#[test]
fn iqm_and_probability_of_improvement_match_rliable() {
    // Success rates (fractions) of five seeds on three nets, shaped like our RL 20k and 50k
    // rows, with ties between runs.
    let x = vec![
        vec![0.55, 0.81, 0.59],
        vec![0.41, 0.90, 0.72],
        vec![0.63, 0.77, 0.44],
        vec![0.70, 0.81, 0.61],
        vec![0.48, 0.69, 0.59],
    ];
    let y = vec![
        vec![0.69, 0.88, 0.72],
        vec![0.51, 0.93, 0.83],
        vec![0.80, 0.79, 0.59],
        vec![0.55, 0.81, 0.66],
        vec![0.74, 0.96, 0.90],
    ];
    check(&x, &y);
    // Three seeds against five, as a configuration with missing seeds.
    check(&y[..3], &x);
}
