//! Power from the declared plan (issue 29): the share of simulated studies in which each
//! declared hypothesis is supported, at the declared alpha after the declared correction,
//! over a grid of participants per condition. Pure: the served participants' analysis
//! records in, the shares out.
//!
//! A replication is a study of `n` participants per condition, each drawn at random (with
//! replacement) from the condition's pool of simulated participants who finished a served
//! study; the declared exclusion rules the server applied to them leave out those who broke
//! one, and the dashboard's own test ([`decide_hypotheses`]) decides each hypothesis on the
//! rest. Drawing from a pool keeps the 5-minute budget (serving every replication's bots
//! anew would take hours); the pool is large against the grid so that replications differ
//! as independent studies would, and the pool's size is printed with the result.

use crate::analysis::results::{ParticipantResult, decide_hypotheses};
use crate::study::Study;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The grid default of `--grid`.
pub const DEFAULT_GRID: [usize; 5] = [10, 20, 40, 80, 160];

/// `--grid`'s text as participants per condition: whole numbers of at least 1, at least one.
pub fn parse_grid(text: &str) -> Result<Vec<usize>, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).filter(|p| !p.is_empty()).collect();
    if parts.is_empty() {
        return Err("the power grid is empty: give participants per condition, e.g. --grid 10,20,40,80,160".into());
    }
    let mut grid = Vec::with_capacity(parts.len());
    for p in parts {
        match p.parse::<usize>() {
            Ok(0) => return Err("the power grid has 0 participants per condition: every grid point needs at least 1 (the tests need 2 a condition)".into()),
            Ok(n) => grid.push(n),
            Err(_) => return Err(format!("the power grid has {p:?}: use whole numbers of participants per condition, e.g. --grid 10,20,40")),
        }
    }
    Ok(grid)
}

/// What a power run needs beyond the pool: refuses an empty grid, a 0 in it, no replications.
pub fn check(grid: &[usize], replications: usize) -> Result<(), String> {
    if grid.is_empty() {
        return Err("the power grid is empty: give participants per condition, e.g. --grid 10,20,40,80,160".into());
    }
    if grid.contains(&0) {
        return Err("the power grid has 0 participants per condition: every grid point needs at least 1".into());
    }
    if replications == 0 {
        return Err("--replications is 0: a power estimate needs at least one replication (200 gives a Monte Carlo interval of about ±0.07)".into());
    }
    Ok(())
}

/// The Wilson score interval (95 %) of `k` successes in `n` trials.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z / (1.0 + z * z / n) * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// One grid point of one hypothesis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Support {
    pub n: usize,
    pub share: f64,
    pub low: f64,
    pub high: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HypothesisPower {
    pub id: String,
    pub statement: String,
    pub test: String,
    pub support: Vec<Support>,
    pub n_for_80: Option<usize>,
    pub n_for_90: Option<usize>,
}

/// What `--power-out` writes (the pre-registration reads it).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PowerReport {
    pub study_version: String,
    pub seed: u64,
    pub replications: usize,
    pub grid: Vec<usize>,
    pub alpha: f64,
    pub correction: String,
    pub seconds: f64,
    pub bots: BTreeMap<String, String>,
    pub hypotheses: Vec<HypothesisPower>,
}

/// The finished participants of each condition, in the study's condition order.
pub fn pools<'a>(study: &Study, served: &'a [ParticipantResult]) -> Vec<(String, Vec<&'a ParticipantResult>)> {
    study.conditions.iter().map(|c| (c.name.clone(), served.iter().filter(|p| p.condition == c.name && p.finished()).collect())).collect()
}

/// The generator of replication `r` of grid point `g`: the same whatever thread runs it.
fn replication_rng(seed: u64, g: usize, r: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((g as u64) << 32) | r as u64);
    rng
}

/// One replication: `n` per condition drawn from the pools, the excluded ones left out, each
/// hypothesis decided. `true` where it is supported.
pub fn replicate(study: &Study, pools: &[(String, Vec<&ParticipantResult>)], n: usize, rng: &mut ChaCha8Rng) -> Vec<bool> {
    let mut drawn: Vec<&ParticipantResult> = Vec::with_capacity(n * pools.len());
    for (_, pool) in pools {
        if pool.is_empty() {
            continue;
        }
        for _ in 0..n {
            drawn.push(pool[rng.random_range(0..pool.len())]);
        }
    }
    let kept: Vec<&ParticipantResult> = drawn.into_iter().filter(|p| !p.excluded).collect();
    decide_hypotheses(study, &kept).iter().map(|h| h.supported).collect()
}

/// The share supported of each hypothesis at each grid point, over `replications` each,
/// on `threads` threads; `progress(done, grid point)` after each replication.
pub fn estimate(
    study: &Study,
    served: &[ParticipantResult],
    grid: &[usize],
    replications: usize,
    seed: u64,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<HypothesisPower> {
    let pools = pools(study, served);
    let hypotheses = study.hypotheses.len();
    // supported[h][g]: replications of grid point g in which hypothesis h was supported.
    let mut supported = vec![vec![0usize; grid.len()]; hypotheses];
    let done = AtomicUsize::new(0);
    for (g, &n) in grid.iter().enumerate() {
        let next = AtomicUsize::new(0);
        let counts: Vec<Vec<usize>> = std::thread::scope(|s| {
            let workers: Vec<_> = (0..threads.max(1))
                .map(|_| {
                    s.spawn(|| {
                        let mut mine = vec![0usize; hypotheses];
                        loop {
                            let r = next.fetch_add(1, Ordering::Relaxed);
                            if r >= replications {
                                return mine;
                            }
                            let result = replicate(study, &pools, n, &mut replication_rng(seed, g, r));
                            for (m, s) in mine.iter_mut().zip(result) {
                                *m += s as usize;
                            }
                            progress(done.fetch_add(1, Ordering::Relaxed) + 1, g);
                        }
                    })
                })
                .collect();
            workers.into_iter().map(|w| w.join().expect("a replication panicked")).collect()
        });
        for c in counts {
            for (h, k) in c.into_iter().enumerate() {
                supported[h][g] += k;
            }
        }
    }
    study
        .hypotheses
        .iter()
        .zip(supported)
        .map(|(h, counts)| {
            let support: Vec<Support> = grid
                .iter()
                .zip(&counts)
                .map(|(&n, &k)| {
                    let (low, high) = wilson(k, replications);
                    Support { n, share: k as f64 / replications as f64, low, high }
                })
                .collect();
            let reaching = |level: f64| support.iter().find(|s| s.share >= level).map(|s| s.n);
            HypothesisPower { id: h.id.clone(), statement: h.claim.clone(), test: h.test_text(), n_for_80: reaching(0.8), n_for_90: reaching(0.9), support }
        })
        .collect()
}

/// The power table, as `simulate --power` prints it.
pub fn table(report: &PowerReport, pool: &[(String, usize)]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "power from the declared plan: {} replications per grid point, seed {}, alpha {} after the {} correction; share of replications supporting each hypothesis [Wilson 95 % interval]",
        report.replications, report.seed, report.alpha, report.correction
    );
    let _ = writeln!(
        out,
        "each replication: n participants per condition drawn with replacement from the simulated participants who finished the in-process server's study ({}), the declared exclusions applied, the dashboard's tests",
        pool.iter().map(|(c, k)| format!("{c} {k}")).collect::<Vec<_>>().join(", ")
    );
    let _ = write!(out, "{:<4}", "");
    for n in &report.grid {
        let _ = write!(out, " {:<21}", format!("n = {n}"));
    }
    let _ = writeln!(out, " {:<12} n for 90 %", "n for 80 %");
    let at = |n: Option<usize>| n.map_or_else(|| "above grid".to_string(), |n| n.to_string());
    for h in &report.hypotheses {
        let _ = write!(out, "{:<4}", h.id);
        for s in &h.support {
            let _ = write!(out, " {:<21}", format!("{:.3} [{:.3}, {:.3}]", s.share, s.low, s.high));
        }
        let _ = writeln!(out, " {:<12} {}", at(h.n_for_80), at(h.n_for_90));
    }
    for h in &report.hypotheses {
        let _ = writeln!(out, "  {}: {}", h.id, h.test);
    }
    let _ = writeln!(out, "bots: {}", report.bots.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join("; "));
    out
}
