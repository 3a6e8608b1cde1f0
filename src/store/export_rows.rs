//! Rows of the CSV exports, read a page at a time (keyset pagination) so that a large
//! study never sits in memory. `simulated` is "exclude", "include" or "only".

use super::*;

/// Who a row of a per-participant file is about: the same six columns lead every file.
#[derive(Debug, Clone, FromRow)]
pub struct Who {
    pub code: String,
    pub condition: String,
    pub excluded: bool,
    pub simulated: bool,
    pub study_version: Option<String>,
    pub phase: String,
}

/// Which participants an export keeps: `?2` is the simulated filter (`include`, `exclude`,
/// `only`), `?N` the study-version prefix (`NULL`: every version), written once for every
/// export query; `version_param` is the version's parameter number in that query.
fn people(version_param: u8) -> String {
    format!(
        "(?2 = 'include' OR (?2 = 'exclude' AND p.simulated = 0) OR (?2 = 'only' AND p.simulated = 1)) \
         AND (?{v} IS NULL OR p.study_version IS NULL OR substr(p.study_version, 1, length(?{v})) = ?{v})",
        v = version_param
    )
}

#[derive(Debug, Clone, FromRow)]
pub struct ParticipantExport {
    #[sqlx(flatten)]
    pub p: ParticipantRow,
    pub rounds_finished: i64,
    pub mean_ratio: Option<f64>,
    pub strategy_accuracy: Option<f64>,
}

#[derive(Debug, Clone, FromRow)]
pub struct RoundExport {
    #[sqlx(flatten)]
    pub who: Who,
    #[sqlx(flatten)]
    pub g: GameRow,
    pub turns: i64,
    pub strategy_choice: Option<String>,
    pub strategy_correct: Option<bool>,
    pub strategy_option_order: Option<Json<Vec<String>>>,
    pub strategy_answered_at: Option<String>,
}

#[derive(Debug, Clone, FromRow)]
pub struct TurnExport {
    #[sqlx(flatten)]
    pub who: Who,
    #[sqlx(flatten)]
    pub t: TurnRow,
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
    pub round_order: Json<Vec<String>>,
}

/// One play of a demonstration.
#[derive(Debug, Clone, FromRow)]
pub struct PlayExport {
    #[sqlx(flatten)]
    pub who: Who,
    #[sqlx(flatten)]
    pub play: super::PlayRow,
    pub steps: Option<i64>,
    pub round_order: Json<Vec<String>>,
}

/// A stage entered, and when the participant entered the next one.
#[derive(Debug, Clone, FromRow)]
pub struct StageExport {
    #[sqlx(flatten)]
    pub who: Who,
    #[sqlx(flatten)]
    pub event: super::StageEventRow,
    pub left_at: Option<String>,
}

/// A participant who finished, as the platform must hear of them to pay.
#[derive(Debug, Clone, FromRow)]
pub struct FinishedExport {
    pub id: i64,
    pub prolific_pid: String,
    pub excluded: bool,
    pub exclusion_reason: Option<String>,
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

impl Store {
    pub async fn export_participants(&self, after: i64, simulated: &str, version: Option<&str>, limit: i64) -> StoreResult<Vec<ParticipantExport>> {
        sqlx::query_as::<_, ParticipantExport>(sqlx::AssertSqlSafe(format!(
            "SELECT p.*,
                    (SELECT COUNT(*) FROM games g WHERE g.participant_id = p.id AND g.round >= 0 AND g.done = 1) AS rounds_finished,
                    (SELECT AVG(g.performance_ratio) FROM games g WHERE g.participant_id = p.id AND g.round >= 0 AND g.done = 1) AS mean_ratio,
                    (SELECT AVG(s.correct) FROM strategy_answers s WHERE s.participant_id = p.id) AS strategy_accuracy
                 FROM participants p
                 WHERE p.id > ?1 AND {people4}
                 ORDER BY p.id LIMIT ?3",
            people4 = people(4)
        )))
        .bind(after)
        .bind(simulated)
        .bind(limit)
        .bind(version)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    pub async fn export_rounds(&self, after: i64, simulated: &str, version: Option<&str>, limit: i64) -> StoreResult<Vec<RoundExport>> {
        sqlx::query_as::<_, RoundExport>(sqlx::AssertSqlSafe(format!(
            "SELECT g.*, p.code, p.condition, p.excluded, p.simulated, p.study_version, p.phase,
                    (SELECT COUNT(*) FROM turns t WHERE t.game_id = g.id) AS turns,
                    s.choice AS strategy_choice, s.correct AS strategy_correct,
                    s.option_order AS strategy_option_order, s.answered_at AS strategy_answered_at
                 FROM games g JOIN participants p ON p.id = g.participant_id
                 LEFT JOIN strategy_answers s ON s.participant_id = g.participant_id AND s.round = g.round
                 WHERE g.id > ?1 AND {people4}
                 ORDER BY g.id LIMIT ?3",
            people4 = people(4)
        )))
        .bind(after)
        .bind(simulated)
        .bind(limit)
        .bind(version)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    /// Turns after `(game, turn)` in (game, turn) order.
    pub async fn export_turns(&self, after: (i64, i64), simulated: &str, version: Option<&str>, limit: i64) -> StoreResult<Vec<TurnExport>> {
        sqlx::query_as::<_, TurnExport>(sqlx::AssertSqlSafe(format!(
            "SELECT t.*, g.round, g.configuration, p.code, p.condition, p.excluded, p.simulated, p.study_version, p.phase
                 FROM turns t JOIN games g ON g.id = t.game_id JOIN participants p ON p.id = g.participant_id
                 WHERE (t.game_id > ?1 OR (t.game_id = ?4 AND t.turn > ?5))
                   AND {people6}
                 ORDER BY t.game_id, t.turn LIMIT ?3",
            people6 = people(6)
        )))
        .bind(after.0)
        .bind(simulated)
        .bind(limit)
        .bind(after.0)
        .bind(after.1)
        .bind(version)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    /// Survey answers after `(participant, item)`.
    pub async fn export_survey(&self, after: (i64, &str), simulated: &str, version: Option<&str>, limit: i64) -> StoreResult<Vec<SurveyExport>> {
        sqlx::query_as::<_, SurveyExport>(sqlx::AssertSqlSafe(format!(
            "SELECT a.participant_id, a.item_id, a.value, a.answered_at, o.position AS shown_position, p.code, p.condition, p.excluded, p.simulated, p.study_version, p.phase
                 FROM survey_answers a JOIN participants p ON p.id = a.participant_id
                 LEFT JOIN survey_item_orders o ON o.participant_id = a.participant_id AND o.item_id = a.item_id
                 WHERE (a.participant_id > ?1 OR (a.participant_id = ?4 AND a.item_id > ?5))
                   AND {people6}
                 ORDER BY a.participant_id, a.item_id LIMIT ?3",
            people6 = people(6)
        )))
        .bind(after.0)
        .bind(simulated)
        .bind(limit)
        .bind(after.0)
        .bind(after.1)
        .bind(version)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    /// Teaching views after `(participant, round, demonstration)`.
    pub async fn export_views(&self, after: (i64, i64, i64), simulated: &str, version: Option<&str>, limit: i64) -> StoreResult<Vec<ViewExport>> {
        sqlx::query_as::<_, ViewExport>(
            sqlx::AssertSqlSafe(format!(
                "SELECT v.*, p.code, p.condition, p.excluded, p.simulated, p.study_version, p.phase, p.round_order,
                    (SELECT COUNT(*) FROM demonstration_plays pl WHERE (pl.participant_id, pl.round, pl.demonstration) = (v.participant_id, v.round, v.demonstration)) AS plays,
                    (SELECT COUNT(*) FROM demonstration_plays pl WHERE (pl.participant_id, pl.round, pl.demonstration) = (v.participant_id, v.round, v.demonstration) AND pl.complete = 1) AS complete_plays,
                    (SELECT SUM(pl.watched_ms) FROM demonstration_plays pl WHERE (pl.participant_id, pl.round, pl.demonstration) = (v.participant_id, v.round, v.demonstration)) AS watched_ms
                 FROM (
                     SELECT s.participant_id, s.round, s.demonstration, s.steps, s.served_at, w.viewed_at
                     FROM demonstration_serves s LEFT JOIN demonstration_views w USING (participant_id, round, demonstration)
                     UNION ALL
                     SELECT w.participant_id, w.round, w.demonstration, NULL, NULL, w.viewed_at
                     FROM demonstration_views w
                     WHERE NOT EXISTS (SELECT 1 FROM demonstration_serves s WHERE (s.participant_id, s.round, s.demonstration) = (w.participant_id, w.round, w.demonstration))
                 ) v JOIN participants p ON p.id = v.participant_id
                 WHERE (v.participant_id, v.round, v.demonstration) > (?1, ?4, ?5)
                   AND {people6}
                 ORDER BY v.participant_id, v.round, v.demonstration LIMIT ?3",
                people6 = people(6)
            )),
        )
        .bind(after.0)
        .bind(simulated)
        .bind(limit)
        .bind(after.1)
        .bind(after.2)
        .bind(version)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    /// Finished participants who came with a platform id, after participant `after`.
    pub async fn export_finished_on_platform(&self, after: i64, limit: i64) -> StoreResult<Vec<FinishedExport>> {
        sqlx::query_as::<_, FinishedExport>(
            "SELECT p.id, x.prolific_pid, p.excluded, p.exclusion_reason, p.completion_code,
                (SELECT AVG(g.performance_ratio) FROM games g WHERE g.participant_id = p.id AND g.round >= 0 AND g.done = 1) AS mean_ratio
             FROM platform_ids x JOIN participants p ON p.id = x.participant_id
             WHERE p.id > ? AND p.completed_at IS NOT NULL AND x.prolific_pid IS NOT NULL
             ORDER BY p.id LIMIT ?",
        )
        .bind(after)
        .bind(limit)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    /// Plays of demonstrations after play `after`.
    pub async fn export_plays(&self, after: i64, simulated: &str, version: Option<&str>, limit: i64) -> StoreResult<Vec<PlayExport>> {
        sqlx::query_as::<_, PlayExport>(sqlx::AssertSqlSafe(format!(
            "SELECT pl.*, s.steps, p.code, p.condition, p.excluded, p.simulated, p.round_order, p.study_version, p.phase
                 FROM demonstration_plays pl JOIN participants p ON p.id = pl.participant_id
                 LEFT JOIN demonstration_serves s ON (s.participant_id, s.round, s.demonstration) = (pl.participant_id, pl.round, pl.demonstration)
                 WHERE pl.id > ?1 AND {people4}
                 ORDER BY pl.id LIMIT ?3",
            people4 = people(4)
        )))
        .bind(after)
        .bind(simulated)
        .bind(limit)
        .bind(version)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    /// Stage events after event `after`, each with the time of the participant's next.
    pub async fn export_stage_events(&self, after: i64, simulated: &str, version: Option<&str>, limit: i64) -> StoreResult<Vec<StageExport>> {
        sqlx::query_as::<_, StageExport>(sqlx::AssertSqlSafe(format!(
            "SELECT e.*, (SELECT n.entered_at FROM stage_events n WHERE n.participant_id = e.participant_id AND n.id > e.id ORDER BY n.id LIMIT 1) AS left_at,
                    p.code, p.condition, p.excluded, p.simulated, p.study_version, p.phase
                 FROM stage_events e JOIN participants p ON p.id = e.participant_id
                 WHERE e.id > ?1 AND {people4}
                 ORDER BY e.id LIMIT ?3",
            people4 = people(4)
        )))
        .bind(after)
        .bind(simulated)
        .bind(limit)
        .bind(version)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    /// The audit log after line `after`.
    pub async fn export_audit(&self, after: i64, limit: i64) -> StoreResult<Vec<AuditRow>> {
        sqlx::query_as::<_, AuditRow>("SELECT id, at, action, participant, phase, reason FROM audit_log WHERE id > ? ORDER BY id LIMIT ?")
            .bind(after)
            .bind(limit)
            .fetch_all(&self.read)
            .await
            .map_err(StoreError::from)
    }

    pub async fn export_platform_ids(&self, after: i64, limit: i64) -> StoreResult<Vec<PlatformExport>> {
        sqlx::query_as::<_, PlatformExport>(
            "SELECT p.id, p.code, x.prolific_pid, x.study_id, x.session_id
             FROM platform_ids x JOIN participants p ON p.id = x.participant_id
             WHERE p.id > ? ORDER BY p.id LIMIT ?",
        )
        .bind(after)
        .bind(limit)
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }
}
