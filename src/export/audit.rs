//! `audit.csv`: one row per exclusion, inclusion, deletion and phase switch, oldest first.
//! Never the deleted data: the random participant code, their phase and the reason given.

use super::{Column, Exporter, Sink, opt_text, stream, text};
use crate::store::export_rows::AuditRow;

pub(super) const COLUMNS: &[Column] = &[
    Column("at", "datetime", "when the experimenter did it (ISO-8601, UTC)"),
    Column("action", "factor", "exclude, include (an exclusion undone), delete (a participant's data deleted on request) or phase (the study switched between pilot and live)"),
    Column("participant", "string", "random participant code; NA for a phase switch. A deleted participant's code is in no other file"),
    Column("phase", "factor", "the participant's phase (pilot, live, simulated), or for a phase switch the phase switched to"),
    Column("reason", "string", "the reason the experimenter gave; NA when none"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    stream(sink, ex.store.export_audit(), row).await
}

fn row(r: &AuditRow) -> Vec<String> {
    vec![text(&r.at), text(&r.action), opt_text(&r.participant), opt_text(&r.phase.map(|p| p.as_str().to_string())), opt_text(&r.reason)]
}
