//! The participants of the tokens seen, as last committed: every participant request starts
//! by asking who its token is, and a reader's page cache is dropped whenever the file
//! changed, so under load (a commit every millisecond or so) each of those reads would read
//! its pages again from the WAL.
//!
//! It stays right because every write goes through this process's one writer (`serve` holds
//! the file's lock): a batch that touched a participant's row reads it again on the writer
//! connection just before it commits (as it will be committed; the writer's page cache is
//! warm) and replaces it here once the commit succeeded, before any of its requests is
//! answered. A read that missed fills an entry only if no commit changed anything since the
//! read began (`epoch`), so a row read just before a commit is never kept after it.

use super::participants::{self, ParticipantRow};
use std::collections::HashMap;
use std::sync::Mutex;

/// Beyond this many tokens the cache starts again empty (about 1 KB each).
const MAX_ENTRIES: usize = 100_000;

#[derive(Debug, Default)]
pub(super) struct ParticipantCache {
    inner: Mutex<Inner>,
}

#[derive(Debug, Default)]
struct Inner {
    epoch: u64,
    by_token: HashMap<String, ParticipantRow>,
    tokens_of: HashMap<i64, Vec<String>>,
}

/// What a batch changed in the participants' rows, dropped from the cache at its commit.
#[derive(Debug, Default)]
pub(super) struct Touched {
    ids: Vec<i64>,
    everyone: bool,
}

impl Touched {
    pub(super) fn participant(&mut self, id: i64) {
        self.ids.push(id);
    }
    pub(super) fn everyone(&mut self) {
        self.everyone = true;
    }
}

impl ParticipantCache {
    /// The participant id of a token, without a copy of the row.
    pub(super) fn id_of(&self, token_hash: &str) -> Option<i64> {
        self.inner.lock().expect("participant cache").by_token.get(token_hash).map(|p| p.id)
    }

    pub(super) fn get(&self, token_hash: &str) -> Result<ParticipantRow, u64> {
        let inner = self.inner.lock().expect("participant cache");
        inner.by_token.get(token_hash).cloned().ok_or(inner.epoch)
    }

    /// Keeps a row read from the database, if nothing was dropped since `epoch` (when the
    /// read began).
    pub(super) fn fill(&self, epoch: u64, token_hash: &str, row: &ParticipantRow) {
        let mut inner = self.inner.lock().expect("participant cache");
        if inner.epoch != epoch {
            return;
        }
        if inner.by_token.len() >= MAX_ENTRIES {
            inner.by_token.clear();
            inner.tokens_of.clear();
        }
        inner.by_token.insert(token_hash.to_string(), row.clone());
        inner.tokens_of.entry(row.id).or_default().push(token_hash.to_string());
    }

    /// The touched participants that have an entry here (each once): the rows a batch reads
    /// again before it commits. Empty when everyone was touched (all are dropped).
    fn kept_of(&self, touched: &mut Touched) -> Vec<i64> {
        if touched.everyone {
            return Vec::new();
        }
        touched.ids.sort_unstable();
        touched.ids.dedup();
        let inner = self.inner.lock().expect("participant cache");
        touched.ids.iter().copied().filter(|id| inner.tokens_of.contains_key(id)).collect()
    }

    /// The rows of the touched participants kept here, as the batch about to commit on
    /// `conn` holds them; a row that cannot be read is left out (and dropped at the commit).
    pub(super) fn read_again(&self, conn: &rusqlite::Connection, touched: &mut Touched) -> Vec<ParticipantRow> {
        self.kept_of(touched).into_iter().filter_map(|id| participants::by_id(conn, id).ok()).collect()
    }

    /// What a committed batch changed: the rows it read again replace the entries, the
    /// other touched participants are dropped.
    pub(super) fn committed(&self, touched: &Touched, mut rows: Vec<ParticipantRow>) {
        if touched.ids.is_empty() && !touched.everyone {
            return;
        }
        let mut inner = self.inner.lock().expect("participant cache");
        inner.epoch += 1;
        if touched.everyone {
            inner.by_token.clear();
            inner.tokens_of.clear();
            return;
        }
        // A batch holds at most a few dozen rows: a scan, not a map built at every commit.
        for id in &touched.ids {
            let Some(tokens) = inner.tokens_of.remove(id) else { continue };
            match rows.iter().position(|r| r.id == *id).map(|i| rows.swap_remove(i)) {
                Some(row) => {
                    for token in &tokens {
                        inner.by_token.insert(token.clone(), row.clone());
                    }
                    inner.tokens_of.insert(*id, tokens);
                }
                None => {
                    for token in tokens {
                        inner.by_token.remove(&token);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{ParticipantCache, Touched};

    fn row(id: i64, round: i64) -> super::ParticipantRow {
        super::ParticipantRow {
            id,
            code: format!("P{id}"),
            condition: "easy".into(),
            latin_row: 0,
            round_order: vec!["a".into()],
            option_seed: 1,
            stage: crate::study::Stage::Teaching,
            round,
            demographics: "{}".into(),
            simulated: false,
            excluded: false,
            exclusion_reason: None,
            completion_code: None,
            created_at: "t".into(),
            last_seen_at: "t".into(),
            completed_at: None,
            study_version: None,
            phase: crate::study::Phase::Live,
        }
    }

    #[test]
    fn a_commit_replaces_or_drops_the_participants_it_touched_and_a_read_from_before_it_is_not_kept() {
        let cache = ParticipantCache::default();
        let epoch = cache.get("t1").unwrap_err();
        cache.fill(epoch, "t1", &row(1, 0));
        cache.fill(epoch, "t2", &row(2, 0));
        assert_eq!(cache.get("t1").unwrap().round, 0);
        // A read of participant 1 begins, a batch touching 1 commits, the read ends.
        let mut t = Touched::default();
        t.participant(1);
        t.participant(1);
        t.participant(3);
        assert_eq!(cache.kept_of(&mut t), vec![1], "only kept participants are read again, once");
        cache.committed(&t, Vec::new());
        let during = cache.get("t1").unwrap_err();
        assert_ne!(during, epoch);
        cache.fill(epoch, "t1", &row(1, 0));
        assert!(cache.get("t1").is_err(), "a row read before the commit is not kept");
        assert_eq!(cache.get("t2").unwrap().id, 2, "others stay");
        cache.fill(during, "t1", &row(1, 1));
        assert_eq!(cache.get("t1").unwrap().round, 1);
        // A commit with the row read again replaces it.
        cache.committed(&t, vec![row(1, 2)]);
        assert_eq!(cache.get("t1").unwrap().round, 2);
        let mut all = Touched::default();
        all.everyone();
        cache.committed(&all, Vec::new());
        assert!(cache.get("t1").is_err() && cache.get("t2").is_err());
    }
}
