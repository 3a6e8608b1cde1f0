//! Simulated participants who differ (issue 29): each bot draws its own parameters from the
//! population's distributions, so that the data have participant-level variance as people's
//! do. Pure: distributions in, one bot's parameters out.
//!
//! The parameters and their default distributions (assumptions, not estimates: the guide's
//! section on simulated participants says where each comes from):
//!
//! - `rationality`: softmax rationality of the bot's play (unit-norm action values).
//! - `complexity_noise`: `lambda` of the bounded demonstration learner ([`super::bounded`]).
//! - `memory`: demonstrations a bounded learner remembers per round (drawn values are rounded,
//!   at least 1; `all` for no limit).
//! - `plan_depth`: the score-sheet learner's lookahead (rounded, at least 1; `exact` to solve
//!   the joint game).
//! - `sheet_errors`: the chance of misreading each number of the score sheet; a misread number
//!   is taken as another number of the sheet, drawn at random (a look at the wrong cell). The
//!   bot plays and answers the strategy question from what it read.
//! - `decision_ms`: the median of the decision times the bot reports.
//! - `careless`: the chance of answering each questionnaire item without reading it (uniformly
//!   at random), attention checks included.
//!
//! The draws come from generators of their own (the run's seed, the participant's index as
//! the stream, [`PARAMETER_SEED`] and the parameter mixed in), and the reading errors and careless answers from
//! another ([`quirks_rng`]): the generator a bot plays with is the one it had before bots
//! differed, so a bot whose parameters are fixed at the old values makes the old choices.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::Serialize;
use std::fmt;
use std::str::FromStr;

/// Mixed into the run's seed for the parameter draws.
pub const PARAMETER_SEED: u64 = 0x9e37_79b9_7f4a_7c15;
/// Mixed into the run's seed for the reading errors and careless answers.
pub const QUIRKS_SEED: u64 = 0xc2b2_ae3d_27d4_eb4f;

/// Where one parameter of the bots comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distribution {
    /// Every bot the same value.
    Fixed(f64),
    /// Normal, redrawn below `min` (a truncated normal).
    Normal {
        mean: f64,
        sd: f64,
        min: Option<f64>,
    },
    /// `median * exp(sd_log * z)`, `z` standard normal.
    LogNormal {
        median: f64,
        sd_log: f64,
    },
    Uniform {
        low: f64,
        high: f64,
    },
}

impl Distribution {
    pub fn draw(&self, rng: &mut impl Rng) -> f64 {
        match *self {
            Distribution::Fixed(v) => v,
            Distribution::Normal { mean, sd, min } => {
                // Rejection keeps the shape above the bound; the bound itself after many
                // misses (a bound far in the upper tail).
                for _ in 0..1000 {
                    let x = mean + sd * super::irl::standard_normal(rng);
                    if min.is_none_or(|m| x >= m) {
                        return x;
                    }
                }
                min.unwrap_or(mean)
            }
            Distribution::LogNormal { median, sd_log } => median * (sd_log * super::irl::standard_normal(rng)).exp(),
            Distribution::Uniform { low, high } => low + (high - low) * rng.random::<f64>(),
        }
    }

    /// The distribution in words, as `--power-out` and the pre-registration write it.
    pub fn describe(&self) -> String {
        match *self {
            Distribution::Fixed(v) => format!("fixed at {v}"),
            Distribution::Normal { mean, sd, min: None } => format!("normal(mean {mean}, sd {sd})"),
            Distribution::Normal { mean, sd, min: Some(m) } => format!("normal(mean {mean}, sd {sd}) truncated at {m}"),
            Distribution::LogNormal { median, sd_log } => format!("lognormal(median {median}, sd of log {sd_log})"),
            Distribution::Uniform { low, high } => format!("uniform({low}, {high})"),
        }
    }

    /// The smallest value a draw can take.
    fn lowest(&self) -> f64 {
        match *self {
            Distribution::Fixed(v) => v,
            Distribution::Normal { min, .. } => min.unwrap_or(f64::NEG_INFINITY),
            Distribution::LogNormal { .. } => 0.0,
            Distribution::Uniform { low, high } => low.min(high),
        }
    }

    /// The largest value a draw can take.
    fn highest(&self) -> f64 {
        match *self {
            Distribution::Fixed(v) => v,
            Distribution::Normal { .. } | Distribution::LogNormal { .. } => f64::INFINITY,
            Distribution::Uniform { low, high } => low.max(high),
        }
    }
}

impl fmt::Display for Distribution {
    /// The text [`FromStr`] reads back.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Distribution::Fixed(v) => write!(f, "{v}"),
            Distribution::Normal { mean, sd, min: None } => write!(f, "normal({mean}, {sd})"),
            Distribution::Normal { mean, sd, min: Some(m) } => write!(f, "normal({mean}, {sd}) at least {m}"),
            Distribution::LogNormal { median, sd_log } => write!(f, "lognormal({median}, {sd_log})"),
            Distribution::Uniform { low, high } => write!(f, "uniform({low}, {high})"),
        }
    }
}

const SYNTAX: &str = "use a number, normal(MEAN, SD), normal(MEAN, SD) at least MIN, lognormal(MEDIAN, SD_OF_LOG) or uniform(LOW, HIGH)";

impl FromStr for Distribution {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let s = text.trim();
        let finite =
            |x: &str| -> Result<f64, String> { x.trim().parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("{text:?}: {x:?} is not a number; {SYNTAX}")) };
        if let Ok(v) = s.parse::<f64>() {
            return if v.is_finite() { Ok(Distribution::Fixed(v)) } else { Err(format!("{text:?}: not a finite number")) };
        }
        let (call, bound) = match s.split_once(" at least ") {
            Some((c, b)) => (c.trim(), Some(finite(b)?)),
            None => (s, None),
        };
        let (name, rest) = call.split_once('(').ok_or_else(|| format!("{text:?}: {SYNTAX}"))?;
        let args = rest.strip_suffix(')').ok_or_else(|| format!("{text:?}: a closing parenthesis is missing; {SYNTAX}"))?;
        let args: Vec<f64> = args.split(',').map(finite).collect::<Result<_, _>>()?;
        let two = |what: &str| -> Result<(f64, f64), String> {
            match args[..] {
                [a, b] => Ok((a, b)),
                _ => Err(format!("{text:?}: {what} takes two numbers")),
            }
        };
        let d = match name.trim() {
            "normal" => {
                let (mean, sd) = two("normal")?;
                if sd < 0.0 {
                    return Err(format!("{text:?}: the sd must be >= 0"));
                }
                if let Some(m) = bound
                    && m > mean + 5.0 * sd
                {
                    return Err(format!("{text:?}: the bound {m} is far above the mean: hardly any draw would reach it"));
                }
                Distribution::Normal { mean, sd, min: bound }
            }
            "lognormal" | "uniform" if bound.is_some() => return Err(format!("{text:?}: only a normal takes `at least`")),
            "lognormal" => {
                let (median, sd_log) = two("lognormal")?;
                if median <= 0.0 || sd_log < 0.0 {
                    return Err(format!("{text:?}: the median must be > 0 and the sd of the log >= 0"));
                }
                Distribution::LogNormal { median, sd_log }
            }
            "uniform" => {
                let (low, high) = two("uniform")?;
                if low > high {
                    return Err(format!("{text:?}: low must not be above high"));
                }
                Distribution::Uniform { low, high }
            }
            other => return Err(format!("{text:?}: unknown distribution {other:?}; {SYNTAX}")),
        };
        Ok(d)
    }
}

/// A count parameter (memory, planning depth): drawn and rounded to a whole number of at
/// least 1, or no limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Count {
    Unlimited,
    Drawn(Distribution),
}

impl Count {
    pub fn draw(&self, rng: &mut impl Rng) -> Option<u32> {
        match self {
            Count::Unlimited => None,
            Count::Drawn(d) => Some(d.draw(rng).round().max(1.0) as u32),
        }
    }

    pub fn describe(&self, unlimited: &str) -> String {
        match self {
            Count::Unlimited => unlimited.to_string(),
            Count::Drawn(Distribution::Fixed(v)) => format!("fixed at {v}"),
            Count::Drawn(d) => format!("{}, rounded, at least 1", d.describe()),
        }
    }

    /// `all` / `exact` for no limit, else a distribution whose fixed value is a whole number
    /// of at least 1.
    pub fn parse(text: &str, unlimited: &[&str]) -> Result<Count, String> {
        if unlimited.contains(&text.trim()) {
            return Ok(Count::Unlimited);
        }
        let d: Distribution = text.parse()?;
        if let Distribution::Fixed(v) = d
            && (v < 1.0 || v.fract() != 0.0)
        {
            return Err(format!("{text:?}: use a whole number of at least 1, {}, or a distribution", unlimited.join(" / ")));
        }
        Ok(Count::Drawn(d))
    }
}

impl fmt::Display for Count {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Count::Unlimited => f.write_str("unlimited"),
            Count::Drawn(d) => d.fmt(f),
        }
    }
}

/// How the bots of a run differ: one distribution per parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Population {
    pub rationality: Distribution,
    pub complexity_noise: Distribution,
    pub memory: Count,
    pub plan_depth: Count,
    pub sheet_errors: Distribution,
    pub decision_ms: Distribution,
    pub careless: Distribution,
}

impl Default for Population {
    /// The centres are the single values of the bounded learner of issue 16 (rationality
    /// 10, noise 0.25, memory 3, depth 2, 1.5 s per decision); the spreads are assumptions
    /// (the guide gives them): rationality log-normal (a positive scale; a fifth of the
    /// bots below 6, a fifth above 16), memory the three to five
    /// chunks of working memory and one fewer, a few reading errors on a sheet of numbers,
    /// and a few inattentive answers.
    fn default() -> Self {
        Population {
            rationality: Distribution::LogNormal { median: 10.0, sd_log: 0.6 },
            complexity_noise: Distribution::Normal { mean: 0.25, sd: 0.15, min: Some(0.0) },
            memory: Count::Drawn(Distribution::Normal { mean: 3.0, sd: 1.0, min: None }),
            plan_depth: Count::Drawn(Distribution::Normal { mean: 2.0, sd: 0.75, min: None }),
            sheet_errors: Distribution::Uniform { low: 0.0, high: 0.2 },
            decision_ms: Distribution::LogNormal { median: 1500.0, sd_log: 0.4 },
            careless: Distribution::Uniform { low: 0.0, high: 0.3 },
        }
    }
}

/// The parameter names, in the order they are drawn, stored and exported.
pub const PARAMETERS: [&str; 7] = ["rationality", "complexity_noise", "memory", "plan_depth", "sheet_errors", "decision_ms", "careless"];

impl Population {
    /// Every bot alike, at the given values, with no reading errors and no careless
    /// answers: the bots of the runs before issue 29.
    pub fn fixed(rationality: f64, decision_ms: f64) -> Population {
        Population {
            rationality: Distribution::Fixed(rationality),
            complexity_noise: Distribution::Fixed(0.25),
            memory: Count::Drawn(Distribution::Fixed(3.0)),
            plan_depth: Count::Drawn(Distribution::Fixed(2.0)),
            sheet_errors: Distribution::Fixed(0.0),
            decision_ms: Distribution::Fixed(decision_ms),
            careless: Distribution::Fixed(0.0),
        }
    }

    /// Each parameter's distribution in words, by name.
    pub fn describe(&self) -> Vec<(&'static str, String)> {
        vec![
            ("rationality", self.rationality.describe()),
            ("complexity_noise", self.complexity_noise.describe()),
            ("memory", self.memory.describe("all demonstrations")),
            ("plan_depth", self.plan_depth.describe("exact (the joint game solved)")),
            ("sheet_errors", self.sheet_errors.describe()),
            ("decision_ms", self.decision_ms.describe()),
            ("careless", self.careless.describe()),
        ]
    }

    /// What a draw cannot take: a rationality or noise below 0, a chance outside 0..1, a
    /// decision time of 0 or less. The message names the parameter.
    pub fn check(&self) -> Result<(), String> {
        let within = |name: &str, d: &Distribution, low: f64, high: f64| -> Result<(), String> {
            if d.lowest() < low || d.highest() > high {
                let range = if high.is_finite() { format!("between {low} and {high}") } else { format!("at least {low}") };
                return Err(format!("simulate.{name}: {} can draw values outside what the parameter takes ({range})", d.describe()));
            }
            Ok(())
        };
        within("rationality", &self.rationality, 0.0, f64::INFINITY)?;
        within("complexity_noise", &self.complexity_noise, 0.0, f64::INFINITY)?;
        within("sheet_errors", &self.sheet_errors, 0.0, 1.0)?;
        within("careless", &self.careless, 0.0, 1.0)?;
        // A lognormal never draws 0 itself; a fixed 0 would report decisions of no time at all.
        within("decision_ms", &self.decision_ms, 0.0, f64::INFINITY)?;
        if self.decision_ms == Distribution::Fixed(0.0) {
            return Err("simulate.decision_ms: a decision takes more than 0 ms".into());
        }
        Ok(())
    }

    /// One bot's parameters, each drawn from a generator of its own (the run's seed and the
    /// parameter's place in [`PARAMETERS`], the bot's index as the stream), so that a
    /// parameter fixed by the sweep, or a truncated draw that took several tries, leaves the
    /// others' draws as they were.
    pub fn draw(&self, seed: u64, index: usize) -> BotParameters {
        let rng = |k: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ PARAMETER_SEED.wrapping_mul(k + 1));
            rng.set_stream(index as u64);
            rng
        };
        BotParameters {
            rationality: self.rationality.draw(&mut rng(0)),
            complexity_noise: self.complexity_noise.draw(&mut rng(1)),
            memory: self.memory.draw(&mut rng(2)),
            plan_depth: self.plan_depth.draw(&mut rng(3)),
            sheet_errors: self.sheet_errors.draw(&mut rng(4)),
            decision_ms: self.decision_ms.draw(&mut rng(5)),
            careless: self.careless.draw(&mut rng(6)),
        }
    }
}

/// The generator of a bot's reading errors and careless answers.
pub fn quirks_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ QUIRKS_SEED);
    rng.set_stream(index as u64);
    rng
}

/// One bot's parameters, as drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BotParameters {
    pub rationality: f64,
    pub complexity_noise: f64,
    /// `None`: every demonstration remembered.
    pub memory: Option<u32>,
    /// `None`: the exact joint solution.
    pub plan_depth: Option<u32>,
    pub sheet_errors: f64,
    pub decision_ms: f64,
    pub careless: f64,
}

/// The score sheet as a bot with `errors` reads it: each number, with that chance, taken as
/// another number of the sheet drawn at random.
pub fn read_sheet(w: &[f64], errors: f64, rng: &mut impl Rng) -> Vec<f64> {
    if errors <= 0.0 || w.len() < 2 {
        return w.to_vec();
    }
    (0..w.len())
        .map(|i| {
            if rng.random::<f64>() < errors {
                let mut j = rng.random_range(0..w.len() - 1);
                if j >= i {
                    j += 1;
                }
                w[j]
            } else {
                w[i]
            }
        })
        .collect()
}
