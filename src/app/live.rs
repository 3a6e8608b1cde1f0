//! Live games in memory: for each participant whose game is being played, the game as it
//! stands after its last committed turn (counts, steps left, turn, score, the turns so far)
//! and the participant's row, so that a turn needs no read of the database.
//!
//! The memory is loaded from the database on a participant's first turn after the server
//! started (or after their game began) and changed only after the transaction holding a
//! turn has committed. Between commits it is the authority, which is why `serve` refuses a
//! second process on the same file (`StoreOptions::exclusive`). A participant at a game
//! step leaves it only by their game's last turn (no other use case moves them off it), so
//! the row kept here stays right while the game is live. Each participant's entry has its
//! own lock, held across the turn's commit: two turns of one participant are played one
//! after the other, never against the same state.

use crate::store::{GameRow, ParticipantRow, TurnRow};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// A game being played, as of its last committed turn.
#[derive(Debug, Clone)]
pub struct LiveGame {
    pub participant: ParticipantRow,
    pub game: GameRow,
    /// Its turns so far, in order.
    pub turns: Vec<TurnRow>,
}

impl LiveGame {
    /// The game after `t` (committed) was played: it takes the turn's move
    /// (`TurnRow::game_move`), the one the database took.
    pub fn played(&mut self, t: TurnRow) {
        self.game.apply(t.game_move());
        self.turns.push(t);
    }
}

/// One participant's live game, or nothing (not loaded, or no game being played).
pub type Entry = Arc<tokio::sync::Mutex<Option<LiveGame>>>;

/// The live games by participant id (a token's participant comes from the store, which
/// keeps the participants of the tokens seen).
#[derive(Default)]
pub struct LiveGames {
    entries: Mutex<HashMap<i64, Entry>>,
}

impl LiveGames {
    /// The participant's entry, made empty when there is none. Entries stay once made (a
    /// few bytes when empty), so that two requests never hold two entries of one person.
    pub fn entry(&self, participant_id: i64) -> Entry {
        self.entries.lock().expect("entries lock").entry(participant_id).or_default().clone()
    }

    /// The participant's entry if one was made.
    pub fn existing(&self, participant_id: i64) -> Option<Entry> {
        self.entries.lock().expect("entries lock").get(&participant_id).cloned()
    }

    /// Forgets a participant whose data was deleted.
    pub fn forget(&self, participant_id: i64) {
        self.entries.lock().expect("entries lock").remove(&participant_id);
    }
}
