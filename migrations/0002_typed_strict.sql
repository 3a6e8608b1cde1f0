-- Typed, STRICT tables with CHECK constraints, and one time format.
--
-- Every time is UTC with millisecond precision and a Z, fixed width (24 characters), so that
-- text order is time order: 2026-12-15T04:20:00.123Z. Rows written by schema 0001 (RFC 3339
-- of variable width) are converted with strftime('%Y-%m-%dT%H:%M:%fZ', x).
--
-- Rebuild recipe (sqlx runs this file in one transaction, where PRAGMA foreign_keys cannot be
-- changed): rename each old table to *_old (SQLite rewrites the old tables' foreign keys and
-- triggers to follow), create the new tables under the real names, copy, drop the old tables
-- children first (their triggers and indexes go with them), then recreate indexes and
-- triggers. The new tables never reference an *_old table, so dropping one neither cascades
-- into nor violates a new table.
--
-- Every table that holds a participant's data references participants(id) ON DELETE CASCADE
-- (turns through games): deleting the participant row deletes all of it. Tables added later
-- must do the same (see docs/researcher-guide.md, "Withdrawal").

ALTER TABLE participants RENAME TO participants_old;
ALTER TABLE platform_ids RENAME TO platform_ids_old;
ALTER TABLE sessions RENAME TO sessions_old;
ALTER TABLE demonstration_views RENAME TO demonstration_views_old;
ALTER TABLE games RENAME TO games_old;
ALTER TABLE turns RENAME TO turns_old;
ALTER TABLE strategy_answers RENAME TO strategy_answers_old;
ALTER TABLE survey_answers RENAME TO survey_answers_old;
ALTER TABLE settings RENAME TO settings_old;

CREATE TABLE participants (
    id              INTEGER PRIMARY KEY,
    code            TEXT NOT NULL UNIQUE,
    condition       TEXT NOT NULL CHECK (length(condition) BETWEEN 1 AND 64),
    latin_row       INTEGER NOT NULL CHECK (latin_row >= 0),
    round_order     TEXT NOT NULL CHECK (json_valid(round_order) AND json_type(round_order) = 'array'),
    option_seed     INTEGER NOT NULL,
    stage           TEXT NOT NULL CHECK (stage IN ('practice', 'teaching', 'game', 'strategy', 'survey', 'completion', 'done')),
    round           INTEGER NOT NULL DEFAULT 0 CHECK (round >= 0),
    demographics    TEXT NOT NULL DEFAULT '{}' CHECK (json_valid(demographics) AND json_type(demographics) = 'object'),
    simulated       INTEGER NOT NULL DEFAULT 0 CHECK (simulated IN (0, 1)),
    excluded        INTEGER NOT NULL DEFAULT 0 CHECK (excluded IN (0, 1)),
    exclusion_reason TEXT,
    completion_code TEXT,
    created_at      TEXT NOT NULL CHECK (created_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    last_seen_at    TEXT NOT NULL CHECK (last_seen_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    completed_at    TEXT CHECK (completed_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    CHECK ((completed_at IS NULL) = (completion_code IS NULL))
) STRICT;

CREATE TABLE platform_ids (
    participant_id  INTEGER PRIMARY KEY REFERENCES participants(id) ON DELETE CASCADE,
    prolific_pid    TEXT UNIQUE,
    study_id        TEXT,
    session_id      TEXT
) STRICT;

CREATE TABLE sessions (
    token_hash      TEXT PRIMARY KEY,
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    created_at      TEXT NOT NULL CHECK (created_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z')
) STRICT;

CREATE TABLE demonstration_views (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    round           INTEGER NOT NULL CHECK (round >= 0),
    demonstration   INTEGER NOT NULL CHECK (demonstration >= -1),
    viewed_at       TEXT NOT NULL CHECK (viewed_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    PRIMARY KEY (participant_id, round, demonstration)
) STRICT;

CREATE TABLE games (
    id              INTEGER PRIMARY KEY,
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    round           INTEGER NOT NULL CHECK (round >= -1),
    configuration   TEXT NOT NULL,
    counts          TEXT NOT NULL CHECK (json_valid(counts) AND json_type(counts) = 'array'),
    steps_left      INTEGER NOT NULL CHECK (steps_left >= 0),
    turn            INTEGER NOT NULL DEFAULT 0 CHECK (turn >= 0),
    score           REAL NOT NULL DEFAULT 0,
    done            INTEGER NOT NULL DEFAULT 0 CHECK (done IN (0, 1)),
    started_at      TEXT NOT NULL CHECK (started_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    state_shown_at  TEXT NOT NULL CHECK (state_shown_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    finished_at     TEXT CHECK (finished_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    optimal_score   REAL NOT NULL,
    performance_ratio REAL,
    human_idle_share REAL,
    robot_idle_share REAL,
    concurrent_share REAL,
    collisions      INTEGER CHECK (collisions >= 0),
    mean_decision_ms REAL,
    UNIQUE (participant_id, round)
) STRICT;

CREATE TABLE turns (
    game_id         INTEGER NOT NULL REFERENCES games(id) ON DELETE CASCADE,
    turn            INTEGER NOT NULL CHECK (turn >= 0),
    counts_before   TEXT NOT NULL CHECK (json_valid(counts_before) AND json_type(counts_before) = 'array'),
    steps_left_before INTEGER NOT NULL,
    human           TEXT NOT NULL,
    robot           TEXT NOT NULL,
    collision       INTEGER NOT NULL CHECK (collision IN (0, 1)),
    reward          REAL NOT NULL,
    score           REAL NOT NULL,
    shown_at        TEXT NOT NULL CHECK (shown_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    received_at     TEXT NOT NULL CHECK (received_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    decision_ms     REAL,
    answer          TEXT NOT NULL CHECK (json_valid(answer)),
    counts_after    TEXT NOT NULL CHECK (json_valid(counts_after) AND json_type(counts_after) = 'array'),
    steps_left_after INTEGER NOT NULL CHECK (steps_left_after >= 0),
    done_after      INTEGER NOT NULL CHECK (done_after IN (0, 1)),
    PRIMARY KEY (game_id, turn)
) STRICT;

CREATE TABLE strategy_answers (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    round           INTEGER NOT NULL CHECK (round >= 0),
    configuration   TEXT NOT NULL,
    choice          TEXT NOT NULL,
    correct         INTEGER NOT NULL CHECK (correct IN (0, 1)),
    option_order    TEXT NOT NULL CHECK (json_valid(option_order) AND json_type(option_order) = 'array'),
    answered_at     TEXT NOT NULL CHECK (answered_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    PRIMARY KEY (participant_id, round)
) STRICT;

CREATE TABLE survey_answers (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    item_id         TEXT NOT NULL,
    value           INTEGER NOT NULL,
    answered_at     TEXT NOT NULL CHECK (answered_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    PRIMARY KEY (participant_id, item_id)
) STRICT;

CREATE TABLE settings (
    key             TEXT PRIMARY KEY,
    value           TEXT NOT NULL
) STRICT;

INSERT INTO participants (id, code, condition, latin_row, round_order, option_seed, stage, round, demographics,
        simulated, excluded, exclusion_reason, completion_code, created_at, last_seen_at, completed_at)
    SELECT id, code, condition, latin_row, round_order, option_seed, stage, round, demographics,
        simulated, excluded, exclusion_reason, completion_code,
        strftime('%Y-%m-%dT%H:%M:%fZ', created_at), strftime('%Y-%m-%dT%H:%M:%fZ', last_seen_at),
        strftime('%Y-%m-%dT%H:%M:%fZ', completed_at)
    FROM participants_old;
INSERT INTO platform_ids (participant_id, prolific_pid, study_id, session_id)
    SELECT participant_id, prolific_pid, study_id, session_id FROM platform_ids_old;
INSERT INTO sessions (token_hash, participant_id, created_at)
    SELECT token_hash, participant_id, strftime('%Y-%m-%dT%H:%M:%fZ', created_at) FROM sessions_old;
INSERT INTO demonstration_views (participant_id, round, demonstration, viewed_at)
    SELECT participant_id, round, demonstration, strftime('%Y-%m-%dT%H:%M:%fZ', viewed_at) FROM demonstration_views_old;
INSERT INTO games (id, participant_id, round, configuration, counts, steps_left, turn, score, done, started_at,
        state_shown_at, finished_at, optimal_score, performance_ratio, human_idle_share, robot_idle_share,
        concurrent_share, collisions, mean_decision_ms)
    SELECT id, participant_id, round, configuration, counts, steps_left, turn, score, done,
        strftime('%Y-%m-%dT%H:%M:%fZ', started_at), strftime('%Y-%m-%dT%H:%M:%fZ', state_shown_at),
        strftime('%Y-%m-%dT%H:%M:%fZ', finished_at), optimal_score, performance_ratio, human_idle_share,
        robot_idle_share, concurrent_share, collisions, mean_decision_ms
    FROM games_old;
INSERT INTO turns (game_id, turn, counts_before, steps_left_before, human, robot, collision, reward, score,
        shown_at, received_at, decision_ms, answer, counts_after, steps_left_after, done_after)
    SELECT game_id, turn, counts_before, steps_left_before, human, robot, collision, reward, score,
        strftime('%Y-%m-%dT%H:%M:%fZ', shown_at), strftime('%Y-%m-%dT%H:%M:%fZ', received_at), decision_ms,
        answer, counts_after, steps_left_after, done_after
    FROM turns_old;
INSERT INTO strategy_answers (participant_id, round, configuration, choice, correct, option_order, answered_at)
    SELECT participant_id, round, configuration, choice, correct, option_order, strftime('%Y-%m-%dT%H:%M:%fZ', answered_at)
    FROM strategy_answers_old;
INSERT INTO survey_answers (participant_id, item_id, value, answered_at)
    SELECT participant_id, item_id, value, strftime('%Y-%m-%dT%H:%M:%fZ', answered_at) FROM survey_answers_old;
INSERT INTO settings (key, value) SELECT key, value FROM settings_old;

DROP TABLE turns_old;
DROP TABLE games_old;
DROP TABLE demonstration_views_old;
DROP TABLE strategy_answers_old;
DROP TABLE survey_answers_old;
DROP TABLE sessions_old;
DROP TABLE platform_ids_old;
DROP TABLE participants_old;
DROP TABLE settings_old;

CREATE INDEX participants_condition ON participants(condition, completed_at, last_seen_at);
CREATE INDEX sessions_participant ON sessions(participant_id);
CREATE INDEX games_participant ON games(participant_id);

-- A turn is stored only as the game's next turn, and storing it advances the game: one
-- statement, so a turn and its game's new state commit together (and cheaply).
CREATE TRIGGER turn_must_be_next BEFORE INSERT ON turns
WHEN (SELECT turn FROM games WHERE id = NEW.game_id) IS NOT NEW.turn
  OR (SELECT done FROM games WHERE id = NEW.game_id) = 1
BEGIN
    SELECT RAISE(ABORT, 'stale turn');
END;

CREATE TRIGGER turn_advances_game AFTER INSERT ON turns
BEGIN
    UPDATE games SET counts = NEW.counts_after, steps_left = NEW.steps_left_after, turn = NEW.turn + 1,
        score = NEW.score, done = NEW.done_after, state_shown_at = NEW.received_at
    WHERE id = NEW.game_id;
    UPDATE participants SET last_seen_at = NEW.received_at
    WHERE id = (SELECT participant_id FROM games WHERE id = NEW.game_id);
END;
