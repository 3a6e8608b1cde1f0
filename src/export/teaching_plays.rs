//! `teaching_plays.csv`: one row per play of a demonstration: when it started and ended,
//! how long it ran and at what speed, and whether it ran to the end (what counts as watched).

use super::{Column, Exporter, PAGE, Sink, keyset, logical, opt_num, opt_text, text, who};
use crate::store::export_rows::PlayExport;

pub(super) const COLUMNS: &[Column] = &[
    Column("round", "integer", "round index (0-based) the demonstration taught"),
    Column("configuration", "factor", "reward configuration of the round"),
    Column("demonstration", "integer", "index of the demonstration in the round's teaching set (0-based)"),
    Column("play", "integer", "the participant's plays of this demonstration, counted from 1"),
    Column("steps", "integer", "steps of the demonstration"),
    Column("started_at", "datetime", "the play started (ISO-8601, UTC)"),
    Column("ended_at", "datetime", "the play reached the last step (ISO-8601, UTC); NA for a play left before its end"),
    Column("watched_ms", "number", "milliseconds the play ran, pauses not counted; NA when not reported"),
    Column("speed", "number", "playback speed at the end of the play (1 = normal)"),
    Column("complete", "logical", "the play ran from the first step to the last at 2x or slower: it counts as watched"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    // A play's number among the participant's plays of the same demonstration: plays come in
    // id order, so counting the earlier ones on the way is enough, also across pages.
    let counter = std::sync::Mutex::new(std::collections::HashMap::<(i64, i64, i64), u32>::new());
    keyset(
        sink,
        0,
        |after| ex.store.export_plays(after, ex.people(), PAGE),
        |r| r.id,
        |r| {
            let key = (r.participant_id, r.round, r.demonstration);
            let n = {
                let mut c = counter.lock().expect("not poisoned");
                let n = c.entry(key).or_insert(0);
                *n += 1;
                *n
            };
            row(r, n)
        },
    )
    .await
}

fn row(r: &PlayExport, n: u32) -> Vec<String> {
    let mut row = who(&r.who);
    row.extend([
        r.round.to_string(),
        r.round_order.get(r.round as usize).map(|c| text(c)).unwrap_or_else(|| "NA".into()),
        r.demonstration.to_string(),
        n.to_string(),
        r.steps.map(|s| s.to_string()).unwrap_or_else(|| "NA".into()),
        text(&r.started_at),
        opt_text(&r.ended_at),
        r.watched_ms.map(|m| m.to_string()).unwrap_or_else(|| "NA".into()),
        opt_num(r.speed),
        logical(r.complete),
    ]);
    row
}
