-- Participants: analysis data keyed by a random participant code. Platform ids live in
-- platform_ids so that exports of analysis data never carry them.
CREATE TABLE participants (
    id              INTEGER PRIMARY KEY,
    code            TEXT NOT NULL UNIQUE,
    condition       TEXT NOT NULL,
    latin_row       INTEGER NOT NULL,
    round_order     TEXT NOT NULL,          -- JSON list of configuration names
    option_seed     INTEGER NOT NULL,       -- seeds the strategy options' order
    stage           TEXT NOT NULL,
    round           INTEGER NOT NULL DEFAULT 0,
    demographics    TEXT NOT NULL DEFAULT '{}',
    simulated       INTEGER NOT NULL DEFAULT 0,
    excluded        INTEGER NOT NULL DEFAULT 0,
    exclusion_reason TEXT,
    completion_code TEXT,
    created_at      TEXT NOT NULL,
    last_seen_at    TEXT NOT NULL,
    completed_at    TEXT
);
CREATE INDEX participants_condition ON participants(condition, completed_at, last_seen_at);

CREATE TABLE platform_ids (
    participant_id  INTEGER PRIMARY KEY REFERENCES participants(id),
    prolific_pid    TEXT UNIQUE,
    study_id        TEXT,
    session_id      TEXT
);

-- A participant may hold several tokens (a returning Prolific participant gets a new one).
CREATE TABLE sessions (
    token_hash      TEXT PRIMARY KEY,
    participant_id  INTEGER NOT NULL REFERENCES participants(id),
    created_at      TEXT NOT NULL
);

CREATE TABLE demonstration_views (
    participant_id  INTEGER NOT NULL REFERENCES participants(id),
    round           INTEGER NOT NULL,
    demonstration   INTEGER NOT NULL,       -- -1: the score sheet of the explicit condition
    viewed_at       TEXT NOT NULL,
    PRIMARY KEY (participant_id, round, demonstration)
);

-- round = -1 is the practice game.
CREATE TABLE games (
    id              INTEGER PRIMARY KEY,
    participant_id  INTEGER NOT NULL REFERENCES participants(id),
    round           INTEGER NOT NULL,
    configuration   TEXT NOT NULL,
    counts          TEXT NOT NULL,          -- JSON list, kind order
    steps_left      INTEGER NOT NULL,
    turn            INTEGER NOT NULL DEFAULT 0,
    score           REAL NOT NULL DEFAULT 0,
    done            INTEGER NOT NULL DEFAULT 0,
    started_at      TEXT NOT NULL,
    state_shown_at  TEXT NOT NULL,
    finished_at     TEXT,
    optimal_score   REAL NOT NULL,
    performance_ratio REAL,
    human_idle_share REAL,
    robot_idle_share REAL,
    concurrent_share REAL,
    collisions      INTEGER,
    mean_decision_ms REAL,
    UNIQUE (participant_id, round)
);

CREATE TABLE turns (
    game_id         INTEGER NOT NULL REFERENCES games(id),
    turn            INTEGER NOT NULL,
    counts_before   TEXT NOT NULL,
    steps_left_before INTEGER NOT NULL,
    human           TEXT NOT NULL,
    robot           TEXT NOT NULL,
    collision       INTEGER NOT NULL,
    reward          REAL NOT NULL,
    score           REAL NOT NULL,
    shown_at        TEXT NOT NULL,
    received_at     TEXT NOT NULL,
    decision_ms     REAL,
    answer          TEXT NOT NULL,          -- the JSON answer, replayed for a retried turn
    counts_after    TEXT NOT NULL,
    steps_left_after INTEGER NOT NULL,
    done_after      INTEGER NOT NULL,
    PRIMARY KEY (game_id, turn)
);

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

CREATE TABLE strategy_answers (
    participant_id  INTEGER NOT NULL REFERENCES participants(id),
    round           INTEGER NOT NULL,
    configuration   TEXT NOT NULL,
    choice          TEXT NOT NULL,
    correct         INTEGER NOT NULL,
    option_order    TEXT NOT NULL,
    answered_at     TEXT NOT NULL,
    PRIMARY KEY (participant_id, round)
);

CREATE TABLE survey_answers (
    participant_id  INTEGER NOT NULL REFERENCES participants(id),
    item_id         TEXT NOT NULL,
    value           INTEGER NOT NULL,
    answered_at     TEXT NOT NULL,
    PRIMARY KEY (participant_id, item_id)
);

CREATE TABLE settings (
    key             TEXT PRIMARY KEY,
    value           TEXT NOT NULL
);
