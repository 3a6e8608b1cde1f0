//! What participants answered (tables `comprehension_answers`, `strategy_answers`,
//! `survey_answers`, `survey_item_orders`): the comprehension check after the practice, the
//! strategy question after each game, and the questionnaire with the item order each
//! participant saw.

use super::time::now;
use super::types::{json, to_json};
use super::{Store, StoreResult, WriteTx};
use rusqlite::Row;

#[derive(Debug, Clone)]
pub struct StrategyRow {
    pub participant_id: i64,
    pub round: i64,
    pub configuration: String,
    pub choice: String,
    pub correct: bool,
    /// The options' configurations in the order shown (participants see neutral ids).
    pub option_order: Vec<String>,
    pub answered_at: String,
}

impl StrategyRow {
    fn read(r: &Row) -> rusqlite::Result<StrategyRow> {
        Ok(StrategyRow {
            participant_id: r.get(0)?,
            round: r.get(1)?,
            configuration: r.get(2)?,
            choice: r.get(3)?,
            correct: r.get(4)?,
            option_order: json(r, 5)?,
            answered_at: r.get(6)?,
        })
    }
}

#[derive(Debug, Clone)]
pub struct SurveyRow {
    pub participant_id: i64,
    pub item_id: String,
    pub value: i64,
    pub answered_at: String,
}

impl SurveyRow {
    fn read(r: &Row) -> rusqlite::Result<SurveyRow> {
        Ok(SurveyRow { participant_id: r.get(0)?, item_id: r.get(1)?, value: r.get(2)?, answered_at: r.get(3)? })
    }
}

/// One answer to one item of the comprehension check, in one attempt.
#[derive(Debug, Clone, PartialEq)]
pub struct ComprehensionRow {
    pub participant_id: i64,
    /// 1 for the first attempt.
    pub attempt: i64,
    pub item_id: String,
    /// The index of the option chosen.
    pub answer: i64,
    pub correct: bool,
    pub answered_at: String,
    /// From the attempt's start (the check's first page, or the answer before) to the answer.
    pub ms: Option<i64>,
}

impl ComprehensionRow {
    fn read(r: &Row) -> rusqlite::Result<ComprehensionRow> {
        Ok(ComprehensionRow { participant_id: r.get(0)?, attempt: r.get(1)?, item_id: r.get(2)?, answer: r.get(3)?, correct: r.get(4)?, answered_at: r.get(5)?, ms: r.get(6)? })
    }
}

/// The columns of a comprehension answer, in the order `ComprehensionRow::read` takes them.
macro_rules! comprehension_columns {
    () => {
        "participant_id, attempt, item_id, answer, correct, answered_at, ms"
    };
}

const COMPREHENSION_SQL: &str = concat!("SELECT ", comprehension_columns!(), " FROM comprehension_answers ORDER BY participant_id, attempt, item_id");
const COMPREHENSION_OF_SQL: &str = concat!("SELECT ", comprehension_columns!(), " FROM comprehension_answers WHERE participant_id = ? ORDER BY attempt, item_id");
const INSERT_COMPREHENSION_SQL: &str = concat!("INSERT INTO comprehension_answers (", comprehension_columns!(), ") VALUES (?, ?, ?, ?, ?, ?, ?)");

fn comprehension_of(conn: &rusqlite::Connection, participant_id: i64) -> rusqlite::Result<Vec<ComprehensionRow>> {
    conn.prepare_cached(COMPREHENSION_OF_SQL)?.query_map([participant_id], ComprehensionRow::read)?.collect()
}

/// The columns of a strategy answer, in the order `StrategyRow::read` takes them.
macro_rules! strategy_columns {
    () => {
        "participant_id, round, configuration, choice, correct, option_order, answered_at"
    };
}

/// The columns of a questionnaire answer, in the order `SurveyRow::read` takes them.
macro_rules! survey_columns {
    () => {
        "participant_id, item_id, value, answered_at"
    };
}

const STRATEGY_SQL: &str = concat!("SELECT ", strategy_columns!(), " FROM strategy_answers ORDER BY participant_id, round");
const STRATEGY_OF_SQL: &str = concat!("SELECT ", strategy_columns!(), " FROM strategy_answers WHERE participant_id = ? ORDER BY round");
const INSERT_STRATEGY_SQL: &str = concat!("INSERT INTO strategy_answers (", strategy_columns!(), ") VALUES (?, ?, ?, ?, ?, ?, ?)");
const SURVEY_SQL: &str = concat!("SELECT ", survey_columns!(), " FROM survey_answers ORDER BY participant_id, item_id");
const SURVEY_OF_SQL: &str = concat!("SELECT ", survey_columns!(), " FROM survey_answers WHERE participant_id = ? ORDER BY item_id");
const INSERT_SURVEY_SQL: &str = concat!("INSERT INTO survey_answers (", survey_columns!(), ") VALUES (?, ?, ?, ?)");
const ITEM_ORDER_SQL: &str = "SELECT item_id FROM survey_item_orders WHERE participant_id = ? ORDER BY position";

fn item_order(conn: &rusqlite::Connection, participant_id: i64) -> rusqlite::Result<Vec<String>> {
    conn.prepare_cached(ITEM_ORDER_SQL)?.query_map([participant_id], |r| r.get(0))?.collect()
}

impl Store {
    pub async fn comprehension_answers(&self) -> StoreResult<Vec<ComprehensionRow>> {
        self.reads.experimenter(|c| c.prepare_cached(COMPREHENSION_SQL)?.query_map([], ComprehensionRow::read)?.collect()).await
    }

    /// One participant's answers to the comprehension check, by attempt.
    pub async fn comprehension_answers_of(&self, participant_id: i64) -> StoreResult<Vec<ComprehensionRow>> {
        self.reads.point("comprehension_answers_of", move |c| comprehension_of(c, participant_id)).await
    }

    pub async fn strategy_answers(&self) -> StoreResult<Vec<StrategyRow>> {
        self.reads.experimenter(|c| c.prepare_cached(STRATEGY_SQL)?.query_map([], StrategyRow::read)?.collect()).await
    }

    pub async fn strategy_answers_of(&self, participant_id: i64) -> StoreResult<Vec<StrategyRow>> {
        self.reads.experimenter(move |c| c.prepare_cached(STRATEGY_OF_SQL)?.query_map([participant_id], StrategyRow::read)?.collect()).await
    }

    pub async fn survey_answers(&self) -> StoreResult<Vec<SurveyRow>> {
        self.reads.experimenter(|c| c.prepare_cached(SURVEY_SQL)?.query_map([], SurveyRow::read)?.collect()).await
    }

    pub async fn survey_answers_of(&self, participant_id: i64) -> StoreResult<Vec<SurveyRow>> {
        self.reads.experimenter(move |c| c.prepare_cached(SURVEY_OF_SQL)?.query_map([participant_id], SurveyRow::read)?.collect()).await
    }

    /// The item ids in the order this participant was shown them; empty before the
    /// questionnaire was first served.
    pub async fn item_order(&self, participant_id: i64) -> StoreResult<Vec<String>> {
        self.reads.point("item_order", move |c| item_order(c, participant_id)).await
    }
}

impl WriteTx {
    /// The participant's answers to the comprehension check as the transaction sees them:
    /// of two attempts sent at once, the second sees the first's.
    pub async fn comprehension_answers_of(&mut self, participant_id: i64) -> StoreResult<Vec<ComprehensionRow>> {
        Ok(comprehension_of(self.conn(), participant_id)?)
    }

    pub async fn insert_comprehension(&mut self, rows: &[ComprehensionRow]) -> StoreResult<()> {
        let mut q = self.conn().prepare_cached(INSERT_COMPREHENSION_SQL)?;
        for r in rows {
            q.execute(rusqlite::params![r.participant_id, r.attempt, r.item_id, r.answer, r.correct, r.answered_at, r.ms])?;
        }
        Ok(())
    }

    pub async fn insert_strategy(&mut self, r: &StrategyRow) -> StoreResult<()> {
        self.conn().prepare_cached(INSERT_STRATEGY_SQL)?.execute(rusqlite::params![
            r.participant_id,
            r.round,
            r.configuration,
            r.choice,
            r.correct,
            to_json(&r.option_order),
            r.answered_at
        ])?;
        Ok(())
    }

    /// The questionnaire's answers.
    pub async fn insert_survey_answers(&mut self, participant_id: i64, answers: &std::collections::BTreeMap<String, i64>) -> StoreResult<()> {
        let at = now();
        let mut q = self.conn().prepare_cached(INSERT_SURVEY_SQL)?;
        for (item, value) in answers {
            q.execute((participant_id, item, value, &at))?;
        }
        Ok(())
    }

    /// Fixes a participant's item order the first time; later calls keep the stored one.
    /// Returns the order as stored.
    pub async fn fix_item_order(&mut self, participant_id: i64, order: &[String]) -> StoreResult<Vec<String>> {
        let stored = item_order(self.conn(), participant_id)?;
        if !stored.is_empty() {
            return Ok(stored);
        }
        let mut q = self.conn().prepare_cached("INSERT INTO survey_item_orders (participant_id, position, item_id) VALUES (?, ?, ?)")?;
        for (i, item) in order.iter().enumerate() {
            q.execute((participant_id, i as i64, item))?;
        }
        Ok(order.to_vec())
    }
}
