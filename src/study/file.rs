//! The study file (`study.toml`): parsed, then validated into typed values. Every error
//! names the line and the field so a researcher can fix the file without reading code.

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
    conditions: Spanned<BTreeMap<String, Spanned<i64>>>,
    practice: Spanned<RawConfiguration>,
    configurations: Spanned<Vec<Spanned<RawConfiguration>>>,
    #[serde(default)]
    demographics: Vec<Spanned<RawDemographic>>,
    survey: Spanned<RawSurvey>,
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
    #[serde(default = "default_min_step_ms")]
    min_step_ms: Spanned<i64>,
    #[serde(default)]
    debrief: String,
    #[serde(default)]
    lab_mode: bool,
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
    scale: String,
    text: String,
    #[serde(default)]
    reverse: bool,
}

/// A reward configuration: a named weight vector, its strategy sentence and its game.
#[derive(Debug, Clone, PartialEq)]
pub struct Configuration {
    pub name: String,
    pub weights: Weights,
    pub strategy: String,
    pub game: Context,
}

/// A between-subjects condition: demonstrations of complexity `k`, or the score sheet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Condition {
    pub name: String,
    pub complexity: Option<u8>,
}

impl Condition {
    pub fn is_explicit(&self) -> bool {
        self.complexity.is_none()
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
    pub scale: String,
    pub text: String,
    pub reverse: bool,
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
    pub fn scales(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for i in &self.items {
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
    /// Demonstration conditions by increasing complexity, then `explicit`.
    pub conditions: Vec<Condition>,
    pub practice: Configuration,
    pub configurations: Vec<Configuration>,
    pub demographics: Vec<Demographic>,
    pub survey: Survey,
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

fn is_identifier(s: &str) -> bool {
    !s.is_empty() && s.len() <= 64 && s.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
}

impl Study {
    pub fn from_path(path: &std::path::Path) -> Result<Self, StudyFileError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyFileError { line: None, field: "(file)".into(), message: format!("cannot read {}: {e}", path.display()) })?;
        Self::parse(&text)
    }

    pub fn parse(text: &str) -> Result<Self, StudyFileError> {
        let raw: RawStudy = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            StudyFileError { line, field: "(syntax)".into(), message: e.message().to_string() }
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

        let mut conditions: Vec<Condition> = Vec::new();
        for (name, k) in raw.conditions.get_ref() {
            let field = format!("conditions.{name}");
            if !is_identifier(name) || name == EXPLICIT {
                return Err(lines.err(&k.span(), field, "condition names are lower-case words, and `explicit` is built in"));
            }
            let kv = *k.get_ref();
            if kv < 1 || kv > k_max {
                return Err(lines.err(&k.span(), field, format!("complexity must be between 1 and study.k_max = {k_max}, got {kv}")));
            }
            conditions.push(Condition { name: name.clone(), complexity: Some(kv as u8) });
        }
        if conditions.is_empty() {
            return Err(lines.err(&raw.conditions.span(), "conditions", "at least one demonstration condition is needed"));
        }
        conditions.sort_by_key(|c| (c.complexity, c.name.clone()));
        conditions.push(Condition { name: EXPLICIT.into(), complexity: None });

        let practice = configuration(&lines, &kinds, gamma, raw.practice.get_ref(), "practice")?;
        let mut configurations = Vec::new();
        for (i, c) in raw.configurations.get_ref().iter().enumerate() {
            let cfg = configuration(&lines, &kinds, gamma, c.get_ref(), &format!("configurations[{i}]"))?;
            if configurations.iter().any(|o: &Configuration| o.name == cfg.name) || cfg.name == practice.name {
                return Err(lines.err(&c.get_ref().name.span(), format!("configurations[{i}].name"), format!("name {:?} is used twice", cfg.name)));
            }
            configurations.push(cfg);
        }
        if configurations.is_empty() {
            return Err(lines.err(&raw.configurations.span(), "configurations", "at least one configuration is needed"));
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
            if !is_identifier(&r.scale) {
                return Err(lines.err(&it.span(), format!("{field}.scale"), "scales are lower-case words"));
            }
            if r.text.trim().is_empty() {
                return Err(lines.err(&it.span(), format!("{field}.text"), "the item needs a text"));
            }
            items.push(SurveyItem { id: r.id.clone(), scale: r.scale.clone(), text: r.text.clone(), reverse: r.reverse });
        }
        if items.is_empty() {
            return Err(lines.err(&raw.survey.span(), "survey.items", "at least one item is needed"));
        }

        Ok(Study {
            title: h.title.clone(),
            kinds,
            gamma,
            epsilon,
            k_max: k_max as u8,
            accept_teaching_loss: h.accept_teaching_loss,
            bonus,
            active_window_minutes: window as u32,
            completion_url,
            estimated_minutes: h.estimated_minutes.clamp(1, 1000) as u32,
            consent: h.consent.get_ref().trim().to_string(),
            min_step_ms: min_step_ms as u32,
            debrief: h.debrief.trim().to_string(),
            lab_mode: h.lab_mode,
            conditions,
            practice,
            configurations,
            demographics,
            survey: Survey { min: s.min, max: s.max, min_label: s.min_label.clone(), max_label: s.max_label.clone(), items },
            hash: hex::encode(Sha256::digest(text.as_bytes())),
        })
    }

    /// The platform's completion code when the completion URL carries one (`cc=`).
    pub fn platform_completion_code(&self) -> Option<String> {
        let url = self.completion_url.as_ref()?;
        let query = url.split_once('?')?.1.split('#').next().unwrap_or("");
        query.split('&').find_map(|kv| kv.strip_prefix("cc=")).filter(|c| !c.is_empty() && !c.contains('{')).map(str::to_string)
    }

    pub fn condition(&self, name: &str) -> Option<&Condition> {
        self.conditions.iter().find(|c| c.name == name)
    }

    pub fn configuration(&self, name: &str) -> Option<&Configuration> {
        self.configurations.iter().find(|c| c.name == name).or((self.practice.name == name).then_some(&self.practice))
    }
}

fn configuration(lines: &Lines, kinds: &Kinds, gamma: Gamma, r: &RawConfiguration, field: &str) -> Result<Configuration, StudyFileError> {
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
    // The performance ratio divides by the optimal score: it must be positive.
    let table = Solver::covering([&game]).solve(&weights, gamma, TIE_TOLERANCE);
    let optimal = table.value(&game.start());
    if optimal <= 1e-9 {
        return Err(lines.err(
            &r.weights.span(),
            format!("{field}.weights"),
            format!("the optimal score of configuration {name:?} on its game is {optimal}, not positive, so the performance ratio would be meaningless"),
        ));
    }
    Ok(Configuration { name: name.clone(), weights, strategy: r.strategy.get_ref().trim().to_string(), game })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../study.toml");

    #[test]
    fn shipped_study_loads() {
        let s = Study::parse(SHIPPED).unwrap();
        assert_eq!(s.kinds.names(), ["duck", "lego"]);
        let names: Vec<&str> = s.configurations.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["divide_by_kind", "robot_leads", "human_solo", "robot_solo"]);
        let conds: Vec<(&str, Option<u8>)> = s.conditions.iter().map(|c| (c.name.as_str(), c.complexity)).collect();
        assert_eq!(conds, [("easy", Some(2)), ("medium", Some(3)), ("hard", Some(4)), ("explicit", None)]);
        assert_eq!(s.practice.game.horizon, 3);
        assert_eq!(s.survey.scales().len(), 7);
        assert_eq!(s.hash.len(), 64);
    }

    fn broken(from: &str, to: &str) -> StudyFileError {
        assert!(SHIPPED.contains(from), "{from}");
        Study::parse(&SHIPPED.replacen(from, to, 1)).unwrap_err()
    }

    fn line_of(needle: &str) -> usize {
        SHIPPED[..SHIPPED.find(needle).unwrap()].matches('\n').count() + 1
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

        let e = broken("hard = 4", "hard = 9");
        assert_eq!(e.field, "conditions.hard");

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
}
