//! Statistics over seeds as rliable computes them (Agarwal et al., 2021, "Deep RL at the Edge
//! of the Statistical Precipice"): the interquartile mean of a score matrix, its stratified
//! bootstrap confidence interval (runs resampled with replacement within each task), and the
//! probability of improvement of one configuration over another with its interval (the two
//! resampled independently). A score matrix is runs (seeds) x tasks (eval nets).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Bootstrap resamples for an interval (rliable's default).
pub const REPS: usize = 50_000;
/// The bootstrap's seed: the same data give the same interval.
pub const SEED: u64 = 0;

/// SciPy's `trim_mean(x, 0.25)` over every entry: the mean of the middle half, with
/// `floor(n / 4)` entries cut at each end.
pub fn iqm(scores: &[Vec<f64>]) -> f64 {
    let mut v: Vec<f64> = scores.iter().flatten().copied().collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    let mid = &v[cut..v.len() - cut];
    mid.iter().sum::<f64>() / mid.len() as f64
}

/// P(X > Y) + P(X = Y) / 2 for a run of `x` against a run of `y` on each task (the Mann-Whitney
/// U statistic over `m n`), averaged over tasks.
pub fn probability_of_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    let tasks = x.first().map_or(0, Vec::len);
    if tasks == 0 || y.is_empty() {
        return f64::NAN;
    }
    let per_task: f64 = (0..tasks)
        .map(|t| {
            let mut u = 0.0;
            for a in x {
                for b in y {
                    u += match a[t].total_cmp(&b[t]) {
                        std::cmp::Ordering::Greater => 1.0,
                        std::cmp::Ordering::Equal => 0.5,
                        std::cmp::Ordering::Less => 0.0,
                    };
                }
            }
            u / (x.len() * y.len()) as f64
        })
        .sum();
    per_task / tasks as f64
}

/// `scores` with each task's runs drawn with replacement (rliable's `StratifiedBootstrap`).
fn resample(scores: &[Vec<f64>], rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    let (runs, tasks) = (scores.len(), scores.first().map_or(0, Vec::len));
    let mut out = vec![vec![0.0; tasks]; runs];
    for t in 0..tasks {
        for row in &mut out {
            row[t] = scores[rng.random_range(0..runs)][t];
        }
    }
    out
}

/// NumPy's default (linear) percentile of sorted `v`, `p` in 0..=100.
fn percentile(v: &[f64], p: f64) -> f64 {
    let pos = p / 100.0 * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

fn interval(mut estimates: Vec<f64>) -> (f64, f64) {
    estimates.sort_by(f64::total_cmp);
    (percentile(&estimates, 2.5), percentile(&estimates, 97.5))
}

/// The 95 % percentile interval of the IQM over `reps` stratified bootstrap resamples.
pub fn iqm_ci(scores: &[Vec<f64>], reps: usize) -> (f64, f64) {
    if scores.is_empty() || reps == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    interval(
        (0..reps)
            .map(|_| iqm(&resample(scores, &mut rng)))
            .collect(),
    )
}

/// The 95 % percentile interval of the probability of improvement, `x` and `y` each
/// resampled within tasks, independently (rliable's `StratifiedIndependentBootstrap`).
pub fn probability_of_improvement_ci(x: &[Vec<f64>], y: &[Vec<f64>], reps: usize) -> (f64, f64) {
    if x.is_empty() || y.is_empty() || reps == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    interval(
        (0..reps)
            .map(|_| {
                let (a, b) = (resample(x, &mut rng), resample(y, &mut rng));
                probability_of_improvement(&a, &b)
            })
            .collect(),
    )
}

/// What a probability-of-improvement interval says of "x beats y".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The whole interval is above one half.
    Holds,
    /// The whole interval is below one half: y beats x.
    Reverses,
    /// The interval holds one half.
    Undecided,
}

pub fn verdict(ci: (f64, f64)) -> Verdict {
    if ci.0 > 0.5 {
        Verdict::Holds
    } else if ci.1 < 0.5 {
        Verdict::Reverses
    } else {
        Verdict::Undecided
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_cuts_a_quarter_at_each_end() {
        let s = vec![
            vec![1.0, 2.0],
            vec![3.0, 4.0],
            vec![5.0, 6.0],
            vec![7.0, 100.0],
        ];
        // 8 entries: 2 cut at each end, mean of 3, 4, 5, 6.
        assert_eq!(iqm(&s), 4.5);
    }

    #[test]
    fn improvement_is_a_half_for_equal_runs_and_one_for_dominance() {
        let x = vec![vec![0.5, 0.7], vec![0.6, 0.8]];
        assert_eq!(probability_of_improvement(&x, &x), 0.5);
        let y = vec![vec![0.1, 0.2], vec![0.2, 0.3]];
        assert_eq!(probability_of_improvement(&x, &y), 1.0);
        assert_eq!(probability_of_improvement(&y, &x), 0.0);
        assert_eq!(
            verdict(probability_of_improvement_ci(&x, &y, 1000)),
            Verdict::Holds
        );
    }
}
