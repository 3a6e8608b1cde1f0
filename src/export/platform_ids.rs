//! `platform_ids_CONFIDENTIAL.csv`: the recruiting platform's ids, for payment only.

use super::{Column, Exporter, Sink, opt_text, stream, text};

pub(super) const COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code, as in the analysis tables"),
    Column("prolific_pid", "string", "recruiting-platform participant id: CONFIDENTIAL, for payment only"),
    Column("study_id", "string", "recruiting-platform study id"),
    Column("session_id", "string", "recruiting-platform session id"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    stream(sink, ex.store.export_platform_ids(), |r| vec![text(&r.code), opt_text(&r.prolific_pid), opt_text(&r.study_id), opt_text(&r.session_id)]).await
}
