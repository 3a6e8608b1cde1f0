//! `stage_events.csv`: one row per stage a participant entered: when they reached it, when
//! its page was first shown, and the time on the page (until the next stage's page).

use super::{Column, Exporter, Sink, millis_between, opt_num, opt_text, stream, text, who};
use crate::store::export_rows::StageExport;
use crate::study::Stage;

pub(super) const COLUMNS: &[Column] = &[
    Column("stage", "factor", "the stage entered: instructions, practice, comprehension, teaching, game, strategy, survey, completion, done, screened_out"),
    Column("round", "integer", "round of a round stage (teaching, game, strategy; 0-based); NA for the others"),
    Column(
        "entered_at",
        "datetime",
        "the stage's page was first shown (ISO-8601, UTC): for teaching, its first paint in the participant's browser as the page reported it, else when it was sent; for the other stages, when the page was sent to the browser; for a stage whose page was not sent at that stage (API clients; the practice, whose page itself opens it from the instructions), reached_at",
    ),
    Column("reached_at", "datetime", "the step before was answered and the participant reached the stage (ISO-8601, UTC); the first stage, instructions, at consent"),
    Column("left_at", "datetime", "entered_at of the participant's next stage (ISO-8601, UTC); NA while there, or where they stopped"),
    Column(
        "stage_ms",
        "number",
        "left_at - entered_at in milliseconds: the time on the stage's page (a game's last animation and game-over screen count to the game, not to the strategy question or the next round's teaching)",
    ),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    stream(sink, ex.store.export_stage_events(ex.people()), row).await
}

fn row(r: &StageExport) -> Vec<String> {
    let in_round = Stage::parse(&r.stage).is_some_and(Stage::has_round);
    let entered = r.shown_at.as_deref().unwrap_or(&r.reached_at);
    let left = r.next_shown_at.as_deref().or(r.next_reached_at.as_deref());
    let ms = left.and_then(|l| millis_between(entered, l));
    let mut row = who(&r.who);
    row.extend([text(&r.stage), if in_round { r.round.to_string() } else { "NA".into() }, text(entered), text(&r.reached_at), opt_text(&left.map(str::to_string)), opt_num(ms)]);
    row
}
