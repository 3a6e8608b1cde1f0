//! The JSON API's wire types (SPEC section 4): every request body and every answer, with
//! the field names and shapes clients rely on. The server serializes them, the pages read
//! their fields, and the simulated participants and the HTTP tests deserialize them, so a
//! renamed field breaks the build instead of showing 0 or "".

use crate::study::bundle::DemonstrationJson;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;

pub mod client;
mod per_kind;
pub use per_kind::PerKind;

// ---------------------------------------------------------------- errors and health

/// `{"error": {"code", "message"}}`: every refusal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorDetail {
    pub code: String,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Health {
    /// `ok` only when reads and writes both work; else `unavailable` (with status 503).
    pub status: String,
    pub study_hash: String,
    /// `ok` or `failing`.
    pub reads: String,
    /// `ok`, `unavailable` (locked or busy past the busy timeout, read-only), `full` or `failing`.
    pub writes: String,
}

// ---------------------------------------------------------------- enrolment

/// `POST /api/v1/participants`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Enrolment {
    pub consent: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prolific_pid: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub study_id: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub session_id: Option<String>,
    /// Answers as the consent form sent them (numbers or strings); checked against the study.
    #[serde(default, skip_serializing_if = "Map::is_empty")]
    pub demographics: Map<String, Value>,
    #[serde(default)]
    pub simulated: bool,
}

/// A round and the configuration it plays, on the experimenter's side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundRef {
    pub index: usize,
    pub configuration: String,
}

/// A round as a participant's answers list it: numbered, and named only for a simulated
/// participant (a bot that plays or checks by the configuration). A person's answers never
/// name it: the name would give away the answer to the round's strategy question.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticipantRound {
    pub index: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub configuration: Option<String>,
}

/// The answer to enrolment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Enrolled {
    pub participant_id: String,
    pub token: String,
    pub condition: String,
    pub rounds: Vec<ParticipantRound>,
}

/// `GET /api/v1/me`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Me {
    pub participant_id: String,
    pub condition: String,
    pub stage: String,
    /// `null` outside the rounds.
    pub round: Option<u32>,
    pub rounds: Vec<ParticipantRound>,
    pub progress: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub completion_code: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub redirect_url: Option<String>,
}

// ---------------------------------------------------------------- teaching

/// `GET /api/v1/rounds/{i}/teaching`: what the participant's condition shows (never the
/// configuration's name, nor how the demonstrations were chosen).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TeachingMaterial {
    Demonstrations {
        k: u8,
        demonstrations: Vec<DemonstrationJson>,
    },
    ScoreSheet {
        rewards: Rewards,
        step_cost: f64,
    },
    /// Demonstrations, and the score sheet beside them and the game.
    DemonstrationsAndSheet {
        k: u8,
        demonstrations: Vec<DemonstrationJson>,
        rewards: Rewards,
        step_cost: f64,
    },
    /// Nothing to watch or read: the round's game can start at once.
    None,
}

impl TeachingMaterial {
    pub fn demonstrations(&self) -> &[DemonstrationJson] {
        match self {
            TeachingMaterial::Demonstrations { demonstrations, .. } | TeachingMaterial::DemonstrationsAndSheet { demonstrations, .. } => demonstrations,
            TeachingMaterial::ScoreSheet { .. } | TeachingMaterial::None => &[],
        }
    }

    /// The score sheet, when the round shows one.
    pub fn sheet(&self) -> Option<(&Rewards, f64)> {
        match self {
            TeachingMaterial::ScoreSheet { rewards, step_cost } | TeachingMaterial::DemonstrationsAndSheet { rewards, step_cost, .. } => Some((rewards, *step_cost)),
            _ => None,
        }
    }

    /// The `kind` tag, as the pages' scripts read it.
    pub fn kind(&self) -> &'static str {
        match self {
            TeachingMaterial::Demonstrations { .. } => "demonstrations",
            TeachingMaterial::ScoreSheet { .. } => "score_sheet",
            TeachingMaterial::DemonstrationsAndSheet { .. } => "demonstrations_and_sheet",
            TeachingMaterial::None => "none",
        }
    }
}

/// Points per kind picked, for each agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rewards {
    pub human: PerKind<f64>,
    pub robot: PerKind<f64>,
}

/// `POST /api/v1/rounds/{i}/teaching/viewed`: demonstration `j` (numbered from 0) counts as
/// watched once a complete play of it was recorded through `.../teaching/plays`; otherwise
/// 409 `not_watched` (or `too_fast`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Viewed {
    pub demonstration: i64,
    /// Accepted from older clients and not used: the play's end event carries its time and
    /// speed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub watched_ms: Option<i64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
}

/// `POST /api/v1/rounds/{i}/teaching/plays`: a play of a demonstration started, or it ended
/// (at its last step, or before it). The server stamps each event when it arrives; a play
/// counts as watching when it started at the first step, ended at the last, at 2x or slower,
/// and lasted at least the demonstration's steps at the player's fastest speed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlayEvent {
    pub demonstration: i64,
    pub event: PlayEventKind,
    /// The play's speed (1 is normal): at its start, and its fastest at its end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// End only: the milliseconds it ran by the player's own clock, pauses not counted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub watched_ms: Option<i64>,
    /// End only: the play reached the demonstration's last step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reached_end: Option<bool>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlayEventKind {
    Start,
    End,
}

// ---------------------------------------------------------------- games

/// A game as `GET`/`POST .../game` answer it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GameState {
    /// `null` for the practice game.
    pub round: Option<i64>,
    pub counts: PerKind<u8>,
    pub steps_left: i64,
    /// Turns played so far: the index of the next turn.
    pub turn: i64,
    pub score: f64,
    pub done: bool,
    pub history: Vec<TurnAnswer>,
    /// The practice game only, while it runs: what the robot goes for next, so that the
    /// practice can show a pick, a wait and a collision on purpose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_next: Option<String>,
    /// The practice game only, while it runs: what to try next.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub practice_hint: Option<PracticeHint>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimal_score: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub performance_ratio: Option<f64>,
}

/// The practice's suggestion for the next move, made from the game as it stands: the robot's
/// next choice and what the participant has already tried (a bump, a wait, a pick of their
/// own). Every move it suggests is legal in that state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PracticeHint {
    /// `bump`, `wait`, `pick`, or `free` once everything was tried.
    pub try_next: String,
    /// The moves that do it (action words, as a turn sends them).
    pub actions: Vec<String>,
    pub text: String,
}

/// `POST .../game/turns`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurnRequest {
    pub turn: u32,
    pub action: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision_ms: Option<f64>,
}

/// The answer to a turn (stored, and sent again for a resent turn).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TurnAnswer {
    /// The index of the turn just played.
    pub turn: i64,
    pub human: String,
    pub robot: String,
    pub collision: bool,
    pub reward: f64,
    pub score: f64,
    pub counts: PerKind<u8>,
    pub steps_left: u32,
    pub done: bool,
    /// The practice game only, after a turn that did not end it: the next move's hint, so
    /// that it shows together with the buttons.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub practice_hint: Option<PracticeHint>,
    /// With `performance_ratio`, only on the game's last turn.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimal_score: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub performance_ratio: Option<f64>,
}

// ---------------------------------------------------------------- questions

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrategyOption {
    pub id: String,
    pub text: String,
}

/// `GET /api/v1/rounds/{i}/strategy`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrategyQuestion {
    pub round: i64,
    pub question: String,
    pub options: Vec<StrategyOption>,
}

/// `GET /api/v1/checks/comprehension`: the attempt to answer now.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComprehensionCheck {
    /// 1 for the first attempt; send it back with the answers.
    pub attempt: u32,
    /// Attempts left, this one included.
    pub attempts_left: u32,
    /// The questions of this attempt: all of them at first, then those not yet answered
    /// right, each with the instructions' section that explains it.
    pub items: Vec<ComprehensionQuestion>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComprehensionQuestion {
    pub id: String,
    pub question: String,
    /// The answer is an option's index.
    pub options: Vec<String>,
    /// After a wrong answer: the section of the instructions to read again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub section: Option<InstructionSection>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstructionSection {
    pub id: String,
    pub title: String,
    /// Its screen of the instructions (`/study/instructions/{screen}`).
    pub screen: u32,
}

/// `POST /api/v1/checks/comprehension`: an option index for every question of the attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComprehensionAnswers {
    pub attempt: u32,
    pub answers: BTreeMap<String, u32>,
}

/// The answer to an attempt. The same attempt sent again with the same answers gets it again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComprehensionResult {
    pub attempt: u32,
    /// Every question answered right by now: the study goes on to its first round.
    pub passed: bool,
    /// The questions this attempt answered wrongly.
    pub wrong: Vec<String>,
    pub attempts_left: u32,
    /// No attempt left: the participant is asked to return the submission.
    pub screened_out: bool,
    /// The platform's code for screened-out participants, when the study gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub completion_code: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub redirect_url: Option<String>,
}

/// `POST /api/v1/rounds/{i}/strategy`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrategyChoice {
    pub choice: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurveyItem {
    pub id: String,
    pub scale: String,
    pub text: String,
    pub reverse: bool,
}

/// `GET /api/v1/survey`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Survey {
    pub min: i64,
    pub max: i64,
    pub min_label: String,
    pub max_label: String,
    pub items: Vec<SurveyItem>,
}

/// `POST /api/v1/survey`: item id to answer. Values stay JSON so that a wrong type is
/// refused with the item's name rather than as a malformed body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurveyAnswers {
    pub answers: Map<String, Value>,
}

/// `POST /api/v1/complete`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Completion {
    pub completion_code: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub redirect_url: Option<String>,
}

// ---------------------------------------------------------------- admin

/// Mean and standard error of a measure over participants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    pub n: usize,
    pub mean: Option<f64>,
    pub se: Option<f64>,
}

/// `GET /api/v1/admin/summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub study_hash: String,
    pub simulated: String,
    pub participants: usize,
    pub conditions: Vec<ConditionSummary>,
    pub balance: Balance,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionSummary {
    pub condition: String,
    /// `null` in the explicit condition.
    pub complexity: Option<u8>,
    pub total: usize,
    pub completed: usize,
    pub active: usize,
    pub abandoned: usize,
    pub excluded: usize,
    pub simulated: usize,
    pub by_stage: BTreeMap<String, usize>,
    pub performance_ratio: Stat,
    pub strategy_accuracy: Stat,
}

/// What assignment balances: the participants of the version shown and of one phase (the
/// phase asked for, the bots when only bots are shown, else the study's phase now).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Balance {
    pub conditions: Vec<String>,
    pub counted: Vec<usize>,
    pub spread: usize,
    pub active_window_minutes: u32,
}

/// `GET /api/v1/admin/participants`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticipantList {
    pub participants: Vec<ParticipantEntry>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticipantEntry {
    pub participant_id: String,
    /// The study phase they enrolled in: `pilot`, `live` or `simulated`.
    #[serde(default)]
    pub phase: String,
    pub condition: String,
    pub stage: String,
    pub round: i64,
    pub status: String,
    /// Excluded by the experimenter (`exclusion_reason` says why).
    pub excluded: bool,
    pub exclusion_reason: Option<String>,
    /// Every exclusion, in the study file's order of its rules: rule ids, then `manual`.
    #[serde(default)]
    pub excluded_by: Vec<String>,
    pub simulated: bool,
    pub created_at: String,
    pub completed_at: Option<String>,
}

/// A declared exclusion rule a participant broke: what was measured against the bound.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuleBreach {
    pub rule: String,
    pub reason: String,
    pub value: f64,
    pub bound: String,
    pub applied_at: String,
}

/// `GET /api/v1/admin/participants/{code}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticipantDetail {
    pub participant_id: String,
    /// The study phase they enrolled in: `pilot`, `live` or `simulated`.
    #[serde(default)]
    pub phase: String,
    pub condition: String,
    pub stage: String,
    pub round: i64,
    pub status: String,
    pub rounds: Vec<RoundRef>,
    pub latin_row: i64,
    pub simulated: bool,
    /// Excluded by the experimenter (`exclusion_reason` says why).
    pub excluded: bool,
    pub exclusion_reason: Option<String>,
    /// The study's exclusion rules this participant broke, when they finished.
    #[serde(default)]
    pub rule_exclusions: Vec<RuleBreach>,
    /// As stored: the study file decides the answers' names and types.
    pub demographics: Value,
    pub created_at: String,
    pub completed_at: Option<String>,
    pub completion_code: Option<String>,
    pub games: Vec<GameDetail>,
    pub strategy: Vec<StrategyDetail>,
    pub survey: Vec<SurveyDetail>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GameDetail {
    /// `null` for the practice game.
    pub round: Option<i64>,
    pub practice: bool,
    pub configuration: String,
    pub score: f64,
    pub optimal_score: f64,
    pub performance_ratio: Option<f64>,
    pub done: bool,
    pub fluency: Fluency,
    pub turns: Vec<TurnDetail>,
}

/// Hoffman's turn-based fluency measures; `null` until the game ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fluency {
    pub human_idle_share: Option<f64>,
    pub robot_idle_share: Option<f64>,
    pub concurrent_share: Option<f64>,
    pub collisions: Option<i64>,
    pub mean_decision_ms: Option<f64>,
}

/// A played turn beside the optimal joint action of the state before it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TurnDetail {
    pub turn: i64,
    pub counts: PerKind<u8>,
    pub steps_left: i64,
    pub human: String,
    pub robot: String,
    pub collision: bool,
    pub reward: f64,
    pub score: f64,
    pub optimal_human: Option<String>,
    pub optimal_robot: Option<String>,
    pub optimal_value: Option<f64>,
    pub decision_ms: Option<f64>,
    pub shown_at: String,
    pub received_at: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrategyDetail {
    pub round: i64,
    pub configuration: String,
    pub choice: String,
    pub correct: bool,
    pub answered_at: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurveyDetail {
    pub item: String,
    /// `null` for an item no longer in the study file.
    pub scale: Option<String>,
    pub text: Option<String>,
    pub reverse: Option<bool>,
    pub raw: i64,
    pub scored: Option<i64>,
}

/// `POST /api/v1/admin/participants/{code}/exclusion`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exclusion {
    pub excluded: bool,
    #[serde(default)]
    pub reason: Option<String>,
}

/// `GET /api/v1/admin/live`: the participants at work now, newest action first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiveMonitor {
    /// Minutes without an action after which a participant no longer counts as active.
    pub active_window_minutes: u32,
    /// Unfinished participants who acted within the window.
    pub active: usize,
    /// Unfinished participants idle longer than the window but shown (up to twice it).
    pub idle: usize,
    pub participants: Vec<LiveParticipant>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiveParticipant {
    pub participant_id: String,
    pub condition: String,
    pub stage: String,
    /// The round of a round stage (teaching, game, strategy); none elsewhere.
    pub round: Option<i64>,
    pub last_action_at: String,
    pub seconds_since_last_action: i64,
    /// Idle longer than the active window.
    pub idle: bool,
    pub simulated: bool,
    pub excluded: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn teaching_material_carries_its_kind_and_kinds_keep_the_study_order() {
        let names = ["lego".to_string(), "duck".to_string()];
        let sheet = TeachingMaterial::ScoreSheet { rewards: Rewards { human: PerKind::new(&names, [3.0, 1.0]), robot: PerKind::new(&names, [1.0, 3.0]) }, step_cost: -1.0 };
        let text = serde_json::to_string(&sheet).unwrap();
        assert_eq!(text, r#"{"kind":"score_sheet","rewards":{"human":{"lego":3.0,"duck":1.0},"robot":{"lego":1.0,"duck":3.0}},"step_cost":-1.0}"#);
        assert_eq!(serde_json::from_str::<TeachingMaterial>(&text).unwrap(), sheet);
        assert_eq!(serde_json::to_string(&TeachingMaterial::None).unwrap(), r#"{"kind":"none"}"#);
        let both = TeachingMaterial::DemonstrationsAndSheet {
            k: 2,
            demonstrations: vec![],
            rewards: Rewards { human: PerKind::new(&names, [3.0, 1.0]), robot: PerKind::new(&names, [1.0, 3.0]) },
            step_cost: -1.0,
        };
        let text = serde_json::to_string(&both).unwrap();
        assert!(text.starts_with(r#"{"kind":"demonstrations_and_sheet","k":2,"demonstrations":[],"rewards":"#), "{text}");
        assert_eq!(serde_json::from_str::<TeachingMaterial>(&text).unwrap(), both);
        assert_eq!(both.sheet().map(|(_, c)| c), Some(-1.0));
    }

    #[test]
    fn a_turn_answer_names_the_end_only_on_the_last_turn() {
        let mut a = TurnAnswer {
            turn: 0,
            human: "duck".into(),
            robot: "none".into(),
            collision: false,
            reward: 2.0,
            score: 2.0,
            counts: PerKind::default(),
            steps_left: 1,
            done: false,
            practice_hint: None,
            optimal_score: None,
            performance_ratio: None,
        };
        assert!(!serde_json::to_string(&a).unwrap().contains("optimal_score"));
        a.optimal_score = Some(2.0);
        a.performance_ratio = Some(1.0);
        let text = serde_json::to_string(&a).unwrap();
        assert_eq!(serde_json::from_str::<TurnAnswer>(&text).unwrap(), a);
    }
}
