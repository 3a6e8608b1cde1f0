//! Rows of the CSV exports, each table read by one statement and handed on a page at a time
//! as it is read (`Rows`), so that a large study never sits in memory and no page reads the
//! table again up to where the last one ended (the keyset pages did: 10,000 participants'
//! teaching views took 15 s). These are the experimenter's long reads: on sqlx's pool, on
//! its own threads, with row types of their own. Every query of the participants' files is
//! built the same way: the participant columns (`WHO`), the table's own, the filter (the
//! `Selection`) and the order; `QueryBuilder` numbers each parameter as it is bound, so no
//! query counts its placeholders by hand.

use super::{Store, StoreError, StoreResult};
use crate::study::selection::{PhaseChoice, Selection, SimulatedFilter};
use crate::study::{Phase, Stage};
use sqlx::sqlite::SqliteRow;
use sqlx::{FromRow, QueryBuilder, Sqlite};

/// The participant columns that lead every per-participant file (`Who`). `excluded`: left
/// out of the analysis, by the experimenter or by a declared rule.
const WHO: &str = "p.code, p.condition, (p.excluded OR EXISTS (SELECT 1 FROM rule_exclusions r WHERE r.participant_id = p.id)) AS excluded, p.simulated, p.study_version, p.phase";

/// The first declared rule that excluded participant `p`, else `manual` for the
/// experimenter's exclusion; NULL when included.
const EXCLUDED_BY: &str = "COALESCE((SELECT r.rule FROM rule_exclusions r WHERE r.participant_id = p.id ORDER BY r.rank LIMIT 1), CASE WHEN p.excluded THEN 'manual' END)";

/// Rows handed on together: what one CSV write holds.
const PAGE: usize = 500;
/// Pages read ahead of the sink.
const PAGES_AHEAD: usize = 4;

/// The rows of one export as they are read, a page at a time.
pub struct Rows<T> {
    pages: tokio::sync::mpsc::Receiver<StoreResult<Vec<T>>>,
    reader: Option<tokio::task::JoinHandle<()>>,
}

impl<T> Rows<T> {
    /// The next page; `None` once every row was handed on. A reader that stopped without
    /// saying why (a panic) is an error, not the end of the table.
    pub async fn next_page(&mut self) -> StoreResult<Option<Vec<T>>> {
        if let Some(page) = self.pages.recv().await {
            return page.map(Some);
        }
        if let Some(reader) = self.reader.take() {
            reader.await.map_err(|e| StoreError::Other(super::Failure::new(None, format!("the export's reader stopped: {e}"))))?;
        }
        Ok(None)
    }
}

/// Who a row of a per-participant file is about: the same six columns lead every file.
#[derive(Debug, Clone, FromRow)]
pub struct Who {
    pub code: String,
    pub condition: String,
    pub excluded: bool,
    pub simulated: bool,
    pub study_version: Option<String>,
    pub phase: Phase,
}

/// `SELECT` the participant columns and `columns`, `FROM` and joins `from` (where `p` is
/// the participant), kept by `people`: the caller adds the page's key condition.
fn select(columns: &str, from: &str, people: &Selection) -> QueryBuilder<Sqlite> {
    let mut q = QueryBuilder::new(format!("SELECT {WHO}, {columns} FROM {from} WHERE "));
    push_kept(&mut q, people);
    q
}

/// The condition that keeps `people`'s participants (`p`), as `Selection::keeps` says it:
/// the version (a participant of no recorded version is in every version), the phase (bots
/// are in the simulated phase, which the live and pilot selections keep when the simulated
/// filter includes them) and the kind.
fn push_kept(q: &mut QueryBuilder<Sqlite>, people: &Selection) {
    q.push(match people.simulated {
        SimulatedFilter::Exclude => "p.simulated = 0",
        SimulatedFilter::Include => "1",
        SimulatedFilter::Only => "p.simulated = 1",
    });
    let version = people.version.clone();
    q.push(" AND (").push_bind(version.clone());
    q.push(" IS NULL OR p.study_version IS NULL OR substr(p.study_version, 1, length(").push_bind(version.clone());
    q.push(")) = ").push_bind(version).push(")");
    let bots = if people.simulated == SimulatedFilter::Exclude { "" } else { " OR p.phase = 'simulated'" };
    match people.phase {
        PhaseChoice::All => {}
        PhaseChoice::Live => {
            q.push(format!(" AND (p.phase = 'live'{bots})"));
        }
        PhaseChoice::Pilot => {
            q.push(format!(" AND (p.phase = 'pilot'{bots})"));
        }
    }
}

#[derive(Debug, Clone, FromRow)]
pub struct ParticipantExport {
    #[sqlx(flatten)]
    pub who: Who,
    pub id: i64,
    pub latin_row: i64,
    #[sqlx(json)]
    pub round_order: Vec<String>,
    pub stage: Stage,
    pub round: i64,
    pub demographics: String,
    pub exclusion_reason: Option<String>,
    pub excluded_by: Option<String>,
    /// Every declared rule broken, in the study file's order, `|`-separated.
    pub rules_broken: Option<String>,
    pub completion_code: Option<String>,
    pub created_at: String,
    pub last_seen_at: String,
    pub completed_at: Option<String>,
    pub rounds_finished: i64,
    pub mean_ratio: Option<f64>,
    pub strategy_accuracy: Option<f64>,
    /// A simulated participant's own parameters (`bot_parameters`); NULL for people.
    pub bot_rationality: Option<f64>,
    pub bot_complexity_noise: Option<f64>,
    pub bot_memory: Option<i64>,
    pub bot_plan_depth: Option<i64>,
    pub bot_sheet_errors: Option<f64>,
    pub bot_decision_ms: Option<f64>,
    pub bot_careless: Option<f64>,
}

/// A game, with its turns counted and the round's strategy answer.
#[derive(Debug, Clone, FromRow)]
pub struct RoundExport {
    #[sqlx(flatten)]
    pub who: Who,
    pub id: i64,
    pub round: i64,
    pub configuration: String,
    pub score: f64,
    pub optimal_score: f64,
    pub performance_ratio: Option<f64>,
    pub human_idle_share: Option<f64>,
    pub robot_idle_share: Option<f64>,
    pub concurrent_share: Option<f64>,
    pub collisions: Option<i64>,
    pub mean_decision_ms: Option<f64>,
    pub started_at: String,
    pub finished_at: Option<String>,
    pub turns: i64,
    pub strategy_choice: Option<String>,
    pub strategy_correct: Option<bool>,
    #[sqlx(json(nullable))]
    pub strategy_option_order: Option<Vec<String>>,
    pub strategy_answered_at: Option<String>,
    /// The random control's draw for the round: its seed and the drawn contexts' counts.
    pub draw_seed: Option<i64>,
    #[sqlx(json(nullable))]
    pub drawn_contexts: Option<Vec<Vec<u8>>>,
}

#[derive(Debug, Clone, FromRow)]
pub struct TurnExport {
    #[sqlx(flatten)]
    pub who: Who,
    pub game_id: i64,
    pub turn: i64,
    #[sqlx(json)]
    pub counts_before: Vec<u8>,
    pub steps_left_before: i64,
    pub human: String,
    pub robot: String,
    pub collision: bool,
    pub reward: f64,
    pub score: f64,
    pub shown_at: String,
    pub received_at: String,
    pub decision_ms: Option<f64>,
    pub round: i64,
    pub configuration: String,
}

#[derive(Debug, Clone, FromRow)]
pub struct SurveyExport {
    #[sqlx(flatten)]
    pub who: Who,
    pub participant_id: i64,
    pub item_id: String,
    pub value: i64,
    pub answered_at: String,
    pub shown_position: Option<i64>,
}

/// An answer to the comprehension check, by attempt.
#[derive(Debug, Clone, FromRow)]
pub struct ComprehensionExport {
    #[sqlx(flatten)]
    pub who: Who,
    pub participant_id: i64,
    pub attempt: i64,
    pub item_id: String,
    pub answer: i64,
    pub correct: bool,
    pub answered_at: String,
    pub ms: Option<i64>,
}

/// A demonstration served (or the score sheet shown) in a round, with its plays.
#[derive(Debug, Clone, FromRow)]
pub struct ViewExport {
    #[sqlx(flatten)]
    pub who: Who,
    pub participant_id: i64,
    pub round: i64,
    pub demonstration: i64,
    pub steps: Option<i64>,
    pub served_at: Option<String>,
    pub viewed_at: Option<String>,
    pub plays: i64,
    pub complete_plays: i64,
    pub watched_ms: Option<i64>,
    #[sqlx(json)]
    pub round_order: Vec<String>,
}

/// One play of a demonstration; `ended_at` is `None` while no end event arrived.
#[derive(Debug, Clone, FromRow)]
pub struct PlayExport {
    #[sqlx(flatten)]
    pub who: Who,
    pub id: i64,
    pub participant_id: i64,
    pub round: i64,
    pub demonstration: i64,
    pub started_at: String,
    pub ended_at: Option<String>,
    pub reached_end: Option<bool>,
    pub watched_ms: Option<i64>,
    pub speed: Option<f64>,
    pub replaced_at: Option<String>,
    pub complete: bool,
    pub steps: Option<i64>,
    #[sqlx(json)]
    pub round_order: Vec<String>,
}

/// A stage entered (round 0 outside the rounds' stages): when the participant reached it
/// and when its page was first shown, and the same of the participant's next stage.
#[derive(Debug, Clone, FromRow)]
pub struct StageExport {
    #[sqlx(flatten)]
    pub who: Who,
    pub id: i64,
    pub stage: String,
    pub round: i64,
    pub reached_at: String,
    pub shown_at: Option<String>,
    pub next_reached_at: Option<String>,
    pub next_shown_at: Option<String>,
}

/// A participant who finished or was screened out, as the platform must hear of them to pay.
#[derive(Debug, Clone, FromRow)]
pub struct FinishedExport {
    pub id: i64,
    pub prolific_pid: String,
    pub stage: Stage,
    /// By the experimenter.
    pub excluded: bool,
    pub exclusion_reason: Option<String>,
    /// The first declared rule broken, with what was measured and the bound.
    pub rule: Option<String>,
    pub rule_value: Option<f64>,
    pub rule_bound: Option<String>,
    pub completion_code: Option<String>,
    pub mean_ratio: Option<f64>,
}

#[derive(Debug, Clone, FromRow)]
pub struct PlatformExport {
    pub id: i64,
    pub code: String,
    pub prolific_pid: Option<String>,
    pub study_id: Option<String>,
    pub session_id: Option<String>,
}

/// One line of the audit log.
#[derive(Debug, Clone, FromRow)]
pub struct AuditRow {
    pub id: i64,
    pub at: String,
    pub action: String,
    pub participant: Option<String>,
    pub phase: Option<Phase>,
    pub reason: Option<String>,
}

/// A participant's mean performance ratio over their finished rounds (not the practice).
const MEAN_RATIO: &str = "(SELECT AVG(g.performance_ratio) FROM games g WHERE g.participant_id = p.id AND g.round >= 0 AND g.done = 1)";

/// What paying a participant on the platform needs, of `p` (participants), `x` (platform_ids)
/// and `r` (their first rule broken), in the columns of `FinishedExport` and of
/// `withdrawn_payments`: the payment export and the deletion of a finisher read the same.
pub(super) fn payment_columns() -> String {
    format!("x.prolific_pid, p.stage, p.excluded, p.exclusion_reason, r.rule, r.value AS rule_value, r.bound AS rule_bound, p.completion_code, {MEAN_RATIO} AS mean_ratio")
}

/// The participants the platform must hear of to pay them: finished or screened out, with a
/// platform id.
pub(super) const PAYMENT_FROM: &str = "FROM platform_ids x JOIN participants p ON p.id = x.participant_id
     LEFT JOIN rule_exclusions r ON r.participant_id = p.id AND r.rank = (SELECT MIN(rank) FROM rule_exclusions m WHERE m.participant_id = p.id)
     WHERE (p.completed_at IS NOT NULL OR p.stage = 'screened_out') AND x.prolific_pid IS NOT NULL";

impl Store {
    /// The rows of `q` in `order`, read by one statement on a task of its own and handed on a
    /// page at a time; at most `PAGES_AHEAD` pages wait for the reader, so a slow sink (a
    /// client downloading) holds the read back rather than memory filling up. The statement
    /// holds one read transaction throughout: WAL keeps the writer going beside it.
    fn rows<T>(&self, mut q: QueryBuilder<Sqlite>, order: &str) -> Rows<T>
    where
        T: for<'r> FromRow<'r, SqliteRow> + Send + Unpin + 'static,
    {
        use futures::StreamExt;
        q.push(" ORDER BY ").push(order);
        let pool = self.long.clone();
        let (tx, rx) = tokio::sync::mpsc::channel(PAGES_AHEAD);
        let reader = tokio::spawn(async move {
            let mut read = q.build_query_as::<T>().fetch(&pool);
            let mut page = Vec::with_capacity(PAGE);
            while let Some(row) = read.next().await {
                match row {
                    Ok(r) => page.push(r),
                    Err(e) => {
                        let _ = tx.send(Err(StoreError::from(e))).await;
                        return;
                    }
                }
                // A reader gone (the client went away) ends the read.
                if page.len() == PAGE && tx.send(Ok(std::mem::replace(&mut page, Vec::with_capacity(PAGE)))).await.is_err() {
                    return;
                }
            }
            if !page.is_empty() {
                let _ = tx.send(Ok(page)).await;
            }
        });
        Rows { pages: rx, reader: Some(reader) }
    }

    /// How many participants `people` keeps: the export's participants.csv has this many rows.
    pub async fn count_selected(&self, people: &Selection) -> StoreResult<i64> {
        let mut q = QueryBuilder::new("SELECT COUNT(*) FROM participants p WHERE ");
        push_kept(&mut q, people);
        q.build_query_scalar::<i64>().fetch_one(&self.long).await.map_err(StoreError::from)
    }

    /// Participants, in the order they enrolled.
    pub fn export_participants(&self, people: &Selection) -> Rows<ParticipantExport> {
        let q = select(
            &format!(
                "p.id, p.latin_row, p.round_order, p.stage, p.round, p.demographics, p.exclusion_reason, {EXCLUDED_BY} AS excluded_by,
                 (SELECT group_concat(rule, '|') FROM (SELECT r.rule FROM rule_exclusions r WHERE r.participant_id = p.id ORDER BY r.rank)) AS rules_broken,
                 p.completion_code, p.created_at, p.last_seen_at, p.completed_at,
                 (SELECT COUNT(*) FROM games g WHERE g.participant_id = p.id AND g.round >= 0 AND g.done = 1) AS rounds_finished,
                 {MEAN_RATIO} AS mean_ratio,
                 (SELECT AVG(s.correct) FROM strategy_answers s WHERE s.participant_id = p.id) AS strategy_accuracy,
                 b.rationality AS bot_rationality, b.complexity_noise AS bot_complexity_noise, b.memory AS bot_memory, b.plan_depth AS bot_plan_depth,
                 b.sheet_errors AS bot_sheet_errors, b.decision_ms AS bot_decision_ms, b.careless AS bot_careless"
            ),
            "participants p LEFT JOIN bot_parameters b ON b.participant_id = p.id",
            people,
        );
        self.rows(q, "p.id")
    }

    /// Games, in the order they started.
    pub fn export_rounds(&self, people: &Selection) -> Rows<RoundExport> {
        let q = select(
            "g.id, g.round, g.configuration, g.score, g.optimal_score, g.performance_ratio, g.human_idle_share, g.robot_idle_share, g.concurrent_share,
             g.collisions, g.mean_decision_ms, g.started_at, g.finished_at,
             (SELECT COUNT(*) FROM turns t WHERE t.game_id = g.id) AS turns,
             s.choice AS strategy_choice, s.correct AS strategy_correct, s.option_order AS strategy_option_order, s.answered_at AS strategy_answered_at,
             d.seed AS draw_seed, d.contexts AS drawn_contexts",
            "games g JOIN participants p ON p.id = g.participant_id LEFT JOIN strategy_answers s ON s.participant_id = g.participant_id AND s.round = g.round
             LEFT JOIN random_draws d ON d.participant_id = g.participant_id AND d.round = g.round",
            people,
        );
        self.rows(q, "g.id")
    }

    /// Turns in (game, turn) order.
    pub fn export_turns(&self, people: &Selection) -> Rows<TurnExport> {
        let q = select(
            "t.game_id, t.turn, t.counts_before, t.steps_left_before, t.human, t.robot, t.collision, t.reward, t.score, t.shown_at, t.received_at, t.decision_ms,
             g.round, g.configuration",
            "turns t JOIN games g ON g.id = t.game_id JOIN participants p ON p.id = g.participant_id",
            people,
        );
        self.rows(q, "t.game_id, t.turn")
    }

    /// Survey answers by participant and item.
    pub fn export_survey(&self, people: &Selection) -> Rows<SurveyExport> {
        let q = select(
            "a.participant_id, a.item_id, a.value, a.answered_at, o.position AS shown_position",
            "survey_answers a JOIN participants p ON p.id = a.participant_id LEFT JOIN survey_item_orders o ON o.participant_id = a.participant_id AND o.item_id = a.item_id",
            people,
        );
        self.rows(q, "a.participant_id, a.item_id")
    }

    /// Comprehension answers by participant, attempt and item.
    pub fn export_comprehension(&self, people: &Selection) -> Rows<ComprehensionExport> {
        let q = select(
            "a.participant_id, a.attempt, a.item_id, a.answer, a.correct, a.answered_at, a.ms",
            "comprehension_answers a JOIN participants p ON p.id = a.participant_id",
            people,
        );
        self.rows(q, "a.participant_id, a.attempt, a.item_id")
    }

    /// Teaching views by participant, round and demonstration.
    pub fn export_views(&self, people: &Selection) -> Rows<ViewExport> {
        let q = select(
            "v.participant_id, v.round, v.demonstration, v.steps, v.served_at, v.viewed_at, p.round_order,
             (SELECT COUNT(*) FROM demonstration_plays pl WHERE (pl.participant_id, pl.round, pl.demonstration) = (v.participant_id, v.round, v.demonstration)) AS plays,
             (SELECT COUNT(*) FROM demonstration_plays pl WHERE (pl.participant_id, pl.round, pl.demonstration) = (v.participant_id, v.round, v.demonstration) AND pl.complete = 1) AS complete_plays,
             (SELECT SUM(pl.watched_ms) FROM demonstration_plays pl WHERE (pl.participant_id, pl.round, pl.demonstration) = (v.participant_id, v.round, v.demonstration)) AS watched_ms",
            "(
                 SELECT s.participant_id, s.round, s.demonstration, s.steps, s.served_at, w.viewed_at
                 FROM demonstration_serves s LEFT JOIN demonstration_views w USING (participant_id, round, demonstration)
                 UNION ALL
                 SELECT w.participant_id, w.round, w.demonstration, NULL, NULL, w.viewed_at
                 FROM demonstration_views w
                 WHERE NOT EXISTS (SELECT 1 FROM demonstration_serves s WHERE (s.participant_id, s.round, s.demonstration) = (w.participant_id, w.round, w.demonstration))
             ) v JOIN participants p ON p.id = v.participant_id",
            people,
        );
        self.rows(q, "v.participant_id, v.round, v.demonstration")
    }

    /// Plays of demonstrations, in the order they started.
    pub fn export_plays(&self, people: &Selection) -> Rows<PlayExport> {
        let q = select(
            "pl.id, pl.participant_id, pl.round, pl.demonstration, pl.started_at, pl.ended_at, pl.reached_end, pl.watched_ms, pl.speed, pl.replaced_at, pl.complete, s.steps, p.round_order",
            "demonstration_plays pl JOIN participants p ON p.id = pl.participant_id
             LEFT JOIN demonstration_serves s ON (s.participant_id, s.round, s.demonstration) = (pl.participant_id, pl.round, pl.demonstration)",
            people,
        );
        self.rows(q, "pl.id")
    }

    /// Stage events, each with the time of the participant's next.
    pub fn export_stage_events(&self, people: &Selection) -> Rows<StageExport> {
        let q = select(
            "e.id, e.stage, e.round, e.entered_at AS reached_at, COALESCE(sp.painted_at, sp.shown_at) AS shown_at,
             n.entered_at AS next_reached_at,
             (SELECT COALESCE(np.painted_at, np.shown_at) FROM stage_pages np WHERE (np.participant_id, np.stage, np.round) = (n.participant_id, n.stage, n.round)) AS next_shown_at",
            "stage_events e JOIN participants p ON p.id = e.participant_id
             LEFT JOIN stage_pages sp ON (sp.participant_id, sp.stage, sp.round) = (e.participant_id, e.stage, e.round)
             LEFT JOIN stage_events n ON n.id = (SELECT m.id FROM stage_events m WHERE m.participant_id = e.participant_id AND m.id > e.id ORDER BY m.id LIMIT 1)",
            people,
        );
        self.rows(q, "e.id")
    }

    /// Finished participants who came with a platform id.
    pub fn export_finished_on_platform(&self) -> Rows<FinishedExport> {
        self.rows(QueryBuilder::new(format!("SELECT p.id, {} {}", payment_columns(), PAYMENT_FROM)), "p.id")
    }

    /// The payment lines of finished participants deleted on their request and not yet paid,
    /// what `export_finished_on_platform` gave of them before they went.
    pub fn export_withdrawn_payments(&self) -> Rows<FinishedExport> {
        self.rows(
            QueryBuilder::new("SELECT id, prolific_pid, stage, excluded, exclusion_reason, rule, rule_value, rule_bound, completion_code, mean_ratio FROM withdrawn_payments"),
            "id",
        )
    }

    /// The audit log, line by line.
    pub fn export_audit(&self) -> Rows<AuditRow> {
        self.rows(QueryBuilder::new("SELECT id, at, action, participant, phase, reason FROM audit_log"), "id")
    }

    /// The platform ids, by participant.
    pub fn export_platform_ids(&self) -> Rows<PlatformExport> {
        self.rows(QueryBuilder::new("SELECT p.id, p.code, x.prolific_pid, x.study_id, x.session_id FROM platform_ids x JOIN participants p ON p.id = x.participant_id"), "p.id")
    }
}
