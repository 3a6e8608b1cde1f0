//! The study's declared plan beside its game: how each condition teaches, the checks that
//! make sure participants understood and paid attention, the exclusion rules fixed before
//! the data come in, and the hypotheses with the analysis that tests them. Plain values,
//! validated by `file.rs` from the study file.

use serde::Serialize;

/// How a condition teaches each round's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum TeachingMethod {
    /// The SCOT teaching set of complexity `complexity` (the paper's easy, medium, hard).
    Demonstrations { complexity: u8 },
    /// The score sheet: each agent's reward per kind and the step cost, kept visible in the
    /// game (the paper's explicit condition).
    ScoreSheet,
    /// No teaching: the round goes from its instructions straight to the game.
    None,
    /// As many demonstrations as the SCOT set of `complexity` has, of contexts drawn at
    /// random from that complexity's contexts (a seed per participant and round): shows
    /// whether machine teaching, not any demonstration, made the difference.
    Random { complexity: u8 },
    /// The SCOT set of `complexity` and the score sheet, kept visible in the game.
    DemonstrationsAndSheet { complexity: u8 },
}

impl TeachingMethod {
    /// The study file's word for the method.
    pub fn word(self) -> &'static str {
        match self {
            TeachingMethod::Demonstrations { .. } => "demonstrations",
            TeachingMethod::ScoreSheet => "score_sheet",
            TeachingMethod::None => "none",
            TeachingMethod::Random { .. } => "random",
            TeachingMethod::DemonstrationsAndSheet { .. } => "demonstrations_and_sheet",
        }
    }

    /// The complexity the method's demonstrations come from (the SCOT set's, or the pool
    /// the random ones are drawn from); `None` without demonstrations.
    pub fn complexity(self) -> Option<u8> {
        match self {
            TeachingMethod::Demonstrations { complexity } | TeachingMethod::Random { complexity } | TeachingMethod::DemonstrationsAndSheet { complexity } => Some(complexity),
            TeachingMethod::ScoreSheet | TeachingMethod::None => None,
        }
    }

    /// The complexity whose SCOT teaching set participants see (random draws show none).
    pub fn teaching_set(self) -> Option<u8> {
        match self {
            TeachingMethod::Demonstrations { complexity } | TeachingMethod::DemonstrationsAndSheet { complexity } => Some(complexity),
            _ => None,
        }
    }

    pub fn shows_demonstrations(self) -> bool {
        self.complexity().is_some()
    }

    pub fn shows_sheet(self) -> bool {
        matches!(self, TeachingMethod::ScoreSheet | TeachingMethod::DemonstrationsAndSheet { .. })
    }

    /// The order conditions are listed in: machine-taught sets by complexity first, then the
    /// controls. Fixed, so that a file's conditions always come out in the same order.
    pub fn rank(self) -> (u8, u8) {
        match self {
            TeachingMethod::Demonstrations { complexity } => (0, complexity),
            TeachingMethod::DemonstrationsAndSheet { complexity } => (1, complexity),
            TeachingMethod::Random { complexity } => (2, complexity),
            TeachingMethod::ScoreSheet => (3, 0),
            TeachingMethod::None => (4, 0),
        }
    }

    /// A phrase for pages and reports, e.g. "demonstrations, k = 2" or "score sheet".
    pub fn describe(self) -> String {
        match self {
            TeachingMethod::Demonstrations { complexity } => format!("demonstrations, k = {complexity}"),
            TeachingMethod::ScoreSheet => "score sheet".into(),
            TeachingMethod::None => "no teaching".into(),
            TeachingMethod::Random { complexity } => format!("random demonstrations from k = {complexity}"),
            TeachingMethod::DemonstrationsAndSheet { complexity } => format!("demonstrations, k = {complexity}, and the score sheet"),
        }
    }
}

/// The sections of the instructions, in the order they are shown: a comprehension item
/// names the one that explains its answer, shown again after a wrong answer.
pub const INSTRUCTION_SECTIONS: [(&str, &str); 5] = [
    ("table", "You and a robot clean up a table"),
    ("choosing", "You both choose at the same time"),
    ("collisions", "Same kind: you bump into each other"),
    ("score", "Every step counts"),
    ("plan", "What happens next"),
];

/// The position (1-based screen) of an instruction section.
pub fn instruction_screen(section: &str) -> Option<usize> {
    INSTRUCTION_SECTIONS.iter().position(|(id, _)| *id == section).map(|i| i + 1)
}

/// One multiple-choice question on the game's rules, asked after the practice.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ComprehensionItem {
    pub id: String,
    pub question: String,
    pub options: Vec<String>,
    /// Index into `options` of the correct answer.
    pub correct: usize,
    /// The instruction section (`INSTRUCTION_SECTIONS`) that explains the answer.
    pub section: String,
}

/// The comprehension check: every item answered correctly within `max_attempts`
/// attempts, or the participant is screened out and asked to return the submission.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Comprehension {
    pub items: Vec<ComprehensionItem>,
    pub max_attempts: u32,
    /// The platform's completion code for screened-out participants, when it has one.
    pub screened_out_code: Option<String>,
}

/// What a participant's measure is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Bound {
    /// Excluded when the measure is at least this count.
    AtLeast(u32),
    /// Excluded when the measure is below this number.
    Below(f64),
    /// Excluded when the measure is true.
    Flag,
}

/// The measures an exclusion rule may use: what the server records of every participant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ExclusionMeasure {
    /// Attention items of the questionnaire answered outside their passing answers (count).
    AttentionFailed,
    /// Minutes from consent to the end of the questionnaire.
    StudyMinutes,
    /// The median decision time over the turns of the round games, in milliseconds.
    MedianDecisionMs,
    /// The same answer on every questionnaire item (reversed ones included).
    Straightlining,
    /// A demonstration of a round with no complete play recorded.
    UnwatchedDemonstration,
    /// The fastest strategy answer, in milliseconds from the question's page to the answer.
    FastestStrategyMs,
}

impl ExclusionMeasure {
    pub const ALL: [ExclusionMeasure; 6] = [
        ExclusionMeasure::AttentionFailed,
        ExclusionMeasure::StudyMinutes,
        ExclusionMeasure::MedianDecisionMs,
        ExclusionMeasure::Straightlining,
        ExclusionMeasure::UnwatchedDemonstration,
        ExclusionMeasure::FastestStrategyMs,
    ];

    pub fn word(self) -> &'static str {
        match self {
            ExclusionMeasure::AttentionFailed => "attention_failed",
            ExclusionMeasure::StudyMinutes => "study_minutes",
            ExclusionMeasure::MedianDecisionMs => "median_decision_ms",
            ExclusionMeasure::Straightlining => "straightlining",
            ExclusionMeasure::UnwatchedDemonstration => "unwatched_demonstration",
            ExclusionMeasure::FastestStrategyMs => "fastest_strategy_ms",
        }
    }

    pub fn parse(word: &str) -> Option<ExclusionMeasure> {
        Self::ALL.into_iter().find(|m| m.word() == word)
    }

    /// The bound's key in the study file: `at_least` for counts, `below` for numbers, none
    /// for flags.
    pub fn bound_key(self) -> Option<&'static str> {
        match self {
            ExclusionMeasure::AttentionFailed => Some("at_least"),
            ExclusionMeasure::StudyMinutes | ExclusionMeasure::MedianDecisionMs | ExclusionMeasure::FastestStrategyMs => Some("below"),
            ExclusionMeasure::Straightlining | ExclusionMeasure::UnwatchedDemonstration => None,
        }
    }

    /// The measure in words, for the guide, the codebook and the pre-registration.
    pub fn describe(self) -> &'static str {
        match self {
            ExclusionMeasure::AttentionFailed => "the number of attention items of the questionnaire answered outside their passing answers",
            ExclusionMeasure::StudyMinutes => "the minutes from consent to the end of the questionnaire",
            ExclusionMeasure::MedianDecisionMs => "the median decision time over the turns of the round games, in milliseconds",
            ExclusionMeasure::Straightlining => "the same answer on every questionnaire item, reversed items included",
            ExclusionMeasure::UnwatchedDemonstration => "a demonstration of a round with no complete play recorded",
            ExclusionMeasure::FastestStrategyMs => "the fastest strategy answer, in milliseconds from its page to the answer",
        }
    }
}

/// A rule that excludes a participant from the analysis, applied to everyone alike when they
/// finish.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExclusionRule {
    pub id: String,
    /// In plain language, as the dashboard, the exports and the pre-registration show it.
    pub reason: String,
    pub measure: ExclusionMeasure,
    pub bound: Bound,
}

impl ExclusionRule {
    /// Whether a measured value breaks the rule (a flag is 1.0 when true).
    pub fn breaks(&self, value: f64) -> bool {
        match self.bound {
            Bound::AtLeast(n) => value >= n as f64,
            Bound::Below(b) => value < b,
            Bound::Flag => value >= 1.0,
        }
    }

    /// The bound in words, e.g. "at least 2" or "below 400".
    pub fn bound_text(&self) -> String {
        match self.bound {
            Bound::AtLeast(n) => format!("at least {n}"),
            Bound::Below(b) => format!("below {b}"),
            Bound::Flag => "true".into(),
        }
    }
}

/// What a hypothesis compares.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", content = "scales", rename_all = "snake_case")]
pub enum Measure {
    /// Each participant's mean performance ratio over the round games.
    PerformanceRatio,
    /// Each participant's share of correct strategy answers.
    StrategyAccuracy,
    /// Each participant's mean of one or more questionnaire scales (reversed items reversed).
    Scales(Vec<String>),
}

impl Measure {
    pub fn describe(&self) -> String {
        match self {
            Measure::PerformanceRatio => "performance ratio".into(),
            Measure::StrategyAccuracy => "strategy accuracy".into(),
            Measure::Scales(s) if s.len() == 1 => format!("{} scale", s[0]),
            Measure::Scales(s) => format!("mean of the {} scales", s.join(", ")),
        }
    }
}

/// A directional comparison: `better` (conditions, equally weighted) against each of the
/// groups of `than`. One group: a one-sided Welch-type contrast. Several: an
/// intersection-union test, every comparison one-sided and the hypothesis's p the largest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hypothesis {
    pub id: String,
    pub claim: String,
    pub measure: Measure,
    pub better: Vec<String>,
    pub than: Vec<Vec<String>>,
}

impl Hypothesis {
    /// The exact test in words, e.g. "mean(easy) > mean(medium) and mean(easy) > mean(hard)".
    pub fn test_text(&self) -> String {
        let group = |g: &[String]| if g.len() == 1 { g[0].clone() } else { format!("mean({})", g.join(", ")) };
        let a = group(&self.better);
        let parts: Vec<String> = self.than.iter().map(|b| format!("{a} > {}", group(b))).collect();
        if parts.len() == 1 {
            format!("{} (Welch-type contrast of condition means, one-sided)", parts[0])
        } else {
            format!("{} (intersection-union test: each comparison one-sided, p = the largest)", parts.join(" and "))
        }
    }
}

/// How a family of hypotheses is corrected for multiple testing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Correction {
    Holm,
    Bonferroni,
    None,
}

impl Correction {
    pub fn word(self) -> &'static str {
        match self {
            Correction::Holm => "holm",
            Correction::Bonferroni => "bonferroni",
            Correction::None => "none",
        }
    }
    pub fn parse(word: &str) -> Option<Correction> {
        [Correction::Holm, Correction::Bonferroni, Correction::None].into_iter().find(|c| c.word() == word)
    }
}

/// The analysis the hypotheses are tested by.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AnalysisPlan {
    pub alpha: f64,
    pub correction: Correction,
}

impl Default for AnalysisPlan {
    fn default() -> Self {
        AnalysisPlan { alpha: 0.05, correction: Correction::Holm }
    }
}

/// The sample the study plans to collect, declared before the data come in (`[sample]`):
/// what a pre-registration states as its sample size and stopping rule.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SamplePlan {
    /// Completers per condition (finished and not excluded) the study recruits for.
    pub per_condition: u32,
    /// When recruitment stops, in words.
    pub stopping_rule: String,
}
