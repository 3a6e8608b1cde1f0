//! The study file (`study.toml`): parsed, then validated into typed values. Every error
//! names the line and the field so a researcher can fix the file without reading code.

use super::plan::{
    AnalysisPlan, Bound, Comprehension, ComprehensionItem, Correction, ExclusionMeasure, ExclusionRule, Hypothesis, INSTRUCTION_SECTIONS, Measure, SamplePlan, TeachingMethod,
};
use crate::game::{Context, Gamma, Kinds, Solver, TIE_TOLERANCE, Weights};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::ops::Range;
use toml::Spanned;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", match line { Some(l) => format!("study file, line {l}, field `{field}`: {message}"), None => format!("study file, field `{field}`: {message}") })]
pub struct StudyFileError {
    pub line: Option<usize>,
    pub field: String,
    pub message: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStudy {
    study: RawHeader,
    /// `name = k` (demonstrations at complexity k) or `name = { method = "...", ... }`.
    conditions: Spanned<BTreeMap<String, Spanned<toml::Value>>>,
    practice: Spanned<RawConfiguration>,
    configurations: Spanned<Vec<Spanned<RawConfiguration>>>,
    #[serde(default)]
    demographics: Vec<Spanned<RawDemographic>>,
    survey: Spanned<RawSurvey>,
    checks: Option<Spanned<RawChecks>>,
    #[serde(default)]
    exclusions: Vec<Spanned<RawExclusion>>,
    #[serde(default)]
    hypotheses: Vec<Spanned<RawHypothesis>>,
    analysis: Option<Spanned<RawAnalysis>>,
    sample: Option<Spanned<RawSample>>,
    /// `parameter = number | "distribution"`: how the simulated participants differ.
    simulate: Option<Spanned<BTreeMap<String, Spanned<toml::Value>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawChecks {
    max_attempts: Option<Spanned<i64>>,
    #[serde(default)]
    screened_out_code: String,
    #[serde(default)]
    comprehension: Vec<Spanned<RawComprehension>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawComprehension {
    id: String,
    question: String,
    options: Vec<String>,
    correct: Option<String>,
    section: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExclusion {
    id: String,
    reason: String,
    measure: String,
    below: Option<toml::Value>,
    at_least: Option<toml::Value>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHypothesis {
    id: String,
    claim: String,
    measure: toml::Value,
    better: Vec<String>,
    than: Option<Vec<String>>,
    than_each: Option<Vec<toml::Value>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAnalysis {
    alpha: Option<f64>,
    correction: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSample {
    per_condition: i64,
    stopping_rule: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHeader {
    title: String,
    kinds: Spanned<Vec<String>>,
    #[serde(default = "one")]
    gamma: Spanned<f64>,
    #[serde(default = "default_epsilon")]
    epsilon: Spanned<f64>,
    #[serde(default = "default_k_max")]
    k_max: Spanned<i64>,
    #[serde(default = "default_window")]
    active_window_minutes: Spanned<i64>,
    #[serde(default)]
    completion_url: String,
    #[serde(default = "default_minutes")]
    estimated_minutes: i64,
    consent: Spanned<String>,
    #[serde(default)]
    accept_teaching_loss: bool,
    max_teaching_states: Option<Spanned<i64>>,
    max_teaching_work: Option<Spanned<i64>>,
    #[serde(default = "default_min_step_ms")]
    min_step_ms: Spanned<i64>,
    #[serde(default)]
    debrief: String,
    #[serde(default)]
    lab_mode: bool,
    /// Absent: required when the completion URL is a platform's (Prolific's).
    require_platform_id: Option<Spanned<toml::Value>>,
    bonus: Option<Spanned<RawBonus>>,
}

fn default_min_step_ms() -> Spanned<i64> {
    Spanned::new(0..0, 500)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBonus {
    per_ratio_point: f64,
    cap: f64,
}

fn one() -> Spanned<f64> {
    Spanned::new(0..0, 1.0)
}
fn default_epsilon() -> Spanned<f64> {
    Spanned::new(0..0, 1e-6)
}
fn default_k_max() -> Spanned<i64> {
    Spanned::new(0..0, 4)
}
fn default_window() -> Spanned<i64> {
    Spanned::new(0..0, 60)
}
fn default_minutes() -> i64 {
    20
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfiguration {
    name: Spanned<String>,
    weights: Spanned<Vec<f64>>,
    strategy: Spanned<String>,
    game: Spanned<BTreeMap<String, i64>>,
    horizon: Option<Spanned<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDemographic {
    id: String,
    label: String,
    kind: String,
    #[serde(default)]
    choices: Vec<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSurvey {
    min: i64,
    max: i64,
    #[serde(default)]
    min_label: String,
    #[serde(default)]
    max_label: String,
    items: Vec<Spanned<RawItem>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawItem {
    id: String,
    #[serde(default)]
    scale: String,
    text: String,
    #[serde(default)]
    reverse: bool,
    attention: Option<RawAttention>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAttention {
    pass: Vec<i64>,
}

/// A reward configuration: a named weight vector, its strategy sentence and its game.
#[derive(Debug, Clone, PartialEq)]
pub struct Configuration {
    pub name: String,
    pub weights: Weights,
    pub strategy: String,
    pub game: Context,
}

/// A between-subjects condition: a name and how it teaches.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Condition {
    pub name: String,
    pub method: TeachingMethod,
}

impl Condition {
    /// The complexity of the SCOT teaching set the condition shows, if it shows one.
    pub fn complexity(&self) -> Option<u8> {
        self.method.teaching_set()
    }
    /// The score sheet without demonstrations: the paper's explicit condition.
    pub fn is_explicit(&self) -> bool {
        self.method == TeachingMethod::ScoreSheet
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DemographicKind {
    Number,
    Choice(Vec<String>),
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Demographic {
    pub id: String,
    pub label: String,
    pub kind: DemographicKind,
}

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct SurveyItem {
    pub id: String,
    /// Empty for an attention item, which counts in no scale.
    pub scale: String,
    pub text: String,
    pub reverse: bool,
    /// An attention item's passing answers (an instructed response, or the plausible answers
    /// to a nonsensical statement); `None` for the items of the scales.
    pub attention: Option<Vec<i64>>,
}

impl SurveyItem {
    pub fn is_attention(&self) -> bool {
        self.attention.is_some()
    }
    /// Whether an answer to an attention item passes (always true for a scale's item).
    pub fn passes(&self, answer: i64) -> bool {
        self.attention.as_ref().is_none_or(|p| p.contains(&answer))
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Survey {
    pub min: i64,
    pub max: i64,
    pub min_label: String,
    pub max_label: String,
    pub items: Vec<SurveyItem>,
}

impl Survey {
    /// Reverse items are scored `min + max - x` so that higher always means more of the scale.
    pub fn scored(&self, item: &SurveyItem, raw: i64) -> i64 {
        if item.reverse { self.min + self.max - raw } else { raw }
    }
    /// The scales in the order their first item appears (attention items belong to none).
    pub fn scales(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for i in self.items.iter().filter(|i| !i.is_attention()) {
            if !v.contains(&i.scale) {
                v.push(i.scale.clone());
            }
        }
        v
    }
}

/// The performance bonus of `[study.bonus]`: `per_ratio_point` for every point (0.01) of a
/// participant's mean performance ratio over their rounds, at most `cap`, in the platform's
/// currency. A ratio at or below 0 earns nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bonus {
    pub per_ratio_point: f64,
    pub cap: f64,
}

impl Bonus {
    /// The amount for a mean performance ratio, rounded down to a cent so that the sum paid
    /// never exceeds what the rule promises.
    pub fn amount(&self, mean_ratio: f64) -> f64 {
        if !mean_ratio.is_finite() || mean_ratio <= 0.0 {
            return 0.0;
        }
        let raw = (mean_ratio * 100.0 * self.per_ratio_point).min(self.cap);
        // The small epsilon keeps 0.29999999 (from binary floating point) at 0.30.
        ((raw * 100.0) + 1e-6).floor() / 100.0
    }
}

/// A validated study.
#[derive(Debug, Clone)]
pub struct Study {
    pub title: String,
    pub kinds: Kinds,
    pub gamma: Gamma,
    pub epsilon: f64,
    pub k_max: u8,
    /// Serve teaching sets whose learner loses more than `epsilon` (shown as a warning)
    /// instead of refusing the study.
    pub accept_teaching_loss: bool,
    /// The bounds on the teaching problem's size that `teach` and `serve` refuse a study
    /// beyond before computing anything (`size::Bounds`): states of one game table, joint
    /// actions evaluated in all.
    pub max_teaching_states: u64,
    pub max_teaching_work: u64,
    /// What `prolific_bonuses.csv` pays; none without a `[study.bonus]` table.
    pub bonus: Option<Bonus>,
    pub active_window_minutes: u32,
    pub completion_url: Option<String>,
    pub estimated_minutes: u32,
    pub consent: String,
    /// A demonstration counts as watched no sooner than its steps x this many milliseconds
    /// after it was served; 0 turns the check off.
    pub min_step_ms: u32,
    /// Shown on the completion page before any redirect; may be empty.
    pub debrief: String,
    /// A shared lab computer: the completion page ends the browser's session and shows the
    /// consent page to the next person after a short countdown.
    pub lab_mode: bool,
    /// In the live phase only people with a valid platform id may enrol (anonymous entry
    /// stays for pilots and the lab). By default when the completion URL is Prolific's.
    pub require_platform_id: bool,
    /// In `TeachingMethod::rank` order: machine-taught sets by complexity, then the controls.
    pub conditions: Vec<Condition>,
    pub practice: Configuration,
    pub configurations: Vec<Configuration>,
    pub demographics: Vec<Demographic>,
    pub survey: Survey,
    /// The comprehension check after the practice, when the file declares one.
    pub comprehension: Option<Comprehension>,
    /// Applied to every participant when they finish, in this order.
    pub exclusions: Vec<ExclusionRule>,
    /// The declared hypotheses, or the paper's H1-H3 for the file's conditions when it
    /// declares none (`hypotheses_declared` says which).
    pub hypotheses: Vec<Hypothesis>,
    pub hypotheses_declared: bool,
    pub analysis: AnalysisPlan,
    /// The declared sample size and stopping rule (`[sample]`), when the file has one.
    pub sample: Option<SamplePlan>,
    /// How `coteach simulate`'s bots differ (`[simulate]`; the defaults without one). Not
    /// part of the version: no participant sees it.
    pub simulate: crate::simulate::population::Population,
    /// SHA-256 of the file's bytes: ties a teaching bundle to the study it was computed for.
    pub hash: String,
}

/// The name of the score-sheet condition.
pub const EXPLICIT: &str = "explicit";

struct Lines<'a>(&'a str);

impl Lines<'_> {
    fn of(&self, span: &Range<usize>) -> Option<usize> {
        if span.start == 0 && span.end == 0 {
            return None;
        }
        Some(self.0[..span.start.min(self.0.len())].matches('\n').count() + 1)
    }
    fn err(&self, span: &Range<usize>, field: impl Into<String>, message: impl Into<String>) -> StudyFileError {
        StudyFileError { line: self.of(span), field: field.into(), message: message.into() }
    }
}

/// When line `line` (1-based) is the header of an array of tables (`[[configurations]]`):
/// the table as a field (`configurations[1]`) and its `name` or `id`, when it has one.
fn table_at(text: &str, line: usize) -> Option<(String, Option<String>)> {
    let lines: Vec<&str> = text.lines().collect();
    let header = lines.get(line - 1)?.trim();
    let table = header.strip_prefix("[[")?.strip_suffix("]]")?.trim();
    let index = lines[..line - 1].iter().filter(|l| l.trim() == header).count();
    let name = lines[line..].iter().take_while(|l| !l.trim_start().starts_with('[')).find_map(|l| {
        let (key, value) = l.split_once('=')?;
        matches!(key.trim(), "name" | "id").then(|| value.trim().trim_matches('"').to_string())
    });
    Some((format!("{table}[{index}]"), name))
}

fn is_identifier(s: &str) -> bool {
    !s.is_empty() && s.len() <= 64 && s.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
}

impl Study {
    pub fn from_path(path: &std::path::Path) -> Result<Self, StudyFileError> {
        Ok(Self::read(path)?.0)
    }

    /// The study and its file's text, as the server keeps it with the version.
    pub fn read(path: &std::path::Path) -> Result<(Self, String), StudyFileError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyFileError { line: None, field: "(file)".into(), message: format!("cannot read {}: {e}", path.display()) })?;
        Ok((Self::parse(&text)?, text))
    }

    pub fn parse(text: &str) -> Result<Self, StudyFileError> {
        let raw: RawStudy = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            let (field, message) = match line.and_then(|l| table_at(text, l)) {
                // A field missing from one of several `[[...]]` tables: say which one.
                Some((field, Some(name))) => (field, format!("{} (in the table named {name:?})", e.message())),
                Some((field, None)) => (field, e.message().to_string()),
                None => ("(syntax)".into(), e.message().to_string()),
            };
            StudyFileError { line, field, message }
        })?;
        let lines = Lines(text);
        let h = &raw.study;

        let kinds = Kinds::new(h.kinds.get_ref().clone()).map_err(|e| lines.err(&h.kinds.span(), "study.kinds", e.to_string()))?;
        let gamma = Gamma::new(*h.gamma.get_ref()).map_err(|e| lines.err(&h.gamma.span(), "study.gamma", e.to_string()))?;
        let epsilon = *h.epsilon.get_ref();
        if !(epsilon.is_finite() && epsilon >= 0.0) {
            return Err(lines.err(&h.epsilon.span(), "study.epsilon", "must be a number >= 0"));
        }
        let k_max = *h.k_max.get_ref();
        if !(1..=12).contains(&k_max) {
            return Err(lines.err(&h.k_max.span(), "study.k_max", format!("must be between 1 and 12, got {k_max}")));
        }
        let bound = |v: &Option<Spanned<i64>>, field: &str, default: u64| match v {
            None => Ok(default),
            Some(b) if *b.get_ref() >= 1 => Ok(*b.get_ref() as u64),
            Some(b) => Err(lines.err(&b.span(), field, format!("must be a whole number >= 1, got {}", b.get_ref()))),
        };
        let max_teaching_states = bound(&h.max_teaching_states, "study.max_teaching_states", super::size::DEFAULT_MAX_STATES)?;
        let max_teaching_work = bound(&h.max_teaching_work, "study.max_teaching_work", super::size::DEFAULT_MAX_WORK)?;
        let window = *h.active_window_minutes.get_ref();
        if !(1..=100_000).contains(&window) {
            return Err(lines.err(&h.active_window_minutes.span(), "study.active_window_minutes", "must be between 1 and 100000"));
        }
        if h.consent.get_ref().trim().is_empty() {
            return Err(lines.err(&h.consent.span(), "study.consent", "the consent text must not be empty"));
        }
        let min_step_ms = *h.min_step_ms.get_ref();
        if !(0..=60_000).contains(&min_step_ms) {
            return Err(lines.err(&h.min_step_ms.span(), "study.min_step_ms", "must be between 0 and 60000 milliseconds"));
        }
        let completion_url = match h.completion_url.trim() {
            "" => None,
            u if u.starts_with("https://") || u.starts_with("http://") => Some(u.to_string()),
            _ => return Err(lines.err(&(0..0), "study.completion_url", "must start with https:// or http://")),
        };

        let require_platform_id = match &h.require_platform_id {
            None => completion_url.as_deref().is_some_and(is_prolific),
            Some(v) => v.get_ref().as_bool().ok_or_else(|| lines.err(&v.span(), "study.require_platform_id", "must be true or false"))?,
        };

        let bonus = match &h.bonus {
            None => None,
            Some(b) => {
                let r = b.get_ref();
                let ok = |x: f64| x.is_finite() && (0.0..=10_000.0).contains(&x);
                if !ok(r.per_ratio_point) {
                    return Err(lines.err(&b.span(), "study.bonus.per_ratio_point", "must be an amount between 0 and 10000"));
                }
                if !ok(r.cap) {
                    return Err(lines.err(&b.span(), "study.bonus.cap", "must be an amount between 0 and 10000"));
                }
                Some(Bonus { per_ratio_point: r.per_ratio_point, cap: r.cap })
            }
        };

        let conditions = conditions(&lines, &raw.conditions, k_max)?;

        let practice = configuration(&lines, &kinds, raw.practice.get_ref(), "practice")?;
        let mut configurations = Vec::new();
        for (i, c) in raw.configurations.get_ref().iter().enumerate() {
            let cfg = configuration(&lines, &kinds, c.get_ref(), &format!("configurations[{i}]"))?;
            if configurations.iter().any(|o: &Configuration| o.name == cfg.name) || cfg.name == practice.name {
                return Err(lines.err(&c.get_ref().name.span(), format!("configurations[{i}].name"), format!("name {:?} is used twice", cfg.name)));
            }
            configurations.push(cfg);
        }
        if configurations.is_empty() {
            return Err(lines.err(&raw.configurations.span(), "configurations", "at least one configuration is needed"));
        }
        // Before any game is solved: a study too large is refused at once, at the game of the
        // configuration beyond the bounds.
        let bounds = super::size::Bounds { max_states: max_teaching_states, max_work: max_teaching_work };
        if let Err(e) = super::size::estimate_of(&kinds, &practice, &configurations, k_max as u8).check(bounds) {
            let (span, field) = match raw.configurations.get_ref().iter().position(|c| c.get_ref().name.get_ref() == e.configuration()) {
                Some(i) => (raw.configurations.get_ref()[i].get_ref().game.span(), format!("configurations[{i}].game")),
                None => (raw.practice.get_ref().game.span(), "practice.game".to_string()),
            };
            return Err(lines.err(&span, field, e.to_string()));
        }
        positive_optimum(&lines, gamma, &practice, raw.practice.get_ref(), "practice")?;
        for (i, (cfg, c)) in configurations.iter().zip(raw.configurations.get_ref()).enumerate() {
            positive_optimum(&lines, gamma, cfg, c.get_ref(), &format!("configurations[{i}]"))?;
        }

        let mut demographics = Vec::new();
        for (i, d) in raw.demographics.iter().enumerate() {
            let r = d.get_ref();
            let field = format!("demographics[{i}]");
            if !is_identifier(&r.id) {
                return Err(lines.err(&d.span(), format!("{field}.id"), "ids are lower-case words"));
            }
            let kind = match (r.kind.as_str(), r.choices.is_empty()) {
                ("number", true) => DemographicKind::Number,
                ("choice", false) => DemographicKind::Choice(r.choices.clone()),
                _ => return Err(lines.err(&d.span(), format!("{field}.kind"), "use kind = \"number\", or kind = \"choice\" with a list of choices")),
            };
            demographics.push(Demographic { id: r.id.clone(), label: r.label.clone(), kind });
        }

        let s = raw.survey.get_ref();
        if s.min >= s.max {
            return Err(lines.err(&raw.survey.span(), "survey.min", "min must be smaller than max"));
        }
        let mut items: Vec<SurveyItem> = Vec::new();
        for (i, it) in s.items.iter().enumerate() {
            let r = it.get_ref();
            let field = format!("survey.items[{i}]");
            if !is_identifier(&r.id) {
                return Err(lines.err(&it.span(), format!("{field}.id"), "ids are lower-case words of letters, digits and _"));
            }
            if items.iter().any(|o| o.id == r.id) {
                return Err(lines.err(&it.span(), format!("{field}.id"), format!("id {:?} is used twice", r.id)));
            }
            if r.text.trim().is_empty() {
                return Err(lines.err(&it.span(), format!("{field}.text"), "the item needs a text"));
            }
            let attention = match &r.attention {
                None => {
                    if !is_identifier(&r.scale) {
                        return Err(lines.err(&it.span(), format!("{field}.scale"), "scales are lower-case words (an attention item has `attention = { pass = [...] }` instead)"));
                    }
                    None
                }
                Some(a) => Some(attention_passes(&lines, &it.span(), &field, r, a, s.min, s.max)?),
            };
            items.push(SurveyItem { id: r.id.clone(), scale: r.scale.clone(), text: r.text.clone(), reverse: r.reverse, attention });
        }
        if !items.iter().any(|i| !i.is_attention()) {
            return Err(lines.err(&raw.survey.span(), "survey.items", "at least one item of a scale is needed"));
        }
        let survey = Survey { min: s.min, max: s.max, min_label: s.min_label.clone(), max_label: s.max_label.clone(), items };
        let comprehension = match &raw.checks {
            None => None,
            Some(c) => comprehension(&lines, c)?,
        };
        let exclusions = exclusions(&lines, &raw.exclusions, &survey)?;
        if completion_url.as_deref().is_some_and(is_prolific) {
            let strict = exclusions.iter().find(|r| matches!((r.measure, r.bound), (ExclusionMeasure::AttentionFailed, Bound::AtLeast(n)) if n < 2));
            if let (Some(rule), true) = (strict, h.estimated_minutes > 5) {
                let span = raw.exclusions.iter().find(|e| e.get_ref().id == rule.id).map(|e| e.span()).unwrap_or(0..0);
                return Err(lines.err(
                    &span,
                    format!("exclusions.{}.at_least", rule.id),
                    "Prolific allows rejecting a participant of a study over 5 minutes only after two failed attention checks: use at_least = 2 or more",
                ));
            }
        }
        let analysis = match &raw.analysis {
            None => AnalysisPlan::default(),
            Some(a) => analysis_plan(&lines, a)?,
        };
        let sample = match &raw.sample {
            None => None,
            Some(r) => Some(sample_plan(&lines, r)?),
        };
        let hypotheses_declared = !raw.hypotheses.is_empty();
        let hypotheses = if hypotheses_declared { hypotheses(&lines, &raw.hypotheses, &conditions, &survey)? } else { default_hypotheses(&conditions, &survey) };
        let simulate = match &raw.simulate {
            None => crate::simulate::population::Population::default(),
            Some(t) => simulate_table(&lines, t)?,
        };

        Ok(Study {
            title: h.title.clone(),
            kinds,
            gamma,
            epsilon,
            k_max: k_max as u8,
            accept_teaching_loss: h.accept_teaching_loss,
            max_teaching_states,
            max_teaching_work,
            bonus,
            active_window_minutes: window as u32,
            completion_url,
            estimated_minutes: h.estimated_minutes.clamp(1, 1000) as u32,
            consent: h.consent.get_ref().trim().to_string(),
            min_step_ms: min_step_ms as u32,
            debrief: h.debrief.trim().to_string(),
            lab_mode: h.lab_mode,
            require_platform_id,
            conditions,
            practice,
            configurations,
            demographics,
            survey,
            comprehension,
            exclusions,
            hypotheses,
            hypotheses_declared,
            analysis,
            sample,
            simulate,
            hash: hex::encode(Sha256::digest(text.as_bytes())),
        })
    }

    /// The steps a participant of this study goes through, for one who plays `rounds` rounds.
    pub fn flow(&self, rounds: usize) -> super::Flow {
        super::Flow { rounds: rounds as u32, comprehension: self.comprehension.is_some() }
    }

    /// The platform's completion code when the completion URL carries one (`cc=`).
    pub fn platform_completion_code(&self) -> Option<String> {
        let url = self.completion_url.as_ref()?;
        let query = url.split_once('?')?.1.split('#').next().unwrap_or("");
        query.split('&').find_map(|kv| kv.strip_prefix("cc=")).filter(|c| !c.is_empty() && !c.contains('{')).map(str::to_string)
    }

    /// Whether participants come from Prolific (its completion URL): their ids have its format.
    pub fn on_prolific(&self) -> bool {
        self.completion_url.as_deref().is_some_and(is_prolific)
    }

    /// `require_platform_id` when the file does not say.
    pub fn requires_platform_id_by_default(&self) -> bool {
        self.on_prolific()
    }

    pub fn condition(&self, name: &str) -> Option<&Condition> {
        self.conditions.iter().find(|c| c.name == name)
    }

    pub fn configuration(&self, name: &str) -> Option<&Configuration> {
        self.configurations.iter().find(|c| c.name == name).or((self.practice.name == name).then_some(&self.practice))
    }
}

/// Whether a URL is Prolific's: its rules on attention checks apply.
fn is_prolific(url: &str) -> bool {
    let host = url.split("://").nth(1).unwrap_or("").split(['/', '?', '#']).next().unwrap_or("");
    host == "prolific.com" || host.ends_with(".prolific.com") || host == "prolific.co" || host.ends_with(".prolific.co")
}

/// The conditions: `name = k` is demonstrations at complexity `k` (a file of these only also
/// gets the built-in score-sheet condition `explicit`, as the paper's design); `name = {
/// method = ..., complexity = ... }` names the method, and a file with any such condition
/// lists every condition it has.
fn conditions(lines: &Lines, raw: &Spanned<BTreeMap<String, Spanned<toml::Value>>>, k_max: i64) -> Result<Vec<Condition>, StudyFileError> {
    const METHODS: &str = "demonstrations, score_sheet, none, random or demonstrations_and_sheet";
    let short_form = raw.get_ref().values().all(|v| v.get_ref().is_integer());
    let mut out: Vec<Condition> = Vec::new();
    for (name, value) in raw.get_ref() {
        let field = format!("conditions.{name}");
        let span = value.span();
        if !is_identifier(name) || (short_form && name == EXPLICIT) {
            return Err(lines.err(&span, field, "condition names are lower-case words, and `explicit` is built in unless the file names each condition's method"));
        }
        // The short form's field is the condition itself; the table's, its `complexity`.
        let complexity = |v: Option<&toml::Value>, field: &str| -> Result<u8, StudyFileError> {
            let k = v.and_then(toml::Value::as_integer).ok_or_else(|| lines.err(&span, field, "needs a whole number"))?;
            if k < 1 || k > k_max {
                return Err(lines.err(&span, field, format!("complexity must be between 1 and study.k_max = {k_max}, got {k}")));
            }
            Ok(k as u8)
        };
        let in_table = format!("{field}.complexity");
        let method = match value.get_ref() {
            toml::Value::Integer(_) => TeachingMethod::Demonstrations { complexity: complexity(Some(value.get_ref()), &field)? },
            toml::Value::Table(t) => {
                if let Some(key) = t.keys().find(|k| !["method", "complexity"].contains(&k.as_str())) {
                    return Err(lines.err(&span, format!("{field}.{key}"), "unknown field: a condition has `method` and, for demonstrations, `complexity`"));
                }
                let word = t.get("method").and_then(toml::Value::as_str).ok_or_else(|| lines.err(&span, format!("{field}.method"), format!("needs a method: {METHODS}")))?;
                let needs_k = matches!(word, "demonstrations" | "random" | "demonstrations_and_sheet");
                if !needs_k && t.contains_key("complexity") {
                    return Err(lines.err(&span, format!("{field}.complexity"), format!("the method {word} shows no demonstrations, so it takes no complexity")));
                }
                match word {
                    "demonstrations" => TeachingMethod::Demonstrations { complexity: complexity(t.get("complexity"), &in_table)? },
                    "random" => TeachingMethod::Random { complexity: complexity(t.get("complexity"), &in_table)? },
                    "demonstrations_and_sheet" => TeachingMethod::DemonstrationsAndSheet { complexity: complexity(t.get("complexity"), &in_table)? },
                    "score_sheet" => TeachingMethod::ScoreSheet,
                    "none" => TeachingMethod::None,
                    other => return Err(lines.err(&span, format!("{field}.method"), format!("unknown method {other:?}: use {METHODS}"))),
                }
            }
            _ => return Err(lines.err(&span, field, "a condition is a complexity (`easy = 2`) or a table (`control = { method = \"none\" }`)")),
        };
        out.push(Condition { name: name.clone(), method });
    }
    if out.is_empty() {
        return Err(lines.err(&raw.span(), "conditions", "at least one condition is needed"));
    }
    if short_form {
        out.push(Condition { name: EXPLICIT.into(), method: TeachingMethod::ScoreSheet });
    }
    out.sort_by(|a, b| a.method.rank().cmp(&b.method.rank()).then(a.name.cmp(&b.name)));
    Ok(out)
}

/// An attention item's passing answers: on the survey's scale, and never its middle point
/// (a participant who does not read would land there).
fn attention_passes(lines: &Lines, span: &Range<usize>, field: &str, r: &RawItem, a: &RawAttention, min: i64, max: i64) -> Result<Vec<i64>, StudyFileError> {
    if !r.scale.is_empty() {
        return Err(lines.err(span, format!("{field}.scale"), "an attention item counts in no scale: leave `scale` out"));
    }
    if r.reverse {
        return Err(lines.err(span, format!("{field}.reverse"), "an attention item is not reversed: list its passing answers in `attention.pass`"));
    }
    if a.pass.is_empty() || a.pass.iter().any(|x| !(min..=max).contains(x)) {
        return Err(lines.err(span, format!("{field}.attention.pass"), format!("list the passing answers, each between {min} and {max}")));
    }
    if (max - min) % 2 == 0 && a.pass.contains(&((min + max) / 2)) {
        return Err(lines.err(
            span,
            format!("{field}.attention.pass"),
            format!("the middle point {} of the scale passes: a participant who does not read the item would pass it, so list only answers on one side", (min + max) / 2),
        ));
    }
    let mut pass = a.pass.clone();
    pass.sort_unstable();
    pass.dedup();
    Ok(pass)
}

fn comprehension(lines: &Lines, raw: &Spanned<RawChecks>) -> Result<Option<Comprehension>, StudyFileError> {
    let c = raw.get_ref();
    let max_attempts = match &c.max_attempts {
        None => 2,
        Some(m) => {
            let v = *m.get_ref();
            if !(2..=10).contains(&v) {
                return Err(lines.err(&m.span(), "checks.max_attempts", "must be between 2 and 10: a comprehension check gives at least two chances (Prolific's rule)"));
            }
            v as u32
        }
    };
    let mut items: Vec<ComprehensionItem> = Vec::new();
    for (i, it) in c.comprehension.iter().enumerate() {
        let r = it.get_ref();
        let field = format!("checks.comprehension[{i}]");
        let span = it.span();
        if !is_identifier(&r.id) || items.iter().any(|o| o.id == r.id) {
            return Err(lines.err(&span, format!("{field}.id"), "ids are lower-case words, each used once"));
        }
        if r.question.trim().is_empty() {
            return Err(lines.err(&span, format!("{field}.question"), "the item needs a question"));
        }
        let options: Vec<String> = r.options.iter().map(|o| o.trim().to_string()).collect();
        if options.len() < 2 || options.iter().any(String::is_empty) || (1..options.len()).any(|j| options[..j].contains(&options[j])) {
            return Err(lines.err(&span, format!("{field}.options"), "list at least two different, non-empty options"));
        }
        let correct = match &r.correct {
            None => return Err(lines.err(&span, format!("{field}.correct"), "each item needs its correct option: `correct = \"...\"`, one of `options`")),
            Some(text) => {
                options.iter().position(|o| o == text.trim()).ok_or_else(|| lines.err(&span, format!("{field}.correct"), format!("{text:?} is not one of the options")))?
            }
        };
        if !INSTRUCTION_SECTIONS.iter().any(|(id, _)| *id == r.section) {
            let known: Vec<&str> = INSTRUCTION_SECTIONS.iter().map(|(id, _)| *id).collect();
            return Err(lines.err(&span, format!("{field}.section"), format!("unknown instruction section {:?}: use one of {}", r.section, known.join(", "))));
        }
        items.push(ComprehensionItem { id: r.id.clone(), question: r.question.trim().to_string(), options, correct, section: r.section.clone() });
    }
    if items.is_empty() {
        return Ok(None);
    }
    let code = c.screened_out_code.trim();
    Ok(Some(Comprehension { items, max_attempts, screened_out_code: (!code.is_empty()).then(|| code.to_string()) }))
}

fn exclusions(lines: &Lines, raw: &[Spanned<RawExclusion>], survey: &Survey) -> Result<Vec<ExclusionRule>, StudyFileError> {
    let mut out: Vec<ExclusionRule> = Vec::new();
    for (i, e) in raw.iter().enumerate() {
        let r = e.get_ref();
        let span = e.span();
        let field = format!("exclusions[{i}]");
        if !is_identifier(&r.id) || out.iter().any(|o| o.id == r.id) {
            return Err(lines.err(&span, format!("{field}.id"), "ids are lower-case words, each used once"));
        }
        if r.reason.trim().is_empty() {
            return Err(lines.err(&span, format!("{field}.reason"), "say in plain words why the rule excludes a participant"));
        }
        let measure = ExclusionMeasure::parse(&r.measure).ok_or_else(|| {
            let known: Vec<&str> = ExclusionMeasure::ALL.iter().map(|m| m.word()).collect();
            lines.err(&span, format!("{field}.measure"), format!("unknown measure {:?}: the server measures {}", r.measure, known.join(", ")))
        })?;
        let wrong = |key: &str, what: &str| lines.err(&span, format!("{field}.{key}"), format!("the measure {} {what}", measure.word()));
        let bound = match (measure.bound_key(), &r.below, &r.at_least) {
            (Some("at_least"), None, Some(v)) => match v.as_integer() {
                Some(n) if n >= 1 => Bound::AtLeast(n as u32),
                _ => return Err(wrong("at_least", "is a count: at_least takes a whole number of at least 1")),
            },
            (Some("below"), Some(v), None) => match v.as_float().or_else(|| v.as_integer().map(|n| n as f64)) {
                Some(b) if b.is_finite() && b > 0.0 => Bound::Below(b),
                _ => return Err(wrong("below", "is a number: below takes a positive number")),
            },
            (None, None, None) => Bound::Flag,
            (Some(key), _, _) => return Err(wrong(key, &format!("takes one bound, `{key}`"))),
            (None, _, _) => return Err(wrong("below", "is true or false: it takes no bound")),
        };
        if measure == ExclusionMeasure::AttentionFailed && !survey.items.iter().any(SurveyItem::is_attention) {
            return Err(lines.err(&span, format!("{field}.measure"), "the survey has no attention items (`attention = { pass = [...] }`) to count"));
        }
        out.push(ExclusionRule { id: r.id.clone(), reason: r.reason.trim().to_string(), measure, bound });
    }
    Ok(out)
}

fn analysis_plan(lines: &Lines, raw: &Spanned<RawAnalysis>) -> Result<AnalysisPlan, StudyFileError> {
    let a = raw.get_ref();
    let mut plan = AnalysisPlan::default();
    if let Some(alpha) = a.alpha {
        if !(alpha > 0.0 && alpha < 0.5) {
            return Err(lines.err(&raw.span(), "analysis.alpha", "must be a level between 0 and 0.5, e.g. 0.05"));
        }
        plan.alpha = alpha;
    }
    if let Some(c) = &a.correction {
        plan.correction = Correction::parse(c).ok_or_else(|| lines.err(&raw.span(), "analysis.correction", "use holm, bonferroni or none"))?;
    }
    Ok(plan)
}

fn sample_plan(lines: &Lines, raw: &Spanned<RawSample>) -> Result<SamplePlan, StudyFileError> {
    let r = raw.get_ref();
    if !(1..=100_000).contains(&r.per_condition) {
        return Err(lines.err(&raw.span(), "sample.per_condition", "must be a whole number of participants between 1 and 100000"));
    }
    if r.stopping_rule.trim().is_empty() {
        return Err(lines.err(&raw.span(), "sample.stopping_rule", "say in words when recruitment stops"));
    }
    Ok(SamplePlan { per_condition: r.per_condition as u32, stopping_rule: r.stopping_rule.trim().to_string() })
}

/// `[simulate]`: each parameter of the simulated participants a number (every bot the same)
/// or a distribution's text (`"normal(10, 3) at least 1"`); the others keep their defaults.
fn simulate_table(lines: &Lines, raw: &Spanned<BTreeMap<String, Spanned<toml::Value>>>) -> Result<crate::simulate::population::Population, StudyFileError> {
    use crate::simulate::population::{Count, Distribution, PARAMETERS, Population};
    let mut p = Population::default();
    for (name, value) in raw.get_ref() {
        let field = format!("simulate.{name}");
        let text = match value.get_ref() {
            toml::Value::Integer(i) => i.to_string(),
            toml::Value::Float(f) => f.to_string(),
            toml::Value::String(s) => s.clone(),
            _ => return Err(lines.err(&value.span(), field, "use a number or a distribution's text, e.g. \"normal(10, 3) at least 1\"")),
        };
        let dist = |t: &str| t.parse::<Distribution>().map_err(|e| lines.err(&value.span(), field.clone(), e));
        match name.as_str() {
            "rationality" => p.rationality = dist(&text)?,
            "complexity_noise" => p.complexity_noise = dist(&text)?,
            "memory" => p.memory = Count::parse(&text, &["all"]).map_err(|e| lines.err(&value.span(), field.clone(), e))?,
            "plan_depth" => p.plan_depth = Count::parse(&text, &["exact"]).map_err(|e| lines.err(&value.span(), field.clone(), e))?,
            "sheet_errors" => p.sheet_errors = dist(&text)?,
            "decision_ms" => p.decision_ms = dist(&text)?,
            "careless" => p.careless = dist(&text)?,
            _ => return Err(lines.err(&value.span(), field, format!("unknown parameter; the parameters are {}", PARAMETERS.join(", ")))),
        }
    }
    p.check().map_err(|e| lines.err(&raw.span(), "simulate", e))?;
    Ok(p)
}

/// `measure = "performance_ratio" | "strategy_accuracy" | "<scale>" | ["<scale>", ...]`.
fn measure(value: &toml::Value, survey: &Survey) -> Result<Measure, String> {
    let scales = survey.scales();
    let scale = |name: &str| if scales.iter().any(|s| s == name) { Ok(name.to_string()) } else { Err(format!("{name:?} is not a scale of the survey ({})", scales.join(", "))) };
    match value {
        toml::Value::String(s) if s == "performance_ratio" => Ok(Measure::PerformanceRatio),
        toml::Value::String(s) if s == "strategy_accuracy" => Ok(Measure::StrategyAccuracy),
        toml::Value::String(s) => Ok(Measure::Scales(vec![scale(s)?])),
        toml::Value::Array(a) if !a.is_empty() => a.iter().map(|v| v.as_str().ok_or("list scale names".to_string()).and_then(scale)).collect::<Result<_, _>>().map(Measure::Scales),
        _ => Err("use performance_ratio, strategy_accuracy, a scale's name or a list of scale names".into()),
    }
}

fn hypotheses(lines: &Lines, raw: &[Spanned<RawHypothesis>], conditions: &[Condition], survey: &Survey) -> Result<Vec<Hypothesis>, StudyFileError> {
    let mut out: Vec<Hypothesis> = Vec::new();
    for (i, h) in raw.iter().enumerate() {
        let r = h.get_ref();
        let span = h.span();
        let field = format!("hypotheses[{i}]");
        let id_ok = !r.id.is_empty() && r.id.len() <= 32 && r.id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !id_ok || out.iter().any(|o| o.id == r.id) {
            return Err(lines.err(&span, format!("{field}.id"), "ids are short words of letters, digits and _ (e.g. H1), each used once"));
        }
        if r.claim.trim().is_empty() {
            return Err(lines.err(&span, format!("{field}.claim"), "state the hypothesis in words"));
        }
        let measure = measure(&r.measure, survey).map_err(|m| lines.err(&span, format!("{field}.measure"), m))?;
        let group = |names: &[String], key: &str| -> Result<Vec<String>, StudyFileError> {
            if names.is_empty() {
                return Err(lines.err(&span, format!("{field}.{key}"), "name at least one condition"));
            }
            for n in names {
                if !conditions.iter().any(|c| &c.name == n) {
                    let known: Vec<&str> = conditions.iter().map(|c| c.name.as_str()).collect();
                    return Err(lines.err(&span, format!("{field}.{key}"), format!("{n:?} is not a condition of the study ({})", known.join(", "))));
                }
            }
            Ok(names.to_vec())
        };
        let better = group(&r.better, "better")?;
        let than: Vec<Vec<String>> = match (&r.than, &r.than_each) {
            (Some(b), None) => vec![group(b, "than")?],
            (None, Some(each)) if !each.is_empty() => each
                .iter()
                .map(|v| match v {
                    toml::Value::String(s) => group(std::slice::from_ref(s), "than_each"),
                    toml::Value::Array(a) => group(&a.iter().filter_map(|x| x.as_str().map(str::to_string)).collect::<Vec<_>>(), "than_each"),
                    _ => Err(lines.err(&span, format!("{field}.than_each"), "list conditions, or lists of conditions")),
                })
                .collect::<Result<_, _>>()?,
            _ => {
                return Err(lines.err(&span, format!("{field}.than"), "give `than = [...]` (one comparison) or `than_each = [...]` (better than each of them), not both"));
            }
        };
        if than.iter().flatten().any(|n| better.contains(n)) {
            return Err(lines.err(&span, format!("{field}.than"), "a condition cannot be on both sides of the comparison"));
        }
        out.push(Hypothesis { id: r.id.clone(), claim: r.claim.trim().to_string(), measure, better, than });
    }
    Ok(out)
}

/// The paper's H1-H3 for a file that declares no hypotheses, over its conditions: the
/// demonstration conditions against the score sheet; the simplest demonstrations against
/// each of the others; confidence in the robot as a teacher (the `teacher_confidence` scale,
/// else the `learning` scale of files written before that scale was named).
pub fn default_hypotheses(conditions: &[Condition], survey: &Survey) -> Vec<Hypothesis> {
    let demos: Vec<String> = conditions.iter().filter(|c| matches!(c.method, TeachingMethod::Demonstrations { .. })).map(|c| c.name.clone()).collect();
    let sheet: Vec<String> = conditions.iter().filter(|c| c.is_explicit()).map(|c| c.name.clone()).collect();
    let scales = survey.scales();
    let confidence = ["teacher_confidence", "learning"].into_iter().find(|s| scales.iter().any(|x| x == s));
    let mut out = Vec::new();
    if !demos.is_empty() && !sheet.is_empty() {
        out.push(Hypothesis {
            id: "H1".into(),
            claim: "Participants will collaborate more optimally after learning from demonstrations than explicit reward explanations.".into(),
            measure: Measure::PerformanceRatio,
            better: demos.clone(),
            than: vec![sheet.clone()],
        });
    }
    if demos.len() >= 2 {
        let claim = if demos == ["easy", "medium", "hard"] {
            "Participants who see the easy demonstrations will perform the task better than those who see medium and hard demonstrations.".to_string()
        } else {
            format!("Participants who see the {} demonstrations will perform the task better than those who see {} demonstrations.", demos[0], demos[1..].join(" and "))
        };
        out.push(Hypothesis {
            id: "H2".into(),
            claim,
            measure: Measure::PerformanceRatio,
            better: vec![demos[0].clone()],
            than: demos[1..].iter().map(|d| vec![d.clone()]).collect(),
        });
    }
    if let (false, false, Some(scale)) = (demos.is_empty(), sheet.is_empty(), confidence) {
        out.push(Hypothesis {
            id: "H3".into(),
            claim: "Participants will have higher confidence in robotic agents as teachers when given demonstrations rather than explicit reward explanations.".into(),
            measure: Measure::Scales(vec![scale.to_string()]),
            better: demos,
            than: vec![sheet],
        });
    }
    out
}

fn configuration(lines: &Lines, kinds: &Kinds, r: &RawConfiguration, field: &str) -> Result<Configuration, StudyFileError> {
    let name = r.name.get_ref();
    if !is_identifier(name) {
        return Err(lines.err(&r.name.span(), format!("{field}.name"), "names are lower-case words of letters, digits and _"));
    }
    let weights = Weights::new(kinds, r.weights.get_ref().clone()).map_err(|e| lines.err(&r.weights.span(), format!("{field}.weights"), e.to_string()))?;
    if r.strategy.get_ref().trim().is_empty() {
        return Err(lines.err(&r.strategy.span(), format!("{field}.strategy"), "the strategy sentence must not be empty"));
    }
    let counts = kinds.counts_from_pairs(r.game.get_ref().iter().map(|(k, v)| (k.as_str(), *v))).map_err(|e| lines.err(&r.game.span(), format!("{field}.game"), e.to_string()))?;
    let total = counts.total() as i64;
    let (horizon, hspan) = match &r.horizon {
        Some(h) => (*h.get_ref(), h.span()),
        None => (total, r.game.span()),
    };
    if horizon > 64 {
        return Err(lines.err(&hspan, format!("{field}.horizon"), "at most 64 steps"));
    }
    let game = Context::with_horizon(kinds, counts.0, horizon).map_err(|e| lines.err(&hspan, format!("{field}.game"), e.to_string()))?;
    Ok(Configuration { name: name.clone(), weights, strategy: r.strategy.get_ref().trim().to_string(), game })
}

/// The performance ratio divides by the optimal score: it must be positive. Solves the game,
/// so it runs once the study's size is known to be within its bounds.
fn positive_optimum(lines: &Lines, gamma: Gamma, cfg: &Configuration, r: &RawConfiguration, field: &str) -> Result<(), StudyFileError> {
    let table = Solver::covering([&cfg.game]).solve(&cfg.weights, gamma, TIE_TOLERANCE);
    let optimal = table.value(&cfg.game.start());
    if optimal <= 1e-9 {
        return Err(lines.err(
            &r.weights.span(),
            format!("{field}.weights"),
            format!("the optimal score of configuration {:?} on its game is {optimal}, not positive, so the performance ratio would be meaningless", cfg.name),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::plan::Measure;

    const SHIPPED: &str = include_str!("../../study.toml");

    #[test]
    fn shipped_study_loads() {
        let s = Study::parse(SHIPPED).unwrap();
        assert_eq!(s.kinds.names(), ["duck", "lego"]);
        let names: Vec<&str> = s.configurations.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["divide_by_kind", "robot_leads", "human_solo", "robot_solo"]);
        let conds: Vec<(&str, Option<u8>)> = s.conditions.iter().map(|c| (c.name.as_str(), c.complexity())).collect();
        assert_eq!(conds, [("easy", Some(2)), ("medium", Some(3)), ("hard", Some(4)), ("explicit", None)]);
        assert_eq!(s.practice.game.horizon, 3);
        assert_eq!(s.survey.scales().len(), 8);
        assert_eq!(s.hash.len(), 64);
    }

    fn broken(from: &str, to: &str) -> StudyFileError {
        assert!(SHIPPED.contains(from), "{from}");
        Study::parse(&SHIPPED.replacen(from, to, 1)).unwrap_err()
    }

    fn line_of(needle: &str) -> usize {
        SHIPPED[..SHIPPED.find(needle).unwrap()].matches('\n').count() + 1
    }

    /// A field missing from the second of the `[[configurations]]` is reported at its header
    /// with the configuration's index and name.
    #[test]
    fn a_missing_field_names_its_configuration() {
        let e = broken("strategy = \"The robot picks the ducks; you help with legos only while ducks remain.\"\n", "");
        assert_eq!((e.field.as_str(), e.line), ("configurations[1]", Some(line_of("name = \"robot_leads\"") - 1)));
        assert!(e.message.contains("missing field `strategy`") && e.message.contains("\"robot_leads\""), "{}", e.message);
    }

    #[test]
    fn errors_name_line_and_field() {
        let e = broken("weights = [3, 1, 1, 3, -1]", "weights = [3, 1, 1, 3]");
        assert_eq!(e.field, "configurations[0].weights");
        assert_eq!(e.line, Some(line_of("weights = [3, 1, 1, 3, -1]")));
        assert!(e.to_string().contains("has 4 entries"), "{e}");

        let e = broken("game = { duck = 3, lego = 3 }", "game = { duck = 3, cup = 3 }");
        assert_eq!(e.field, "configurations[0].game");
        assert!(e.message.contains("unknown object kind \"cup\""), "{e}");

        let e = broken("weights = [-2, -2, 2, 2, -0.5]", "weights = [-2, -2, -2, -2, -0.5]");
        assert_eq!(e.field, "configurations[3].weights");
        assert!(e.message.contains("not positive"), "{e}");

        let e = broken("gamma = 1.0", "gamma = 1.5");
        assert_eq!((e.field.as_str(), e.line), ("study.gamma", Some(line_of("gamma = 1.0"))));

        let e = broken("hard = { method = \"demonstrations\", complexity = 4 }", "hard = { method = \"demonstrations\", complexity = 9 }");
        assert_eq!(e.field, "conditions.hard.complexity");
        assert_eq!(e.line, Some(line_of("hard = { method")));

        let e = broken("name = \"robot_solo\"", "name = \"robot_leads\"");
        assert!(e.message.contains("used twice"), "{e}");

        let e = broken("id = \"trust_2\"", "id = \"trust_1\"");
        assert!(e.field.starts_with("survey.items["), "{e}");

        let e = broken("[practice]", "[practise]");
        assert_eq!(e.field, "(syntax)");
        assert!(e.line.is_some(), "{e}");

        let e = broken("kinds = [\"duck\", \"lego\"]", "kinds = [\"duck\", \"duck\"]");
        assert!(e.message.contains("listed twice"), "{e}");

        let e = broken("per_ratio_point = 0.02", "per_ratio_point = -1");
        assert_eq!(e.field, "study.bonus.per_ratio_point");
    }

    #[test]
    fn the_bonus_pays_per_ratio_point_up_to_its_cap() {
        let b = Study::parse(SHIPPED).unwrap().bonus.expect("the shipped study has a bonus rule");
        assert_eq!((b.per_ratio_point, b.cap), (0.02, 1.5));
        assert_eq!(b.amount(0.5), 1.0);
        assert_eq!(b.amount(0.15), 0.3);
        assert_eq!(b.amount(0.873), 1.5);
        assert_eq!(b.amount(0.0), 0.0);
        assert_eq!(b.amount(-0.2), 0.0);
        assert_eq!(b.amount(f64::NAN), 0.0);
        assert_eq!(Bonus { per_ratio_point: 0.013, cap: 9.0 }.amount(0.77), 1.0);
    }

    fn declared(extra: &str) -> Result<Study, StudyFileError> {
        Study::parse(&format!("{SHIPPED}\n{extra}"))
    }

    #[test]
    fn the_shipped_study_declares_its_plan() {
        let s = Study::parse(SHIPPED).unwrap();
        let conds: Vec<(&str, &str)> = s.conditions.iter().map(|c| (c.name.as_str(), c.method.word())).collect();
        assert_eq!(conds, [("easy", "demonstrations"), ("medium", "demonstrations"), ("hard", "demonstrations"), ("explicit", "score_sheet")]);
        let c = s.comprehension.as_ref().unwrap();
        assert_eq!((c.items.len(), c.max_attempts), (3, 2));
        assert_eq!(c.items[0].options[c.items[0].correct], "Nobody picks anything, and the step is used up");
        let attention: Vec<(&str, &[i64])> = s.survey.items.iter().filter_map(|i| Some((i.id.as_str(), i.attention.as_deref()?))).collect();
        assert_eq!(attention, [("attention_1", &[1][..]), ("attention_2", &[1, 2, 3][..])]);
        assert!(!s.survey.scales().contains(&String::new()), "attention items count in no scale");
        assert_eq!(s.exclusions.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(), ["attention", "too_fast", "rushed_games", "straightlining", "unwatched", "rushed_strategy"]);
        assert!(s.hypotheses_declared);
        let h2 = &s.hypotheses[1];
        assert_eq!((h2.better.clone(), h2.than.clone()), (vec!["easy".to_string()], vec![vec!["medium".to_string()], vec!["hard".to_string()]]));
        assert_eq!(s.hypotheses[2].measure, Measure::Scales(vec!["teacher_confidence".into()]));
        // Declared as the paper states them, H1-H3 are the defaults a file without them gets.
        assert_eq!(s.hypotheses, default_hypotheses(&s.conditions, &s.survey));
    }

    #[test]
    fn the_sample_is_declared_with_its_stopping_rule() {
        let s = Study::parse(SHIPPED).unwrap();
        let sample = s.sample.as_ref().unwrap();
        assert_eq!(sample.per_condition, 40);
        assert!(sample.stopping_rule.starts_with("Recruitment stops when every condition has 40 completers"));
        let e = broken("per_condition = 40", "per_condition = 0");
        assert_eq!(e.field, "sample.per_condition");
        assert!(e.line.unwrap() >= line_of("[sample]"), "{e:?}");
        let rule = &SHIPPED[SHIPPED.find("stopping_rule = ").unwrap()..];
        let e = broken(&rule[..rule.find('\n').unwrap()], "stopping_rule = \" \"");
        assert_eq!(e.field, "sample.stopping_rule");
        let without = &SHIPPED[..SHIPPED.find("\n[sample]").unwrap()];
        assert_eq!(Study::parse(without).unwrap().sample, None);
    }

    #[test]
    fn conditions_name_their_teaching_method() {
        let text = SHIPPED.replacen("explicit = { method = \"score_sheet\" }", "explicit = { method = \"score_sheet\" }\ncontrol = { method = \"none\" }\nshuffled = { method = \"random\", complexity = 2 }\nboth = { method = \"demonstrations_and_sheet\", complexity = 2 }", 1);
        let s = Study::parse(&text).unwrap();
        let conds: Vec<(&str, Option<u8>, Option<u8>)> = s.conditions.iter().map(|c| (c.name.as_str(), c.method.complexity(), c.complexity())).collect();
        assert_eq!(
            conds,
            [
                ("easy", Some(2), Some(2)),
                ("medium", Some(3), Some(3)),
                ("hard", Some(4), Some(4)),
                ("both", Some(2), Some(2)),
                ("shuffled", Some(2), None),
                ("explicit", None, None),
                ("control", None, None)
            ]
        );
        assert!(s.conditions[3].method.shows_sheet() && s.conditions[3].method.shows_demonstrations());
        // No built-in explicit once the file names methods: the hypotheses then name a
        // condition the study does not have.
        let e = Study::parse(&SHIPPED.replacen("explicit = { method = \"score_sheet\" }\n", "", 1)).unwrap_err();
        assert!(e.message.contains("\"explicit\" is not a condition of the study (easy, medium, hard)"), "{e}");

        let e = Study::parse(&SHIPPED.replacen("method = \"score_sheet\"", "method = \"video\"", 1)).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("conditions.explicit.method", Some(line_of("explicit = { method"))));
        let e = Study::parse(&SHIPPED.replacen("method = \"score_sheet\"", "method = \"none\", complexity = 2", 1)).unwrap_err();
        assert_eq!(e.field, "conditions.explicit.complexity");
        let e = Study::parse(&SHIPPED.replacen("hard = { method = \"demonstrations\", complexity = 4 }", "hard = { method = \"random\" }", 1)).unwrap_err();
        assert_eq!(e.field, "conditions.hard.complexity");
    }

    #[test]
    fn checks_are_refused_without_what_they_need() {
        let e = broken("correct = \"It still costs points\"\n", "");
        assert_eq!(e.field, "checks.comprehension[1].correct");
        assert!(e.line.is_some(), "{e}");
        let e = broken("correct = \"It still costs points\"", "correct = \"It costs nothing\"");
        assert!(e.message.contains("not one of the options"), "{e}");
        let e = broken("section = \"collisions\"", "section = \"bumping\"");
        assert_eq!(e.field, "checks.comprehension[0].section");
        let e = broken("max_attempts = 2", "max_attempts = 1");
        assert_eq!((e.field.as_str(), e.line), ("checks.max_attempts", Some(line_of("max_attempts = 2"))));
        // An attention item whose passing answers include the scale's middle.
        let e = broken("attention = { pass = [1, 2, 3] }", "attention = { pass = [3, 4] }");
        assert_eq!(e.field, "survey.items[15].attention.pass");
        assert_eq!(e.line, Some(line_of("id = \"attention_2\"") - 1));
        assert!(e.message.contains("middle point 4"), "{e}");
        let e = broken("attention = { pass = [1] }", "attention = { pass = [1] }\nscale = \"trust\"");
        assert_eq!(e.field, "survey.items[9].scale");
        let e = broken("attention = { pass = [1] }", "attention = { pass = [0] }");
        assert!(e.message.contains("between 1 and 7"), "{e}");
    }

    #[test]
    fn exclusion_rules_are_refused_with_their_line_and_field() {
        let e = broken("measure = \"median_decision_ms\"", "measure = \"reaction_time\"");
        assert_eq!((e.field.as_str(), e.line), ("exclusions[2].measure", Some(line_of("id = \"rushed_games\"") - 1)));
        assert!(e.message.contains("unknown measure \"reaction_time\"") && e.message.contains("median_decision_ms"), "{e}");
        let e = broken("at_least = 2", "at_least = 1.5");
        assert_eq!(e.field, "exclusions[0].at_least");
        let e = broken("below = 300", "below = \"fast\"");
        assert_eq!(e.field, "exclusions[2].below");
        let e = broken("measure = \"straightlining\"", "measure = \"straightlining\"\nbelow = 3");
        assert_eq!(e.field, "exclusions[3].below");
        let e = broken("below = 3\n", "");
        assert_eq!(e.field, "exclusions[1].below");
        // Counting attention failures needs attention items.
        let no_items = SHIPPED.replace("attention = { pass = [1] }", "scale = \"trust\"").replace("attention = { pass = [1, 2, 3] }", "scale = \"trust\"");
        assert_eq!(Study::parse(&no_items).unwrap_err().field, "exclusions[0].measure");
        // On Prolific a study over 5 minutes rejects only after two failed attention checks.
        let prolific = SHIPPED.replace("completion_url = \"\"", "completion_url = \"https://app.prolific.com/submissions/complete?cc=C1\"");
        assert!(Study::parse(&prolific).is_ok());
        let e = Study::parse(&prolific.replace("at_least = 2", "at_least = 1")).unwrap_err();
        assert_eq!(e.field, "exclusions.attention.at_least");
        assert!(e.message.contains("two failed attention checks"), "{e}");
    }

    #[test]
    fn a_platform_id_is_required_on_prolific_unless_the_file_says_otherwise() {
        assert!(!Study::parse(SHIPPED).unwrap().require_platform_id, "no platform: anonymous entry");
        let prolific = SHIPPED.replace("completion_url = \"\"", "completion_url = \"https://app.prolific.com/submissions/complete?cc=C1\"");
        let s = Study::parse(&prolific).unwrap();
        assert!(s.require_platform_id && s.on_prolific() && s.requires_platform_id_by_default());
        let lab = prolific.replace("lab_mode = false", "lab_mode = false\nrequire_platform_id = false");
        assert!(!Study::parse(&lab).unwrap().require_platform_id);
        let other = SHIPPED.replace("lab_mode = false", "lab_mode = false\nrequire_platform_id = true");
        let s = Study::parse(&other).unwrap();
        assert!(s.require_platform_id && !s.on_prolific());
        let e = Study::parse(&SHIPPED.replace("lab_mode = false", "lab_mode = false\nrequire_platform_id = \"yes\"")).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("study.require_platform_id", Some(line_of("lab_mode = false") + 1)));
        assert!(e.message.contains("true or false"), "{e}");
    }

    #[test]
    fn hypotheses_are_refused_when_they_name_what_the_study_lacks() {
        let e = broken("than = [\"explicit\"]\n\n[[hypotheses]]\nid = \"H2\"", "than = [\"sheet\"]\n\n[[hypotheses]]\nid = \"H2\"");
        assert_eq!(e.field, "hypotheses[0].than");
        assert!(e.message.contains("\"sheet\" is not a condition"), "{e}");
        let e = broken("measure = \"teacher_confidence\"", "measure = \"confidence\"");
        assert_eq!(e.field, "hypotheses[2].measure");
        let e = broken("than_each = [\"medium\", \"hard\"]", "than_each = [\"medium\", \"hard\"]\nthan = [\"hard\"]");
        assert_eq!(e.field, "hypotheses[1].than");
        let e = broken("better = [\"easy\"]", "better = [\"easy\", \"hard\"]");
        assert!(e.message.contains("both sides"), "{e}");
        let e = broken("correction = \"holm\"", "correction = \"sidak\"");
        assert_eq!(e.field, "analysis.correction");
        // A mean of scales, and sets of conditions in an intersection-union test.
        let s = declared("").unwrap();
        assert_eq!(s.analysis.alpha, 0.05);
        let s = Study::parse(&SHIPPED.replacen("measure = \"teacher_confidence\"", "measure = [\"teacher_confidence\", \"learning\"]", 1).replacen(
            "than_each = [\"medium\", \"hard\"]",
            "than_each = [[\"medium\", \"hard\"], \"explicit\"]",
            1,
        ))
        .unwrap();
        assert_eq!(s.hypotheses[2].measure, Measure::Scales(vec!["teacher_confidence".into(), "learning".into()]));
        assert_eq!(s.hypotheses[1].than, vec![vec!["medium".to_string(), "hard".to_string()], vec!["explicit".to_string()]]);
        assert_eq!(s.hypotheses[1].test_text(), "easy > mean(medium, hard) and easy > explicit (intersection-union test: each comparison one-sided, p = the largest)");
    }
}
