//! How large a study's teaching problem is, from the study file alone, before anything is
//! computed: `teach` and `serve` refuse a study beyond the bounds at once, with the
//! configuration and its size, instead of filling the memory for minutes (a table of
//! `{ duck = 200, lego = 200, cup = 200 }` with horizon 6 needs tens of gigabytes).
//!
//! The teaching sets of configuration `c` at complexity `k` solve the game on one table that
//! holds the game context and every context of at most `k` objects of each kind
//! (`Solver::covering`): `prod_i (max(k, game_i) + 1)` counts times `max(n k, horizon) + 1`
//! steps left, each state with its value, policy and feature expectations (`2n + 1` numbers).
//! The table is solved for the robot's weights, then once for each learner evaluated: the
//! greedy cover's, and in a completion round one per candidate context. The estimate counts
//! one completion round, so it is a floor of the work, never more than what is done.

use super::{Configuration, Study};
use crate::game::Kinds;

/// Default bound on the states of one table: about 270 MB for three kinds (two tables of
/// value, policy and seven feature expectations alive at once).
pub const DEFAULT_MAX_STATES: u64 = 2_000_000;

/// Default bound on the joint actions evaluated over all teaching sets: a few minutes of `teach`.
pub const DEFAULT_MAX_WORK: u64 = 20_000_000_000;

/// The bounds a study is held to: the study file's `max_teaching_states` and
/// `max_teaching_work` under `[study]` (the file, not a flag: `teach` and `serve` must agree
/// on which studies can be computed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bounds {
    pub max_states: u64,
    pub max_work: u64,
}

impl Bounds {
    pub fn of(study: &Study) -> Self {
        Bounds { max_states: study.max_teaching_states, max_work: study.max_teaching_work }
    }
}

/// The size of the teaching problem of one configuration at one complexity.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LevelSize {
    pub configuration: String,
    pub k: u8,
    /// States of the table the game is solved on.
    pub states: u64,
    /// Candidate contexts (every context of at most `k` objects of each kind).
    pub contexts: u64,
    /// Joint actions evaluated: one solve per learner, at least `2 + contexts` solves.
    pub work: u64,
}

/// The whole study's teaching problem: every configuration at every complexity up to `k_max`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Estimate {
    pub levels: Vec<LevelSize>,
    /// The game context and horizon of each configuration, as the message names them.
    games: Vec<(String, String)>,
    /// Bytes of one table state: its value, its policy and its feature expectations.
    bytes_per_state: u64,
}

impl Estimate {
    pub fn work(&self) -> u64 {
        self.levels.iter().fold(0u64, |a, l| a.saturating_add(l.work))
    }

    /// The level with the largest table.
    pub fn largest(&self) -> Option<&LevelSize> {
        self.levels.iter().max_by_key(|l| (l.states, l.k))
    }

    fn game_of(&self, configuration: &str) -> &str {
        self.games.iter().find(|(c, _)| c == configuration).map(|(_, g)| g.as_str()).unwrap_or("")
    }

    /// Refuses the study when a table or the work is beyond the bounds.
    pub fn check(&self, bounds: Bounds) -> Result<(), TooLarge> {
        if let Some(l) = self.largest().filter(|l| l.states > bounds.max_states) {
            return Err(TooLarge::States {
                configuration: l.configuration.clone(),
                k: l.k,
                game: self.game_of(&l.configuration).to_string(),
                states: l.states,
                bytes: l.states.saturating_mul(self.bytes_per_state).saturating_mul(2),
                bound: bounds.max_states,
            });
        }
        if self.work() > bounds.max_work {
            let l = self.levels.iter().max_by_key(|l| l.work).expect("work above a bound has a level");
            return Err(TooLarge::Work {
                configuration: l.configuration.clone(),
                k: l.k,
                game: self.game_of(&l.configuration).to_string(),
                states: l.states,
                contexts: l.contexts,
                work: self.work(),
                bound: bounds.max_work,
            });
        }
        Ok(())
    }
}

/// The teaching problem of every configuration up to complexity `k_max`, from the file alone:
/// arithmetic, no table is built.
pub fn estimate(study: &Study, k_max: u8) -> Estimate {
    estimate_of(&study.kinds, &study.practice, &study.configurations, k_max)
}

/// `estimate` of a study's parts, as the study file is read (before any game is solved). The
/// practice is played, never taught: its level (k = 0) is its game's table alone.
pub fn estimate_of(kinds: &Kinds, practice: &Configuration, configurations: &[Configuration], k_max: u8) -> Estimate {
    let n = kinds.len() as u32;
    let dim = kinds.feature_dim() as u64;
    let joint_actions = u64::from(n + 1).pow(2);
    let mut levels = Vec::new();
    let mut games = Vec::new();
    for (cfg, taught) in std::iter::once((practice, false)).chain(configurations.iter().map(|c| (c, true))) {
        let counts: Vec<String> = kinds.names().iter().zip(&cfg.game.counts.0).map(|(kind, c)| format!("{kind} {c}")).collect();
        games.push((cfg.name.clone(), format!("{}, horizon {}", counts.join(", "), cfg.game.horizon)));
        for k in if taught { 1..=k_max } else { 0..=0 } {
            let counts = cfg.game.counts.0.iter().fold(1u64, |a, &c| a.saturating_mul(u64::from(c.max(k)) + 1));
            let steps = u64::from(cfg.game.horizon.max(n * u32::from(k))) + 1;
            let states = counts.saturating_mul(steps);
            let contexts = (u64::from(k) + 1).saturating_pow(n) - 1;
            // The practice's table is solved once, for the robot.
            let solves = if taught { contexts.saturating_add(2) } else { 1 };
            let work = states.saturating_mul(joint_actions).saturating_mul(solves);
            levels.push(LevelSize { configuration: cfg.name.clone(), k, states, contexts, work });
        }
    }
    Estimate { levels, games, bytes_per_state: 8 * dim + 8 + 8 }
}

impl TooLarge {
    /// The configuration named.
    pub fn configuration(&self) -> &str {
        match self {
            TooLarge::States { configuration, .. } | TooLarge::Work { configuration, .. } => configuration,
        }
    }
}

/// Where in the teaching problem: a complexity, or the game alone (k = 0, the practice).
fn at(k: u8) -> String {
    if k == 0 { "on its own".into() } else { format!("at k = {k}") }
}

/// A study whose teaching problem is beyond the bounds.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TooLarge {
    #[error(
        "the teaching problem of configuration {configuration} (game {game}) is too large: {} its game table has {} states (about {} of memory), beyond the bound of {} states. Make the game context or its horizon smaller, lower k_max, or raise the bound with `max_teaching_states` under [study]",
        at(*k),
        thousands(*states),
        human_bytes(*bytes),
        thousands(*bound)
    )]
    States { configuration: String, k: u8, game: String, states: u64, bytes: u64, bound: u64 },
    #[error(
        "the teaching sets of this study are too much work: about {} joint actions to evaluate, beyond the bound of {}; the most is configuration {configuration} (game {game}) {}, with {} states and {} candidate contexts. Make the game context smaller, lower k_max, or raise the bound with `max_teaching_work` under [study]",
        thousands(*work),
        thousands(*bound),
        at(*k),
        thousands(*states),
        thousands(*contexts)
    )]
    Work { configuration: String, k: u8, game: String, states: u64, contexts: u64, work: u64, bound: u64 },
}

/// 56869206 as 56,869,206.
pub fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

fn human_bytes(b: u64) -> String {
    match b {
        b if b >= 1 << 30 => format!("{:.1} GB", b as f64 / (1u64 << 30) as f64),
        b if b >= 1 << 20 => format!("{:.0} MB", b as f64 / (1u64 << 20) as f64),
        b => format!("{:.0} KB", b as f64 / 1024.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> Study {
        Study::from_path(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/study.toml"))).unwrap()
    }

    /// The table `Solver::covering` builds for a level is the one estimated: the estimate
    /// counts what is computed, not a guess of it.
    #[test]
    fn the_estimated_table_is_the_solvers_table() {
        let study = shipped();
        let e = estimate(&study, study.k_max);
        for cfg in &study.configurations {
            for k in 1..=study.k_max {
                let contexts = crate::teaching::contexts_of_complexity(&study.kinds, k);
                let solver = crate::game::Solver::covering(contexts.iter().chain([&cfg.game]));
                let level = e.levels.iter().find(|l| l.configuration == cfg.name && l.k == k).unwrap();
                assert_eq!((level.states, level.contexts), (solver.state_count() as u64, contexts.len() as u64), "{} at k = {k}", cfg.name);
            }
        }
    }

    #[test]
    fn the_shipped_study_is_within_the_default_bounds() {
        let study = shipped();
        assert_eq!(Bounds::of(&study), Bounds { max_states: DEFAULT_MAX_STATES, max_work: DEFAULT_MAX_WORK });
        estimate(&study, study.k_max).check(Bounds::of(&study)).unwrap();
    }

    /// The table: three kinds, 200 of each, horizon 6.
    fn two_hundred_of_three_kinds() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/study.toml"))
            .unwrap()
            .replace("kinds = [\"duck\", \"lego\"]", "kinds = [\"duck\", \"lego\", \"cup\"]")
            .replace("weights = [1, 1, 1, 1, -0.5]", "weights = [1, 1, 1, 1, 1, 1, -0.5]")
            .replace("game = { duck = 2, lego = 1 }", "game = { duck = 2, lego = 1, cup = 1 }")
            .replace("weights = [3, 1, 1, 3, -1]", "weights = [3, 1, 1, 1, 3, 1, -1]")
            .replace("weights = [-1, 1, 3, 2, -1]", "weights = [-1, 1, 1, 3, 2, 1, -1]")
            .replace("weights = [2, 2, -2, -2, -0.5]", "weights = [2, 2, 2, -2, -2, -2, -0.5]")
            .replace("weights = [-2, -2, 2, 2, -0.5]", "weights = [-2, -2, -2, 2, 2, 2, -0.5]")
            .replacen("game = { duck = 3, lego = 3 }", "game = { duck = 200, lego = 200, cup = 200 }", 1)
            .replace("game = { duck = 3, lego = 3 }", "game = { duck = 3, lego = 3, cup = 3 }")
    }

    /// Refused when the file is read, before any game is solved (reading it used to solve
    /// the 57-million-state game table first), at the configuration's game line.
    #[test]
    fn a_table_of_two_hundred_of_three_kinds_is_refused_at_once_with_its_configuration_and_size() {
        let text = two_hundred_of_three_kinds();
        let started = std::time::Instant::now();
        let err = Study::parse(&text).unwrap_err();
        assert!(started.elapsed() < std::time::Duration::from_secs(1), "{:?}", started.elapsed());
        assert_eq!(err.field, "configurations[0].game");
        assert_eq!(err.line, Some(text.lines().position(|l| l.contains("duck = 200")).unwrap() + 1));
        let states = 201u64.pow(3) * 13;
        for part in ["divide_by_kind", "duck 200, lego 200, cup 200, horizon 6", "at k = 4", &format!("{} states", thousands(states)), "2,000,000 states", "max_teaching_states"] {
            assert!(err.message.contains(part), "{part} in: {}", err.message);
        }
        // Raised in the file, the bound of states lets it through to the bound of work.
        let raised = text.replace("k_max = 4\n", "k_max = 4\nmax_teaching_states = 200000000\n");
        let err = Study::parse(&raised).unwrap_err();
        assert!(err.message.contains("too much work") && err.message.contains("max_teaching_work"), "{}", err.message);
    }

    #[test]
    fn the_largest_level_is_named_with_its_numbers() {
        let mut study = shipped();
        study.configurations[1].game = crate::game::Context::with_horizon(&study.kinds, vec![60, 60], 10).unwrap();
        let e = estimate(&study, study.k_max);
        let l = e.largest().unwrap();
        assert_eq!((l.configuration.as_str(), l.k, l.states, l.contexts), ("robot_leads", 4, 61 * 61 * 11, 24));
        let err = e.check(Bounds { max_states: 1000, max_work: u64::MAX }).unwrap_err();
        assert_eq!(err.configuration(), "robot_leads");
        assert!(e.check(Bounds { max_states: u64::MAX, max_work: 1000 }).is_err());
        e.check(Bounds { max_states: u64::MAX, max_work: u64::MAX }).unwrap();
    }

    #[test]
    fn thousands_are_grouped() {
        assert_eq!((thousands(0), thousands(999), thousands(1000), thousands(105_567_813)), ("0".into(), "999".into(), "1,000".into(), "105,567,813".into()));
    }
}
