//! `participants.csv`: one row per participant, with the study's demographic questions.

use super::{Column, Exporter, Sink, logical, opt_num, opt_text, stream, text};
use crate::store::export_rows::ParticipantExport;
use crate::study::{DemographicKind, Study, asks_for_description, description_key};

pub(super) const COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code (never a recruiting-platform id)"),
    Column("condition", "factor", "between-subjects condition: a demonstration complexity (e.g. easy, medium, hard) or explicit (score sheet)"),
    Column("latin_row", "integer", "row of the balanced Latin square that ordered the rounds (0-based)"),
    Column("round_order", "string", "configurations in the order played, separated by |"),
    Column(
        "stage",
        "factor",
        "where the participant is or ended: instructions, practice, comprehension, teaching, game, strategy, survey, completion, done, or screened_out (failed every attempt of the comprehension check)",
    ),
    Column("current_round", "integer", "round of the current stage (0-based); NA outside rounds"),
    Column("status", "factor", "completed, active (seen within the active window) or abandoned"),
    Column("simulated", "logical", "TRUE for a simulated participant (bot)"),
    Column("excluded", "logical", "TRUE when the participant is left out of the analysis: by a declared exclusion rule (excluded_by) or by the experimenter"),
    Column("excluded_by", "string", "the first exclusion rule of the study file the participant broke (its id), or manual for the experimenter's exclusion; NA when included"),
    Column("rules_broken", "string", "every exclusion rule broken, in the study file's order, separated by |; NA when none"),
    Column("exclusion_reason", "string", "the experimenter's reason for excluding; NA when not excluded by the experimenter"),
    Column("created_at", "datetime", "consent given (ISO-8601, UTC)"),
    Column("completed_at", "datetime", "completion code issued (ISO-8601, UTC); NA when not completed"),
    Column("completion_code", "string", "the code the completion page showed (the platform's code when the completion URL carries one); NA when not completed"),
    Column("last_seen_at", "datetime", "last request that changed the participant's data (ISO-8601, UTC)"),
    Column("rounds_finished", "integer", "round games finished (practice not counted)"),
    Column("mean_performance_ratio", "number", "mean over finished rounds of team score / optimal score"),
    Column("strategy_accuracy", "number", "share of strategy questions answered with the round's configuration"),
    super::STUDY_VERSION,
    super::PHASE,
];

/// A simulated participant's own parameters, as `coteach simulate` drew them (NA for people
/// and for bots of a run that stored none): what made this bot differ from the others.
pub(super) const BOT_COLUMNS: &[Column] = &[
    Column("bot_rationality", "number", "simulated participants only: the softmax rationality of the bot's play (unit-norm action values); NA for people"),
    Column(
        "bot_complexity_noise",
        "number",
        "simulated participants only: lambda of the demonstration learner, a demonstration of N objects taken as rational at beta / (1 + lambda (N - 1)); NA for people",
    ),
    Column("bot_memory", "integer", "simulated participants only: demonstrations remembered per round, the last ones shown; NA for people and for a bot that remembers all"),
    Column(
        "bot_plan_depth",
        "integer",
        "simulated participants only: lookahead of the score-sheet learner, in steps; NA for people and for a bot that solves the joint game exactly",
    ),
    Column(
        "bot_sheet_errors",
        "number",
        "simulated participants only: the chance of misreading each number of the score sheet (taken as another number of the sheet); NA for people",
    ),
    Column("bot_decision_ms", "number", "simulated participants only: the median decision time the bot reports, ms; NA for people"),
    Column("bot_careless", "number", "simulated participants only: the chance of answering each questionnaire item at random without reading it; NA for people"),
];

/// The fixed columns, one per demographic question of the study, then the bots' parameters.
pub(super) fn columns(study: &Study) -> Vec<(String, &'static str, String)> {
    let mut v = super::fixed(COLUMNS);
    for d in &study.demographics {
        let ty = match d.kind {
            DemographicKind::Number => "integer",
            DemographicKind::Choice(_) => "factor",
        };
        v.push((format!("demographic_{}", d.id), ty, format!("{} (optional; NA when not given)", d.label)));
        if let Some(choice) = describing_choice(d) {
            v.push((
                format!("demographic_{}", description_key(&d.id)),
                "string",
                format!("{}: the participant's own words with “{choice}” (optional; NA when not given)", d.label),
            ));
        }
    }
    v.extend(super::fixed(BOT_COLUMNS));
    v
}

/// The choice of a demographic that asks for a self-description, if any.
fn describing_choice(d: &crate::study::file::Demographic) -> Option<&str> {
    match &d.kind {
        DemographicKind::Choice(c) => c.iter().find(|c| asks_for_description(c)).map(String::as_str),
        DemographicKind::Number => None,
    }
}

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let since = crate::store::minutes_ago(ex.study.active_window_minutes);
    stream(sink, ex.store.export_participants(ex.people()), |r| row(ex, &since, r)).await
}

fn row(ex: &Exporter<'_>, since: &str, r: &ParticipantExport) -> Vec<String> {
    let status = if r.completed_at.is_some() {
        "completed"
    } else if r.last_seen_at.as_str() >= since {
        "active"
    } else {
        "abandoned"
    };
    let demo: serde_json::Value = serde_json::from_str(&r.demographics).unwrap_or_default();
    let in_round = r.stage.has_round();
    let mut row = vec![
        text(&r.who.code),
        text(&r.who.condition),
        r.latin_row.to_string(),
        text(&r.round_order.join("|")),
        text(r.stage.as_str()),
        if in_round { r.round.to_string() } else { "NA".into() },
        status.into(),
        logical(r.who.simulated),
        logical(r.who.excluded),
        opt_text(&r.excluded_by),
        opt_text(&r.rules_broken),
        opt_text(&r.exclusion_reason),
        text(&r.created_at),
        opt_text(&r.completed_at),
        opt_text(&r.completion_code),
        text(&r.last_seen_at),
        r.rounds_finished.to_string(),
        opt_num(r.mean_ratio),
        opt_num(r.strategy_accuracy),
        text(r.who.study_version.as_deref().unwrap_or("NA")),
        text(r.who.phase.as_str()),
    ];
    let cell = |v: &serde_json::Value| match v {
        serde_json::Value::Null => "NA".into(),
        serde_json::Value::String(s) => text(s),
        v => text(&v.to_string()),
    };
    for d in &ex.study.demographics {
        row.push(cell(&demo[&d.id]));
        if describing_choice(d).is_some() {
            row.push(cell(&demo[&description_key(&d.id)]));
        }
    }
    let count = |c: Option<i64>| c.map_or_else(|| "NA".to_string(), |c| c.to_string());
    row.extend([
        opt_num(r.bot_rationality),
        opt_num(r.bot_complexity_noise),
        count(r.bot_memory),
        count(r.bot_plan_depth),
        opt_num(r.bot_sheet_errors),
        opt_num(r.bot_decision_ms),
        opt_num(r.bot_careless),
    ]);
    row
}
