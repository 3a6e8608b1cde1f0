//! The experimenter's live monitor: who is in the study now, where, and for how long they
//! have not acted, so that a stuck or vanished participant is seen while the study runs.

use super::{AppResult, Context};
use crate::api::{LiveMonitor, LiveParticipant};
use crate::store::minutes_ago;

/// At most this many rows: the monitor is for watching, the participant list for searching.
const SHOWN: i64 = 200;

pub async fn live_monitor(ctx: &Context) -> AppResult<LiveMonitor> {
    let window = ctx.study.active_window_minutes;
    // Twice the window: those idle past it are shown, flagged, before they count as abandoned.
    let rows = ctx.store.unfinished_since(&minutes_ago(window.saturating_mul(2)), SHOWN).await?;
    let now = time::OffsetDateTime::now_utc();
    let participants: Vec<LiveParticipant> = rows
        .into_iter()
        .map(|p| {
            let seconds = time::OffsetDateTime::parse(&p.last_seen_at, &time::format_description::well_known::Rfc3339).map(|t| (now - t).whole_seconds().max(0)).unwrap_or(0);
            let in_round = p.stage.has_round();
            LiveParticipant {
                participant_id: p.code,
                condition: p.condition,
                round: in_round.then_some(p.round),
                stage: p.stage.as_str().to_string(),
                last_action_at: p.last_seen_at,
                seconds_since_last_action: seconds,
                idle: seconds > i64::from(window) * 60,
                simulated: p.simulated,
                excluded: p.excluded,
            }
        })
        .collect();
    let idle = participants.iter().filter(|p| p.idle).count();
    Ok(LiveMonitor { active_window_minutes: window, active: participants.len() - idle, idle, participants })
}

/// "4 s", "3 min 05 s", "1 h 02 min": idle times as an experimenter reads them.
pub fn idle_for(seconds: i64) -> String {
    match seconds {
        s if s < 60 => format!("{s} s"),
        s if s < 3600 => format!("{} min {:02} s", s / 60, s % 60),
        s => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn idle_times_read_as_minutes_and_hours() {
        assert_eq!(super::idle_for(4), "4 s");
        assert_eq!(super::idle_for(185), "3 min 05 s");
        assert_eq!(super::idle_for(3720), "1 h 02 min");
    }
}
