//! What paying on the recruiting platform needs, kept with the platform ids in the
//! confidential folder: `prolific_approvals.csv` (every finished participant, APPROVE or
//! REVIEW with the reason) and `prolific_bonuses.csv` in Prolific's bulk-bonus format
//! (`id,amount` lines, no header) from the study's `[study.bonus]` rule. A finisher deleted on
//! their request is in both, after everyone else, from the payment line their deletion kept
//! (`withdrawn_payments`) until the experimenter has paid them: withdrawing never costs pay
//! that was earned.

use super::{Column, Exporter, Sink, opt_text, stream, text};
use crate::store::export_rows::FinishedExport;

pub(super) const APPROVAL_COLUMNS: &[Column] = &[
    Column("participant_id", "string", "recruiting-platform participant id: CONFIDENTIAL"),
    Column(
        "status",
        "factor",
        "APPROVE; RETURN for a participant screened out by the comprehension check (asked to return the submission, not rejected); REVIEW for one excluded by a declared rule or by the experimenter",
    ),
    Column("reason", "string", "why: the rule broken with what was measured and the bound, the experimenter's reason, or the screening; NA for APPROVE"),
    Column("completion_code", "string", "the completion code the participant was given"),
];

/// Prolific's bulk bonus takes `participant_id,amount` lines and nothing else.
pub(super) const BONUS_COLUMNS: &[Column] = &[
    Column("id", "string", "recruiting-platform participant id: CONFIDENTIAL (no header row in the file)"),
    Column("amount", "number", "bonus in the platform's currency, two decimals, from [study.bonus]"),
];

pub(super) async fn write_approvals(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    stream(sink, ex.store.export_finished_on_platform(), |r| approval(ex, r)).await?;
    stream(sink, ex.store.export_withdrawn_payments(), |r| approval(ex, r)).await
}

fn approval(ex: &Exporter<'_>, r: &FinishedExport) -> Vec<String> {
    let (status, reason) = if r.stage == crate::study::Stage::ScreenedOut {
        ("RETURN", Some("screened out by the comprehension check: asked to return the submission".to_string()))
    } else if let Some(rule) = &r.rule {
        let why = ex.study.exclusions.iter().find(|x| &x.id == rule).map(|x| x.reason.clone()).unwrap_or_default();
        let measured = r.rule_value.map(|v| format!(", measured {v}, bound {}", r.rule_bound.as_deref().unwrap_or("?"))).unwrap_or_default();
        ("REVIEW", Some(format!("exclusion rule {rule}: {why}{measured}")))
    } else if r.excluded {
        ("REVIEW", Some(r.exclusion_reason.clone().filter(|s| !s.trim().is_empty()).unwrap_or_else(|| "excluded by the experimenter".into())))
    } else {
        ("APPROVE", None)
    };
    vec![text(&r.prolific_pid), status.into(), opt_text(&reason), opt_text(&r.completion_code)]
}

/// Excluded participants are reviewed, not rewarded; an amount of 0 is not a bonus.
pub(super) async fn write_bonuses(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let Some(rule) = ex.study.bonus else { return Ok(()) };
    // Those still in the data, then the withdrawn finishers (ids of two tables: two passes).
    for withdrawn in [false, true] {
        let mut rows = if withdrawn { ex.store.export_withdrawn_payments() } else { ex.store.export_finished_on_platform() };
        while let Some(page) = rows.next_page().await? {
            let lines: Vec<Vec<String>> = page
                .iter()
                // Excluded or screened-out participants are reviewed or returned, not rewarded.
                .filter(|r| !r.excluded && r.rule.is_none() && r.stage != crate::study::Stage::ScreenedOut)
                .filter_map(|r| {
                    let amount = rule.amount(r.mean_ratio.unwrap_or(0.0));
                    (amount > 0.0).then(|| vec![text(&r.prolific_pid), format!("{amount:.2}")])
                })
                .collect();
            sink.send(super::rows_to_csv(lines)?).await?;
        }
    }
    Ok(())
}
