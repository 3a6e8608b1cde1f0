//! `bot_parameters`: each simulated participant's own parameters, as `coteach simulate`
//! drew them, stored beside the data they produced.

use super::{Store, StoreResult};

/// One bot's parameters, by the participant's code.
#[derive(Debug, Clone, PartialEq)]
pub struct BotParameterRow {
    pub code: String,
    pub rationality: f64,
    pub complexity_noise: f64,
    pub memory: Option<i64>,
    pub plan_depth: Option<i64>,
    pub sheet_errors: f64,
    pub decision_ms: f64,
    pub careless: f64,
}

/// A bot's row replaces any earlier one; a code of a participant who is not simulated
/// stores nothing.
const SET_SQL: &str = "INSERT OR REPLACE INTO bot_parameters (participant_id, rationality, complexity_noise, memory, plan_depth, sheet_errors, decision_ms, careless)
     SELECT id, ?2, ?3, ?4, ?5, ?6, ?7, ?8 FROM participants WHERE code = ?1 AND simulated = 1";

impl Store {
    /// Stores the parameters of simulated participants, in one transaction; how many rows
    /// were stored.
    pub async fn set_bot_parameters(&self, rows: &[BotParameterRow]) -> StoreResult<usize> {
        let tx = self.begin().await?;
        let mut stored = 0;
        for r in rows {
            stored += tx.conn().prepare_cached(SET_SQL)?.execute(rusqlite::params![
                r.code,
                r.rationality,
                r.complexity_noise,
                r.memory,
                r.plan_depth,
                r.sheet_errors,
                r.decision_ms,
                r.careless
            ])?;
        }
        tx.commit().await?;
        Ok(stored)
    }
}
