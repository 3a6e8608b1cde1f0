//! Games and their turns (tables `games`, `turns`). A turn is the hot path's write: queued
//! for the writer (`writer::Queued`) and stored with its game's move in the open batch.

use super::participants::{self, ParticipantRow, participant_columns};
use super::time::now;
use super::types::{json, to_json};
use super::writer::Queued;
use super::{Store, StoreError, StoreResult, WriteTx};
use crate::study::Position;
use rusqlite::{Connection, OptionalExtension, Row};

/// The columns of a game's row, in the order `GameRow::read_at` takes them.
macro_rules! game_columns {
    () => {
        "g.id, g.participant_id, g.round, g.configuration, g.counts, g.steps_left, g.turn, g.score, g.done, g.started_at, g.state_shown_at, \
         g.finished_at, g.optimal_score, g.performance_ratio, g.human_idle_share, g.robot_idle_share, g.concurrent_share, g.collisions, g.mean_decision_ms"
    };
}

/// The columns of a turn's row, in the order `TurnRow::read` takes them.
macro_rules! turn_columns {
    () => {
        "t.game_id, t.turn, t.counts_before, t.steps_left_before, t.human, t.robot, t.collision, t.reward, t.score, t.shown_at, t.received_at, \
         t.decision_ms, t.answer, t.counts_after, t.steps_left_after, t.done_after"
    };
}

#[derive(Debug, Clone)]
pub struct GameRow {
    pub id: i64,
    pub participant_id: i64,
    pub round: i64,
    pub configuration: String,
    /// Objects left per kind, in the study's kind order.
    pub counts: Vec<u8>,
    pub steps_left: i64,
    pub turn: i64,
    pub score: f64,
    pub done: bool,
    pub started_at: String,
    pub state_shown_at: String,
    pub finished_at: Option<String>,
    pub optimal_score: f64,
    pub performance_ratio: Option<f64>,
    pub human_idle_share: Option<f64>,
    pub robot_idle_share: Option<f64>,
    pub concurrent_share: Option<f64>,
    pub collisions: Option<i64>,
    pub mean_decision_ms: Option<f64>,
}

impl GameRow {
    /// A row as `game_columns!` selects it, from column `at` on.
    fn read_at(r: &Row, at: usize) -> rusqlite::Result<GameRow> {
        Ok(GameRow {
            id: r.get(at)?,
            participant_id: r.get(at + 1)?,
            round: r.get(at + 2)?,
            configuration: r.get(at + 3)?,
            counts: json(r, at + 4)?,
            steps_left: r.get(at + 5)?,
            turn: r.get(at + 6)?,
            score: r.get(at + 7)?,
            done: r.get(at + 8)?,
            started_at: r.get(at + 9)?,
            state_shown_at: r.get(at + 10)?,
            finished_at: r.get(at + 11)?,
            optimal_score: r.get(at + 12)?,
            performance_ratio: r.get(at + 13)?,
            human_idle_share: r.get(at + 14)?,
            robot_idle_share: r.get(at + 15)?,
            concurrent_share: r.get(at + 16)?,
            collisions: r.get(at + 17)?,
            mean_decision_ms: r.get(at + 18)?,
        })
    }

    fn read(r: &Row) -> rusqlite::Result<GameRow> {
        GameRow::read_at(r, 0)
    }

    /// The game after one of its turns (`TurnRow::game_move`), as the game in memory
    /// follows its committed turns.
    pub fn apply(&mut self, m: GameMove<'_>) {
        self.counts = m.counts.to_vec();
        self.steps_left = m.steps_left;
        self.turn = m.turn;
        self.score = m.score;
        self.done = m.done;
        self.state_shown_at = m.shown_at.to_string();
    }
}

#[derive(Debug, Clone)]
pub struct TurnRow {
    pub game_id: i64,
    pub turn: i64,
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
    pub answer: String,
    pub counts_after: Vec<u8>,
    pub steps_left_after: i64,
    pub done_after: bool,
}

impl TurnRow {
    /// A row as `turn_columns!` selects it.
    fn read(r: &Row) -> rusqlite::Result<TurnRow> {
        Ok(TurnRow {
            game_id: r.get(0)?,
            turn: r.get(1)?,
            counts_before: json(r, 2)?,
            steps_left_before: r.get(3)?,
            human: r.get(4)?,
            robot: r.get(5)?,
            collision: r.get(6)?,
            reward: r.get(7)?,
            score: r.get(8)?,
            shown_at: r.get(9)?,
            received_at: r.get(10)?,
            decision_ms: r.get(11)?,
            answer: r.get(12)?,
            counts_after: json(r, 13)?,
            steps_left_after: r.get(14)?,
            done_after: r.get(15)?,
        })
    }

    /// Where this turn moves its game: the one place the move is made. The database
    /// (`store_turn`) and the game kept in memory (`GameRow::apply`) both apply it.
    pub fn game_move(&self) -> GameMove<'_> {
        GameMove { counts: &self.counts_after, steps_left: self.steps_left_after, turn: self.turn + 1, score: self.score, done: self.done_after, shown_at: &self.received_at }
    }
}

/// A game's state after one of its turns.
#[derive(Debug, Clone, Copy)]
pub struct GameMove<'t> {
    pub counts: &'t [u8],
    pub steps_left: i64,
    /// The game's next turn.
    pub turn: i64,
    pub score: f64,
    pub done: bool,
    /// When the state after the turn was shown: when its answer went out.
    pub shown_at: &'t str,
}

/// The measures stored when a game ends.
#[derive(Debug, Clone, Copy)]
pub struct GameEnd {
    pub performance_ratio: f64,
    pub human_idle_share: f64,
    pub robot_idle_share: f64,
    pub concurrent_share: f64,
    pub collisions: i64,
    pub mean_decision_ms: Option<f64>,
}

const GAME_SQL: &str = concat!("SELECT ", game_columns!(), " FROM games g WHERE g.participant_id = ? AND g.round = ?");
const GAMES_SQL: &str = concat!("SELECT ", game_columns!(), " FROM games g ORDER BY g.participant_id, g.round");
const GAMES_OF_SQL: &str = concat!("SELECT ", game_columns!(), " FROM games g WHERE g.participant_id = ? ORDER BY g.round");
pub(super) const TURNS_SQL: &str = concat!("SELECT ", turn_columns!(), " FROM turns t WHERE t.game_id = ? ORDER BY t.turn");
const TURN_SQL: &str = concat!("SELECT ", turn_columns!(), " FROM turns t WHERE t.game_id = ? AND t.turn = ?");
const ALL_TURNS_SQL: &str = concat!("SELECT ", turn_columns!(), " FROM turns t ORDER BY t.game_id, t.turn");
/// The participant of a token and their game of one round (if it began), in one read.
const TURN_CONTEXT_SQL: &str = concat!(
    "SELECT ",
    participant_columns!(),
    ", ",
    game_columns!(),
    " FROM sessions s JOIN participants p ON p.id = s.participant_id LEFT JOIN games g ON g.participant_id = p.id AND g.round = ? WHERE s.token_hash = ?"
);
const INSERT_TURN_SQL: &str = "INSERT INTO turns (game_id, turn, counts_before, steps_left_before, human, robot, collision, reward, score, shown_at, received_at, decision_ms, answer, counts_after, steps_left_after, done_after)
     VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)";
/// A game's move (`GameMove`), only if the turn ?8 is the game's next.
const ADVANCE_GAME_SQL: &str = "UPDATE games SET counts = ?1, steps_left = ?2, turn = ?3, score = ?4, done = ?5, state_shown_at = ?6
     WHERE id = ?7 AND turn = ?8 AND done = 0";
const FINISH_GAME_SQL: &str =
    "UPDATE games SET finished_at = ?, performance_ratio = ?, human_idle_share = ?, robot_idle_share = ?, concurrent_share = ?, collisions = ?, mean_decision_ms = ? WHERE id = ?";

fn game(conn: &Connection, participant_id: i64, round: i64) -> rusqlite::Result<Option<GameRow>> {
    conn.prepare_cached(GAME_SQL)?.query_row((participant_id, round), GameRow::read).optional()
}

fn turns(conn: &Connection, game_id: i64) -> rusqlite::Result<Vec<TurnRow>> {
    conn.prepare_cached(TURNS_SQL)?.query_map([game_id], TurnRow::read)?.collect()
}

fn finish_game(conn: &Connection, game_id: i64, end: &GameEnd, at: &str) -> rusqlite::Result<usize> {
    conn.prepare_cached(FINISH_GAME_SQL)?.execute(rusqlite::params![
        at,
        end.performance_ratio,
        end.human_idle_share,
        end.robot_idle_share,
        end.concurrent_share,
        end.collisions,
        end.mean_decision_ms,
        game_id
    ])
}

/// Stores one turn and moves its game by it (`TurnRow::game_move`), as one-row statements
/// without triggers (migration 0010: a statement firing triggers inside the batch has
/// SQLite journal every page it touches). `StaleTurn`: it was not the game's next, and
/// nothing is written. Once the turn's row is in, any other error undoes the whole batch: a
/// turn and its game's state are never stored apart. `participant_id`: the game's player.
fn store_turn(conn: &Connection, t: &TurnRow, participant_id: i64) -> StoreResult<()> {
    let m = t.game_move();
    let (before, after) = (to_json(&t.counts_before), to_json(m.counts));
    // The row first: a turn number played already (the primary key) or a refused value is
    // refused alone, before anything is written.
    conn.prepare_cached(INSERT_TURN_SQL)?
        .execute(rusqlite::params![
            t.game_id,
            t.turn,
            before,
            t.steps_left_before,
            t.human,
            t.robot,
            t.collision,
            t.reward,
            t.score,
            t.shown_at,
            t.received_at,
            t.decision_ms,
            t.answer,
            after,
            t.steps_left_after,
            t.done_after
        ])
        .map_err(|e| StoreError::from(e).of_turn())?;
    let half_way = |e: rusqlite::Error| StoreError::from(e).half_way();
    let moved = conn
        .prepare_cached(ADVANCE_GAME_SQL)
        .and_then(|mut q| q.execute(rusqlite::params![after, m.steps_left, m.turn, m.score, m.done, m.shown_at, t.game_id, t.turn]))
        .map_err(half_way)?;
    if moved == 0 {
        // Ahead of the game's turn, or the game is over: the row goes again.
        conn.prepare_cached("DELETE FROM turns WHERE game_id = ? AND turn = ?").and_then(|mut q| q.execute((t.game_id, t.turn))).map_err(half_way)?;
        return Err(StoreError::StaleTurn);
    }
    participants::seen(conn, participant_id, &t.received_at).map_err(half_way)?;
    Ok(())
}

/// A game's last turn: with it the game's measures and the participant's move on.
pub(super) struct LastTurn {
    row: TurnRow,
    end: GameEnd,
    participant_id: i64,
    /// The step the participant leaves, only if still there, and the one they enter.
    from: Position,
    to: Position,
    at: String,
}

/// A game's last turn, the game's measures and the participant's move on with its stage
/// event. A participant no longer at the game's step cannot happen while the game is live
/// in memory; should it, this is an error that undoes the whole batch (the turn and the
/// game's measures are already written in it).
fn store_last_turn(conn: &Connection, l: &LastTurn) -> StoreResult<()> {
    store_turn(conn, &l.row, l.participant_id)?;
    let half_way = |e: rusqlite::Error| StoreError::from(e).half_way();
    finish_game(conn, l.row.game_id, &l.end, &l.at).map_err(half_way)?;
    if !participants::move_on(conn, l.participant_id, l.from, l.to, &l.at).map_err(half_way)? {
        tracing::error!(participant = l.participant_id, "a game's last turn found its participant elsewhere than at the game");
        return Err(StoreError::HalfWritten("the participant was not at the game's step".into()));
    }
    Ok(())
}

/// A turn to store: most end nothing; a game's last one also stores the game's measures
/// and moves the participant on.
#[allow(clippy::large_enum_variant, reason = "most turns are `Next`: boxing it would allocate on every turn; the rare last turn is boxed")]
pub(super) enum TurnWrite {
    Next { row: TurnRow, participant_id: i64 },
    Last(Box<LastTurn>),
}

impl Queued for TurnWrite {
    fn store(&self, conn: &Connection) -> StoreResult<()> {
        match self {
            TurnWrite::Next { row, participant_id } => store_turn(conn, row, *participant_id),
            TurnWrite::Last(last) => store_last_turn(conn, last),
        }
    }

    /// A turn moves `last_seen_at`; a last turn, the stage too.
    fn participant(&self) -> i64 {
        match self {
            TurnWrite::Next { participant_id, .. } => *participant_id,
            TurnWrite::Last(last) => last.participant_id,
        }
    }
}

impl Store {
    pub async fn game(&self, participant_id: i64, round: i64) -> StoreResult<Option<GameRow>> {
        self.reads.point("game", move |c| game(c, participant_id, round)).await
    }

    pub async fn turns(&self, game_id: i64) -> StoreResult<Vec<TurnRow>> {
        self.reads.point("turns", move |c| turns(c, game_id)).await
    }

    pub async fn turn(&self, game_id: i64, turn: i64) -> StoreResult<Option<TurnRow>> {
        self.reads.point("turn", move |c| c.prepare_cached(TURN_SQL)?.query_row((game_id, turn), TurnRow::read).optional()).await
    }

    /// The participant of a token and their game of one round, in one read: what a turn
    /// needs when its game is not in memory.
    pub async fn turn_context(&self, token_hash: &str, round: i64) -> StoreResult<Option<(ParticipantRow, Option<GameRow>)>> {
        let token = token_hash.to_string();
        self.reads
            .point("turn_context", move |c| {
                c.prepare_cached(TURN_CONTEXT_SQL)?
                    .query_row((round, &token), |r| {
                        let game = match r.get::<_, Option<i64>>(participants::WIDTH)? {
                            Some(_) => Some(GameRow::read_at(r, participants::WIDTH)?),
                            None => None,
                        };
                        Ok((ParticipantRow::read(r)?, game))
                    })
                    .optional()
            })
            .await
    }

    /// Every game, by participant and round.
    pub async fn games(&self) -> StoreResult<Vec<GameRow>> {
        self.reads.experimenter(|c| c.prepare_cached(GAMES_SQL)?.query_map([], GameRow::read)?.collect()).await
    }

    pub async fn games_of(&self, participant_id: i64) -> StoreResult<Vec<GameRow>> {
        self.reads.experimenter(move |c| c.prepare_cached(GAMES_OF_SQL)?.query_map([participant_id], GameRow::read)?.collect()).await
    }

    /// Every turn, by game and turn.
    pub async fn all_turns(&self) -> StoreResult<Vec<TurnRow>> {
        self.reads.experimenter(|c| c.prepare_cached(ALL_TURNS_SQL)?.query_map([], TurnRow::read)?.collect()).await
    }

    /// Stores a turn that does not end its game, with the game's move (`store_turn`), in the
    /// open batch, answered once the batch has committed. `Ok(false)`: the turn was not the
    /// game's next (a concurrent copy of the same request got there first). `since`: when the
    /// request began waiting, so that its waits do not add up; `participant_id`: the player,
    /// whose `last_seen_at` the turn moves.
    pub async fn record_turn(&self, t: &TurnRow, participant_id: i64, since: std::time::Instant) -> StoreResult<bool> {
        stored(self.writer.write_queued(TurnWrite::Next { row: t.clone(), participant_id }, since).await)
    }

    /// Stores a game's last turn, the game's measures and the participant's move to `to`
    /// (from `from`, only if they are still there) with its stage event: queued with the
    /// other turns and stored in the open batch by whoever holds the writer. `Ok(false)`:
    /// the turn was played already (nothing stored). A participant no longer at `from`
    /// cannot happen while the game is live in memory; should it, the whole batch is undone
    /// and `BatchLost` told.
    pub async fn record_last_turn(&self, t: &TurnRow, end: &GameEnd, participant_id: i64, from: Position, to: Position, since: std::time::Instant) -> StoreResult<bool> {
        let last = LastTurn { row: t.clone(), end: *end, participant_id, from, to, at: now() };
        stored(self.writer.write_queued(TurnWrite::Last(Box::new(last)), since).await)
    }
}

/// A queued turn's outcome: `false` when it was not its game's next.
fn stored(r: StoreResult<()>) -> StoreResult<bool> {
    match r {
        Ok(()) => Ok(true),
        Err(StoreError::StaleTurn) => Ok(false),
        Err(e) => Err(e),
    }
}

impl WriteTx {
    pub async fn game(&mut self, participant_id: i64, round: i64) -> StoreResult<Option<GameRow>> {
        Ok(game(self.conn(), participant_id, round)?)
    }

    pub async fn turns(&mut self, game_id: i64) -> StoreResult<Vec<TurnRow>> {
        Ok(turns(self.conn(), game_id)?)
    }

    /// Opens the game of a round (`-1`: the practice) at its start: `counts` objects per
    /// kind, `steps_left` steps, and the optimal team's score from there.
    pub async fn insert_game(&mut self, participant_id: i64, round: i64, configuration: &str, counts: &[u8], steps_left: i64, optimal: f64) -> StoreResult<()> {
        let now = now();
        self.conn()
            .prepare_cached(
                "INSERT INTO games (participant_id, round, configuration, counts, steps_left, started_at, state_shown_at, optimal_score) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            )?
            .execute(rusqlite::params![participant_id, round, configuration, to_json(counts), steps_left, now, now, optimal])?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{StoreError, TurnRow, store_turn};

    fn turn(game_id: i64, turn: i64, done_after: bool, at: &str) -> TurnRow {
        TurnRow {
            game_id,
            turn,
            counts_before: vec![2, 1],
            steps_left_before: 5 - turn,
            human: "duck".into(),
            robot: "none".into(),
            collision: false,
            reward: 1.0,
            score: turn as f64 + 1.0,
            shown_at: at.into(),
            received_at: at.into(),
            decision_ms: Some(500.0),
            answer: "{}".into(),
            counts_after: vec![1, 1],
            steps_left_after: 4 - turn,
            done_after,
        }
    }

    /// What a turn leaves behind: the game's turn counter, done flag and score, the
    /// participant's last request and the number of turn rows.
    fn state(db: &rusqlite::Connection) -> (i64, i64, f64, String, i64) {
        db.query_row("SELECT g.turn, g.done, g.score, p.last_seen_at, (SELECT COUNT(*) FROM turns) FROM games g JOIN participants p ON p.id = g.participant_id", [], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
        })
        .unwrap()
    }

    #[tokio::test]
    async fn the_database_takes_only_a_games_next_turn_and_moves_the_game_with_it() {
        let (_dir, db) = crate::store::migrated_database().await;
        // No trigger on the turns: inside the writer's batch, a statement that fires one has
        // SQLite journal every page it touches (migration 0010).
        let triggers: i64 = db.query_row("SELECT COUNT(*) FROM sqlite_master WHERE type = 'trigger' AND tbl_name = 'turns'", [], |r| r.get(0)).unwrap();
        assert_eq!(triggers, 0);
        let t0 = "2026-12-15T10:00:00.000Z";
        db.execute(
            "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, phase) VALUES ('P1', 'easy', 0, '[]', 1, 'practice', ?1, ?1, 'live')",
            [t0],
        )
        .unwrap();
        db.execute(
            "INSERT INTO games (participant_id, round, configuration, counts, steps_left, started_at, state_shown_at, optimal_score) VALUES (1, 0, 'c', '[2,1]', 5, ?1, ?1, 3.0)",
            [t0],
        )
        .unwrap();
        let game: i64 = db.query_row("SELECT id FROM games", [], |r| r.get(0)).unwrap();
        // As in the writer's batch: every statement inside one open transaction.
        db.execute_batch("BEGIN IMMEDIATE").unwrap();
        let t1 = "2026-12-15T10:00:01.000Z";
        store_turn(&db, &turn(game, 0, false, t1), 1).unwrap();
        assert_eq!(state(&db), (1, 0, 1.0, t1.to_string(), 1));
        // Played already (the row's key), or ahead of the game: refused, nothing written.
        let t2 = "2026-12-15T10:00:02.000Z";
        for stale in [turn(game, 0, false, t2), turn(game, 2, false, t2)] {
            assert!(matches!(store_turn(&db, &stale, 1), Err(StoreError::StaleTurn)), "turn {}", stale.turn);
            assert_eq!(state(&db), (1, 0, 1.0, t1.to_string(), 1), "turn {}", stale.turn);
        }
        // The last turn ends the game: no turn after it is taken.
        store_turn(&db, &turn(game, 1, true, t2), 1).unwrap();
        assert_eq!(state(&db), (2, 1, 2.0, t2.to_string(), 2));
        assert!(matches!(store_turn(&db, &turn(game, 2, false, "2026-12-15T10:00:03.000Z"), 1), Err(StoreError::StaleTurn)));
        assert_eq!(state(&db), (2, 1, 2.0, t2.to_string(), 2));
        // A value the table refuses is refused alone, before anything is written.
        let mut bad = turn(game, 2, false, "yesterday");
        bad.received_at = "yesterday".into();
        assert!(matches!(store_turn(&db, &bad, 1), Err(StoreError::Conflict(_))));
        db.execute_batch("COMMIT").unwrap();
        assert_eq!(state(&db), (2, 1, 2.0, t2.to_string(), 2));
    }

    /// The game kept in memory and the game in the database follow a turn alike: both take
    /// the turn's one move.
    #[tokio::test]
    async fn a_turn_moves_the_game_in_memory_as_it_moves_the_stored_game() {
        let (_dir, db) = crate::store::migrated_database().await;
        let t0 = "2026-12-15T10:00:00.000Z";
        db.execute(
            "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, phase) VALUES ('P1', 'easy', 0, '[]', 1, 'practice', ?1, ?1, 'live')",
            [t0],
        )
        .unwrap();
        db.execute(
            "INSERT INTO games (participant_id, round, configuration, counts, steps_left, started_at, state_shown_at, optimal_score) VALUES (1, 0, 'c', '[2,1]', 5, ?1, ?1, 3.0)",
            [t0],
        )
        .unwrap();
        let mut in_memory = super::game(&db, 1, 0).unwrap().unwrap();
        for (n, done) in [(0, false), (1, true)] {
            let t = turn(in_memory.id, n, done, &format!("2026-12-15T10:00:0{}.000Z", n + 1));
            store_turn(&db, &t, 1).unwrap();
            in_memory.apply(t.game_move());
            let stored = super::game(&db, 1, 0).unwrap().unwrap();
            let sides = |g: &super::GameRow| (g.counts.clone(), g.steps_left, g.turn, g.score, g.done, g.state_shown_at.clone());
            assert_eq!(sides(&in_memory), sides(&stored), "after turn {n}");
        }
    }
}

#[cfg(test)]
mod rows {
    use super::{GameRow, TurnRow};

    /// Each column lands in its own field: every value below differs from the others.
    #[tokio::test]
    async fn a_games_and_a_turns_rows_read_every_column_into_its_field() {
        let (_dir, db) = crate::store::migrated_database().await;
        db.execute(
            "INSERT INTO participants (id, code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, phase)
             VALUES (5, 'P1', 'easy', 0, '[]', 1, 'game', '2026-12-15T00:00:00.000Z', '2026-12-15T00:00:00.000Z', 'live')",
            [],
        )
        .unwrap();
        db.execute(
            "INSERT INTO games (id, participant_id, round, configuration, counts, steps_left, turn, score, done, started_at, state_shown_at, finished_at, optimal_score,
                 performance_ratio, human_idle_share, robot_idle_share, concurrent_share, collisions, mean_decision_ms)
             VALUES (11, 5, 2, 'cfg', '[3,0,1]', 4, 6, 7.5, 1, '2026-12-15T01:00:00.000Z', '2026-12-15T02:00:00.000Z', '2026-12-15T03:00:00.000Z', 8.5,
                 0.25, 0.125, 0.375, 0.625, 9, 1234.5)",
            [],
        )
        .unwrap();
        let g: GameRow = super::game(&db, 5, 2).unwrap().unwrap();
        assert_eq!(
            (g.id, g.participant_id, g.round, g.configuration.as_str(), g.counts.as_slice(), g.steps_left, g.turn, g.score, g.done),
            (11, 5, 2, "cfg", &[3u8, 0, 1][..], 4, 6, 7.5, true)
        );
        assert_eq!(
            (g.started_at.as_str(), g.state_shown_at.as_str(), g.finished_at.as_deref(), g.optimal_score),
            ("2026-12-15T01:00:00.000Z", "2026-12-15T02:00:00.000Z", Some("2026-12-15T03:00:00.000Z"), 8.5)
        );
        assert_eq!(
            (g.performance_ratio, g.human_idle_share, g.robot_idle_share, g.concurrent_share, g.collisions, g.mean_decision_ms),
            (Some(0.25), Some(0.125), Some(0.375), Some(0.625), Some(9), Some(1234.5))
        );
        db.execute(
            "INSERT INTO turns (game_id, turn, counts_before, steps_left_before, human, robot, collision, reward, score, shown_at, received_at, decision_ms, answer,
                 counts_after, steps_left_after, done_after)
             VALUES (11, 3, '[2,2]', 5, 'duck', 'ball', 1, -0.5, 2.5, '2026-12-15T04:00:00.000Z', '2026-12-15T05:00:00.000Z', 321.5, '{\"a\":1}', '[1,2]', 4, 1)",
            [],
        )
        .unwrap();
        let ts: Vec<TurnRow> = super::turns(&db, 11).unwrap();
        let t = &ts[0];
        assert_eq!(
            (t.game_id, t.turn, t.counts_before.as_slice(), t.steps_left_before, t.human.as_str(), t.robot.as_str(), t.collision),
            (11, 3, &[2u8, 2][..], 5, "duck", "ball", true)
        );
        assert_eq!(
            (t.reward, t.score, t.shown_at.as_str(), t.received_at.as_str(), t.decision_ms, t.answer.as_str()),
            (-0.5, 2.5, "2026-12-15T04:00:00.000Z", "2026-12-15T05:00:00.000Z", Some(321.5), "{\"a\":1}")
        );
        assert_eq!((t.counts_after.as_slice(), t.steps_left_after, t.done_after), (&[1u8, 2][..], 4, true));
    }
}
