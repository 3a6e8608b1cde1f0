//! The study as defined, as plain Rust: the study file, the teaching bundle and the version
//! fingerprint, condition assignment, the round order (a balanced Latin square), the stages
//! a participant moves through, a turn's logic, and the measures of one game (fluency, the
//! performance ratio). Statistics across participants are in `analysis`.

pub mod bundle;
pub mod exclusions;
pub mod file;
pub mod plan;
pub mod random_draw;
pub mod selection;
pub mod size;
pub mod turn;
pub mod version;
pub mod words;

pub use file::{Condition, Configuration, DemographicKind, EXPLICIT, Study, StudyFileError, SurveyItem};

use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

/// A demographic choice that asks the participant to describe themselves ("Prefer to
/// self-describe"): the consent page shows a text box with it, whose answer is stored beside
/// the choice as `<id>_description`.
pub fn asks_for_description(choice: &str) -> bool {
    let c = choice.to_ascii_lowercase();
    c.contains("self-describe") || c.contains("self describe")
}

/// The key of a self-description beside the answer of demographic `id`.
pub fn description_key(id: &str) -> String {
    format!("{id}_description")
}

/// The longest self-description kept, in characters.
pub const DEMOGRAPHIC_DESCRIPTION_MAX_CHARS: usize = 100;

/// Picks the condition with the fewest counted participants; ties at random.
/// `counts[i]` is the number of completed or recently active participants in condition `i`.
pub fn assign_condition(counts: &[u64], rng: &mut impl Rng) -> usize {
    let min = *counts.iter().min().expect("at least one condition");
    let tied: Vec<usize> = (0..counts.len()).filter(|&i| counts[i] == min).collect();
    tied[rng.random_range(0..tied.len())]
}

/// A balanced Latin square (Williams design): every item appears once in each position and
/// follows every other item equally often. `n` rows for even `n`, `2n` for odd `n`.
pub fn balanced_latin_square(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return Vec::new();
    }
    // First row 0, 1, n-1, 2, n-2, ...; row r adds r to every entry.
    let mut first = Vec::with_capacity(n);
    let (mut lo, mut hi) = (1usize, n - 1);
    first.push(0);
    for j in 1..n {
        if j % 2 == 1 {
            first.push(lo);
            lo += 1;
        } else {
            first.push(hi);
            hi -= 1;
        }
    }
    let mut rows: Vec<Vec<usize>> = (0..n).map(|r| first.iter().map(|&x| (x + r) % n).collect()).collect();
    if n % 2 == 1 {
        let reversed: Vec<Vec<usize>> = rows.iter().map(|r| r.iter().rev().cloned().collect()).collect();
        rows.extend(reversed);
    }
    rows
}

/// The order of the strategy options for one participant: seeded, so a reload shows the same.
pub fn shuffled_options(n: usize, seed: u64) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    v.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    v
}

/// Where a participant is. Rounds are numbered from 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Instructions,
    Practice,
    /// The comprehension check after the practice, when the study declares one.
    Comprehension,
    Teaching,
    Game,
    Strategy,
    Survey,
    Completion,
    Done,
    /// Failed every attempt of the comprehension check: asked to return the submission.
    ScreenedOut,
}

impl Stage {
    /// Every stage, in the order a participant goes through them (a screened-out participant
    /// leaves after the comprehension check).
    pub const ALL: [Stage; 10] = [
        Stage::Instructions,
        Stage::Practice,
        Stage::Comprehension,
        Stage::Teaching,
        Stage::Game,
        Stage::Strategy,
        Stage::Survey,
        Stage::Completion,
        Stage::Done,
        Stage::ScreenedOut,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Instructions => "instructions",
            Stage::Practice => "practice",
            Stage::Comprehension => "comprehension",
            Stage::Teaching => "teaching",
            Stage::Game => "game",
            Stage::Strategy => "strategy",
            Stage::Survey => "survey",
            Stage::Completion => "completion",
            Stage::Done => "done",
            Stage::ScreenedOut => "screened_out",
        }
    }
    pub fn parse(s: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|st| st.as_str() == s)
    }
    pub fn has_round(self) -> bool {
        matches!(self, Stage::Teaching | Stage::Game | Stage::Strategy)
    }
    /// Whether the participant left the study for good at this stage (finished or screened out).
    pub fn is_final(self) -> bool {
        matches!(self, Stage::Done | Stage::ScreenedOut)
    }
}

/// Which part of the study a participant enrolled in: the pilot or the live study (people,
/// as the experimenter switched it), or a simulated participant (a bot). Balance is kept
/// within a phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Pilot,
    Live,
    Simulated,
}

impl Phase {
    pub const ALL: [Phase; 3] = [Phase::Pilot, Phase::Live, Phase::Simulated];

    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Pilot => "pilot",
            Phase::Live => "live",
            Phase::Simulated => "simulated",
        }
    }
    pub fn parse(s: &str) -> Option<Phase> {
        Phase::ALL.into_iter().find(|p| p.as_str() == s)
    }
}

/// A participant's position: the stage, and the round for round stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Position {
    pub stage: Stage,
    pub round: u32,
}

/// The steps of a study that vary with its file: how many rounds each participant plays, and
/// whether a comprehension check follows the practice.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Flow {
    pub rounds: u32,
    pub comprehension: bool,
}

impl Position {
    /// Where the participant goes after finishing the current step.
    pub fn next(self, flow: Flow) -> Position {
        let at = |stage, round| Position { stage, round };
        match self.stage {
            Stage::Instructions => at(Stage::Practice, 0),
            Stage::Practice if flow.comprehension => at(Stage::Comprehension, 0),
            Stage::Practice | Stage::Comprehension => at(Stage::Teaching, 0),
            Stage::Teaching => at(Stage::Game, self.round),
            Stage::Game => at(Stage::Strategy, self.round),
            Stage::Strategy if self.round + 1 < flow.rounds => at(Stage::Teaching, self.round + 1),
            Stage::Strategy => at(Stage::Survey, 0),
            Stage::Survey => at(Stage::Completion, 0),
            Stage::Completion | Stage::Done => at(Stage::Done, 0),
            Stage::ScreenedOut => at(Stage::ScreenedOut, 0),
        }
    }

    /// How far through the study, 0..=1, for the progress bar.
    pub fn progress(self, flow: Flow) -> f64 {
        let before = 2 + u32::from(flow.comprehension);
        let rounds = flow.rounds;
        let total = before + 3 * rounds + 2;
        let done = match self.stage {
            Stage::Instructions => 0,
            Stage::Practice => 1,
            Stage::Comprehension => 2,
            Stage::Teaching => before + 3 * self.round,
            Stage::Game => before + 1 + 3 * self.round,
            Stage::Strategy => before + 2 + 3 * self.round,
            Stage::Survey => before + 3 * rounds,
            Stage::Completion => before + 1 + 3 * rounds,
            Stage::Done | Stage::ScreenedOut => total,
        };
        done as f64 / total as f64
    }
}

/// One played turn as the fluency measures need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnRecord {
    pub human_idle: bool,
    pub robot_idle: bool,
    pub collision: bool,
    pub decision_ms: Option<f64>,
}

/// Turn-based fluency measures adapted from Hoffman (2019).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fluency {
    pub human_idle_share: f64,
    pub robot_idle_share: f64,
    /// Share of turns where both agents acted (picked, collision or not).
    pub concurrent_share: f64,
    pub collisions: u32,
    pub mean_decision_ms: Option<f64>,
}

pub fn fluency(turns: &[TurnRecord]) -> Fluency {
    let n = turns.len().max(1) as f64;
    let share = |f: &dyn Fn(&TurnRecord) -> bool| turns.iter().filter(|t| f(t)).count() as f64 / n;
    let times: Vec<f64> = turns.iter().filter_map(|t| t.decision_ms).collect();
    Fluency {
        human_idle_share: share(&|t| t.human_idle),
        robot_idle_share: share(&|t| t.robot_idle),
        concurrent_share: share(&|t| !t.human_idle && !t.robot_idle),
        collisions: turns.iter().filter(|t| t.collision).count() as u32,
        mean_decision_ms: (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64),
    }
}

/// Performance ratio: team score over the optimal score (positive by study-file validation).
pub fn performance_ratio(score: f64, optimal: f64) -> f64 {
    score / optimal
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::needless_range_loop, reason = "a square's cells are indexed by row and column")]
    fn williams_square_is_latin_and_balanced() {
        for n in 2..=7 {
            let sq = balanced_latin_square(n);
            assert_eq!(sq.len(), if n % 2 == 0 { n } else { 2 * n });
            for row in &sq {
                let mut r = row.clone();
                r.sort();
                assert_eq!(r, (0..n).collect::<Vec<_>>());
            }
            for pos in 0..n {
                let mut col: Vec<usize> = sq.iter().map(|r| r[pos]).collect();
                col.sort();
                let per = sq.len() / n;
                for (i, v) in (0..n).flat_map(|v| std::iter::repeat_n(v, per)).enumerate() {
                    assert_eq!(col[i], v, "column {pos} of n={n}");
                }
            }
            // Carry-over balance: each ordered pair (a, b), a != b, adjacent equally often.
            let mut pairs = vec![vec![0; n]; n];
            for row in &sq {
                for w in row.windows(2) {
                    pairs[w[0]][w[1]] += 1;
                }
            }
            let expect = pairs[0][1];
            for a in 0..n {
                for b in 0..n {
                    if a != b {
                        assert_eq!(pairs[a][b], expect, "pair ({a},{b}) n={n}");
                    }
                }
            }
        }
    }

    #[test]
    fn assignment_goes_to_the_smallest_condition() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert_eq!(assign_condition(&[3, 1, 2, 2], &mut rng), 1);
        let mut seen = [0; 4];
        for _ in 0..400 {
            seen[assign_condition(&[0, 0, 0, 0], &mut rng)] += 1;
        }
        assert!(seen.iter().all(|&s| s > 60), "ties are random: {seen:?}");
    }

    #[test]
    fn stages_run_in_order() {
        let mut p = Position { stage: Stage::Practice, round: 0 };
        let mut seen = vec![];
        while p.stage != Stage::Done {
            seen.push((p.stage.as_str(), p.round));
            p = p.next(Flow { rounds: 2, comprehension: false });
        }
        assert_eq!(seen, [("practice", 0), ("teaching", 0), ("game", 0), ("strategy", 0), ("teaching", 1), ("game", 1), ("strategy", 1), ("survey", 0), ("completion", 0)]);
    }

    #[test]
    fn a_comprehension_check_comes_between_the_practice_and_the_first_round() {
        let flow = Flow { rounds: 1, comprehension: true };
        let mut p = Position { stage: Stage::Instructions, round: 0 };
        let mut seen = vec![];
        while p.stage != Stage::Done {
            seen.push(p.stage.as_str());
            let next = p.next(flow);
            assert!(next.progress(flow) > p.progress(flow), "{p:?} -> {next:?}");
            p = next;
        }
        assert_eq!(seen, ["instructions", "practice", "comprehension", "teaching", "game", "strategy", "survey", "completion"]);
        let out = Position { stage: Stage::ScreenedOut, round: 0 };
        assert_eq!(out.next(flow), out);
        assert!(Stage::ScreenedOut.is_final() && Stage::Done.is_final() && !Stage::Comprehension.is_final());
        assert_eq!(Stage::parse("screened_out"), Some(Stage::ScreenedOut));
    }

    #[test]
    fn fluency_counts_shares() {
        let t = |h, r, c| TurnRecord { human_idle: h, robot_idle: r, collision: c, decision_ms: Some(100.0) };
        let f = fluency(&[t(true, false, false), t(false, false, true), t(false, false, false), t(false, true, false)]);
        assert_eq!(f.human_idle_share, 0.25);
        assert_eq!(f.robot_idle_share, 0.25);
        assert_eq!(f.concurrent_share, 0.5);
        assert_eq!(f.collisions, 1);
        assert_eq!(f.mean_decision_ms, Some(100.0));
    }

    #[test]
    fn shuffle_is_seeded() {
        assert_eq!(shuffled_options(4, 7), shuffled_options(4, 7));
        let mut s = shuffled_options(4, 7);
        s.sort();
        assert_eq!(s, vec![0, 1, 2, 3]);
    }
}
