//! `teaching_plays.csv`: one row per play of a demonstration as the server recorded it: when
//! its start and end events arrived, what the end event said, and whether it counts as
//! watching.

use super::{Column, Exporter, Sink, logical, millis_between, opt_num, opt_text, stream, text, who};
use crate::store::export_rows::PlayExport;

pub(super) const COLUMNS: &[Column] = &[
    Column("round", "integer", "round index (0-based) the demonstration taught"),
    Column("configuration", "factor", "reward configuration of the round"),
    Column("demonstration", "integer", "index of the demonstration in the round's teaching set (0-based; the page numbers it from 1)"),
    Column("play", "integer", "the participant's plays of this demonstration, counted from 1"),
    Column("steps", "integer", "steps of the demonstration"),
    Column("started_at", "datetime", "the play's start event reached the server (ISO-8601, UTC)"),
    Column("ended_at", "datetime", "the play's end event reached the server (ISO-8601, UTC); NA when none did (the page was left, or another play started first)"),
    Column("play_ms", "number", "ended_at - started_at in milliseconds, on the server's clock; NA without an end event"),
    Column("reached_end", "logical", "the end event said the play reached the last step (FALSE: stopped before it, or stepped by hand); NA without an end event"),
    Column("watched_ms", "number", "milliseconds the play ran by the player's own clock, pauses not counted, as its end event reported; NA when not reported"),
    Column("speed", "number", "the play's fastest playback speed, as the player reported it (1 = normal); NA when not reported"),
    Column("replaced_at", "datetime", "another play started before this one ended (the player plays one at a time): this one can no longer count; NA otherwise"),
    Column(
        "complete",
        "logical",
        "the play counts as watching: an end event at the last step, at 2x or slower, and play_ms at least the demonstration's steps x 975 ms (one step at the player's fastest speed, 2x; the study's min_step_ms when longer; no minimum when min_step_ms = 0); simulated participants by their own clock (watched_ms)",
    ),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    // A play's number among the participant's plays of the same demonstration: plays come in
    // id order, so counting the earlier ones on the way is enough, also across pages.
    let counter = std::sync::Mutex::new(std::collections::HashMap::<(i64, i64, i64), u32>::new());
    stream(sink, ex.store.export_plays(ex.people()), |r| {
        let key = (r.participant_id, r.round, r.demonstration);
        let n = {
            let mut c = counter.lock().expect("not poisoned");
            let n = c.entry(key).or_insert(0);
            *n += 1;
            *n
        };
        row(r, n)
    })
    .await
}

fn row(r: &PlayExport, n: u32) -> Vec<String> {
    let mut row = who(&r.who);
    let ms = r.ended_at.as_deref().and_then(|e| millis_between(&r.started_at, e));
    row.extend([
        r.round.to_string(),
        r.round_order.get(r.round as usize).map(|c| text(c)).unwrap_or_else(|| "NA".into()),
        r.demonstration.to_string(),
        n.to_string(),
        r.steps.map(|s| s.to_string()).unwrap_or_else(|| "NA".into()),
        text(&r.started_at),
        opt_text(&r.ended_at),
        opt_num(ms),
        r.reached_end.map(logical).unwrap_or_else(|| "NA".into()),
        r.watched_ms.map(|m| m.to_string()).unwrap_or_else(|| "NA".into()),
        opt_num(r.speed),
        opt_text(&r.replaced_at),
        logical(r.complete),
    ]);
    row
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_codebook_names_the_players_fastest_step() {
        let complete = super::COLUMNS.iter().find(|c| c.0 == "complete").unwrap();
        assert!(complete.2.contains(&format!("x {} ms", crate::app::teaching::fastest_step_ms())), "{}", complete.2);
    }
}
