//! Exclusions by the study's declared rules (table `rule_exclusions`), and the facts about a
//! participant that the rules measure, read from the tables that hold them.

use super::meta::audit_participant;
use super::time::{millis_between, now};
use super::{Store, StoreResult, WriteTx};
use rusqlite::{Connection, OptionalExtension};

/// A participant excluded by a rule: what was measured and the bound.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleExclusionRow {
    pub participant_id: i64,
    pub rule: String,
    pub rank: i64,
    pub value: f64,
    pub bound: String,
    pub applied_at: String,
}

impl RuleExclusionRow {
    fn read(r: &rusqlite::Row) -> rusqlite::Result<RuleExclusionRow> {
        Ok(RuleExclusionRow { participant_id: r.get(0)?, rule: r.get(1)?, rank: r.get(2)?, value: r.get(3)?, bound: r.get(4)?, applied_at: r.get(5)? })
    }
}

/// What the rules look at, as the tables hold it (the study file says which items are
/// attention checks and which answers pass).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExclusionFacts {
    pub simulated: bool,
    pub created_at: String,
    /// (item, raw answer) of the questionnaire.
    pub survey: Vec<(String, i64)>,
    /// When the questionnaire was answered.
    pub survey_answered_at: Option<String>,
    /// The decision times the client reported for the round games' turns.
    pub decision_ms: Vec<f64>,
    /// Demonstrations served in the rounds with no complete play.
    pub unwatched_demonstrations: i64,
    /// From each strategy question's page (its stage entered) to its answer.
    pub strategy_ms: Vec<f64>,
}

macro_rules! rule_exclusion_columns {
    () => {
        "participant_id, rule, rank, value, bound, applied_at"
    };
}

const ALL_SQL: &str = concat!("SELECT ", rule_exclusion_columns!(), " FROM rule_exclusions ORDER BY participant_id, rank");
const INSERT_SQL: &str = concat!("INSERT INTO rule_exclusions (", rule_exclusion_columns!(), ") VALUES (?, ?, ?, ?, ?, ?)");
const OF_SQL: &str = concat!("SELECT ", rule_exclusion_columns!(), " FROM rule_exclusions WHERE participant_id = ? ORDER BY rank");
const CLEAR_SQL: &str = "DELETE FROM rule_exclusions WHERE participant_id = ?";
const PARTICIPANT_SQL: &str = "SELECT simulated, created_at FROM participants WHERE id = ?";
const SURVEY_SQL: &str = "SELECT item_id, value, answered_at FROM survey_answers WHERE participant_id = ? ORDER BY item_id";
const DECISIONS_SQL: &str =
    "SELECT t.decision_ms FROM turns t JOIN games g ON g.id = t.game_id WHERE g.participant_id = ? AND g.round >= 0 AND t.decision_ms IS NOT NULL ORDER BY g.round, t.turn";
const UNWATCHED_SQL: &str = "SELECT COUNT(*) FROM demonstration_serves s WHERE s.participant_id = ?1 AND s.demonstration >= 0
    AND NOT EXISTS (SELECT 1 FROM demonstration_plays p WHERE p.participant_id = ?1 AND p.round = s.round AND p.demonstration = s.demonstration AND p.complete = 1)";
const STRATEGY_SQL: &str = "SELECT a.answered_at,
        (SELECT e.entered_at FROM stage_events e WHERE e.participant_id = a.participant_id AND e.stage = 'strategy' AND e.round = a.round ORDER BY e.id DESC LIMIT 1)
    FROM strategy_answers a WHERE a.participant_id = ? ORDER BY a.round";

fn facts(c: &Connection, participant_id: i64) -> rusqlite::Result<Option<ExclusionFacts>> {
    let Some((simulated, created_at)) = c.prepare_cached(PARTICIPANT_SQL)?.query_row([participant_id], |r| Ok((r.get(0)?, r.get(1)?))).optional()? else {
        return Ok(None);
    };
    let survey_rows: Vec<(String, i64, String)> =
        c.prepare_cached(SURVEY_SQL)?.query_map([participant_id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?.collect::<Result<_, _>>()?;
    let survey_answered_at = survey_rows.iter().map(|r| r.2.clone()).max();
    let decision_ms = c.prepare_cached(DECISIONS_SQL)?.query_map([participant_id], |r| r.get(0))?.collect::<Result<_, _>>()?;
    let unwatched_demonstrations = c.prepare_cached(UNWATCHED_SQL)?.query_row([participant_id], |r| r.get(0))?;
    let strategy: Vec<(String, Option<String>)> = c.prepare_cached(STRATEGY_SQL)?.query_map([participant_id], |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<Result<_, _>>()?;
    let strategy_ms = strategy.iter().filter_map(|(answered, shown)| millis_between(shown.as_deref()?, answered)).collect();
    Ok(Some(ExclusionFacts {
        simulated,
        created_at,
        survey: survey_rows.into_iter().map(|(i, v, _)| (i, v)).collect(),
        survey_answered_at,
        decision_ms,
        unwatched_demonstrations,
        strategy_ms,
    }))
}

impl Store {
    /// Every exclusion by a rule, by participant and rule order.
    pub async fn rule_exclusions(&self) -> StoreResult<Vec<RuleExclusionRow>> {
        self.reads.experimenter(|c| c.prepare_cached(ALL_SQL)?.query_map([], RuleExclusionRow::read)?.collect()).await
    }

    /// The facts the rules measure, of one participant (`None`: no such participant).
    pub async fn exclusion_facts(&self, participant_id: i64) -> StoreResult<Option<ExclusionFacts>> {
        self.reads.experimenter(move |c| facts(c, participant_id)).await
    }
}

impl WriteTx {
    /// The facts the rules measure, as this transaction sees them.
    pub async fn exclusion_facts(&mut self, participant_id: i64) -> StoreResult<Option<ExclusionFacts>> {
        Ok(facts(self.conn(), participant_id)?)
    }

    /// Replaces a participant's exclusions by rule with `breaches` (rule, rank, value,
    /// bound), with an audit line for each rule newly broken (`exclude`) and each no longer
    /// broken (`include`). Returns whether anything changed.
    pub async fn set_rule_exclusions(&mut self, participant_id: i64, breaches: &[(String, i64, f64, String)]) -> StoreResult<bool> {
        let before: Vec<RuleExclusionRow> = self.conn().prepare_cached(OF_SQL)?.query_map([participant_id], RuleExclusionRow::read)?.collect::<Result<_, _>>()?;
        let same = before.len() == breaches.len() && before.iter().zip(breaches).all(|(b, n)| b.rule == n.0 && b.value == n.2 && b.bound == n.3);
        if same {
            return Ok(false);
        }
        self.conn().prepare_cached(CLEAR_SQL)?.execute([participant_id])?;
        let at = now();
        for (rule, rank, value, bound) in breaches {
            self.conn().prepare_cached(INSERT_SQL)?.execute(rusqlite::params![participant_id, rule, rank, value, bound, at])?;
            if !before.iter().any(|b| &b.rule == rule) {
                audit_participant(self.conn(), "exclude", participant_id, Some(&format!("rule {rule}: measured {value}, bound {bound}")))?;
            }
        }
        for b in before.iter().filter(|b| !breaches.iter().any(|n| n.0 == b.rule)) {
            audit_participant(self.conn(), "include", participant_id, Some(&format!("rule {} no longer broken", b.rule)))?;
        }
        Ok(true)
    }
}
