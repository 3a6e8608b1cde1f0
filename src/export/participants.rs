//! `participants.csv`: one row per participant, with the study's demographic questions.

use super::{Column, Exporter, PAGE, Sink, keyset, logical, opt_num, opt_text, text};
use crate::store::export_rows::ParticipantExport;
use crate::study::{DemographicKind, Study};

pub(super) const COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code (never a recruiting-platform id)"),
    Column("condition", "factor", "between-subjects condition: a demonstration complexity (e.g. easy, medium, hard) or explicit (score sheet)"),
    Column("latin_row", "integer", "row of the balanced Latin square that ordered the rounds (0-based)"),
    Column("round_order", "string", "configurations in the order played, separated by |"),
    Column("stage", "factor", "where the participant is or ended: practice, teaching, game, strategy, survey, completion, done"),
    Column("current_round", "integer", "round of the current stage (0-based); NA outside rounds"),
    Column("status", "factor", "completed, active (seen within the active window) or abandoned"),
    Column("simulated", "logical", "TRUE for a simulated participant (bot)"),
    Column("excluded", "logical", "TRUE when the experimenter excluded the participant; statistics leave them out"),
    Column("exclusion_reason", "string", "the experimenter's reason for excluding; NA when not excluded"),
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

/// The fixed columns, then one per demographic question of the study.
pub(super) fn columns(study: &Study) -> Vec<(String, &'static str, String)> {
    let mut v = super::fixed(COLUMNS);
    for d in &study.demographics {
        let ty = match d.kind {
            DemographicKind::Number => "integer",
            DemographicKind::Choice(_) => "factor",
        };
        v.push((format!("demographic_{}", d.id), ty, format!("{} (optional; NA when not given)", d.label)));
    }
    v
}

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let since = crate::store::minutes_ago(ex.study.active_window_minutes);
    let sim = ex.simulated.as_str();
    keyset(sink, 0, |after| ex.store.export_participants(after, sim, ex.version.as_deref(), PAGE), |r| r.p.id, |r| row(ex, &since, r)).await
}

fn row(ex: &Exporter<'_>, since: &str, r: &ParticipantExport) -> Vec<String> {
    let p = &r.p;
    let status = if p.completed_at.is_some() {
        "completed"
    } else if p.last_seen_at.as_str() >= since {
        "active"
    } else {
        "abandoned"
    };
    let demo: serde_json::Value = serde_json::from_str(&p.demographics).unwrap_or_default();
    let in_round = p.stage.has_round();
    let mut row = vec![
        text(&p.code),
        text(&p.condition),
        p.latin_row.to_string(),
        text(&p.rounds().join("|")),
        text(p.stage.as_str()),
        if in_round { p.round.to_string() } else { "NA".into() },
        status.into(),
        logical(p.simulated),
        logical(p.excluded),
        opt_text(&p.exclusion_reason),
        text(&p.created_at),
        opt_text(&p.completed_at),
        opt_text(&p.completion_code),
        text(&p.last_seen_at),
        r.rounds_finished.to_string(),
        opt_num(r.mean_ratio),
        opt_num(r.strategy_accuracy),
        text(p.study_version()),
        text(&p.phase),
    ];
    for d in &ex.study.demographics {
        row.push(match &demo[&d.id] {
            serde_json::Value::Null => "NA".into(),
            serde_json::Value::String(s) => text(s),
            v => text(&v.to_string()),
        });
    }
    row
}
