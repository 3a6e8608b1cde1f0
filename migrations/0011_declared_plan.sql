-- no-transaction
-- The study's declared plan (issues 27, 28, 30): the instructions as a stage of their own,
-- the comprehension check after the practice and `screened_out` for a participant who failed
-- every attempt of it; the answers to the check, the exclusions by declared rule, and the
-- contexts drawn for a condition of random demonstrations.
--
-- SQLite cannot change a CHECK constraint in place, so `participants` is built again by the
-- recipe of https://www.sqlite.org/lang_altertable.html (section 7): foreign keys off while
-- the old table is dropped (which sqlx cannot do inside its own transaction, hence
-- no-transaction), the copy and the swap in one transaction of this file's own. The other
-- tables reference `participants` by name and so follow the new one. Run again after a
-- crash between its COMMIT and sqlx's bookkeeping, it gives the same schema.
PRAGMA foreign_keys = OFF;
BEGIN;

CREATE TABLE participants_new (
    id              INTEGER PRIMARY KEY,
    code            TEXT NOT NULL UNIQUE,
    condition       TEXT NOT NULL CHECK (length(condition) BETWEEN 1 AND 64),
    latin_row       INTEGER NOT NULL CHECK (latin_row >= 0),
    round_order     TEXT NOT NULL CHECK (json_valid(round_order) AND json_type(round_order) = 'array'),
    option_seed     INTEGER NOT NULL,
    stage           TEXT NOT NULL CHECK (stage IN ('instructions', 'practice', 'comprehension', 'teaching', 'game', 'strategy', 'survey', 'completion', 'done', 'screened_out')),
    round           INTEGER NOT NULL DEFAULT 0 CHECK (round >= 0),
    demographics    TEXT NOT NULL DEFAULT '{}' CHECK (json_valid(demographics) AND json_type(demographics) = 'object'),
    simulated       INTEGER NOT NULL DEFAULT 0 CHECK (simulated IN (0, 1)),
    excluded        INTEGER NOT NULL DEFAULT 0 CHECK (excluded IN (0, 1)),
    exclusion_reason TEXT,
    completion_code TEXT,
    created_at      TEXT NOT NULL CHECK (created_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    last_seen_at    TEXT NOT NULL CHECK (last_seen_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    completed_at    TEXT CHECK (completed_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    study_version   TEXT REFERENCES study_versions(fingerprint),
    phase           TEXT NOT NULL DEFAULT 'live' CHECK (phase IN ('pilot', 'live', 'simulated')),
    CHECK ((completed_at IS NULL) = (completion_code IS NULL))
) STRICT;

INSERT INTO participants_new (id, code, condition, latin_row, round_order, option_seed, stage, round, demographics, simulated, excluded,
                              exclusion_reason, completion_code, created_at, last_seen_at, completed_at, study_version, phase)
    SELECT id, code, condition, latin_row, round_order, option_seed, stage, round, demographics, simulated, excluded,
           exclusion_reason, completion_code, created_at, last_seen_at, completed_at, study_version, phase
    FROM participants;
DROP TABLE participants;
ALTER TABLE participants_new RENAME TO participants;

-- A participant screened out by the comprehension check never counts towards balance nor
-- takes a Latin-square row: the balance counts ask for `stage <> 'screened_out'` (the stage
-- is in the balance index, so that they still read the index alone) and the count of
-- everyone assigned leaves them out.
CREATE INDEX participants_active ON participants(study_version, phase, completed_at, condition, last_seen_at, stage);
CREATE INDEX participants_version_phase ON participants(study_version, phase, condition);

-- The balance counts of migrations 0007 and 0009, the count of everyone assigned without the
-- screened out. A stage move fires the update trigger's WHEN only: its body runs when the
-- version, phase, condition or being screened out changes.
CREATE TRIGGER assigned_counts_on_insert AFTER INSERT ON participants
WHEN NEW.stage <> 'screened_out'
BEGIN
    INSERT INTO assigned_counts (study_version, phase, condition, n)
    VALUES (COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1)
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;
CREATE TRIGGER assigned_counts_on_update AFTER UPDATE OF study_version, phase, condition, stage ON participants
WHEN OLD.study_version IS NOT NEW.study_version OR OLD.phase <> NEW.phase OR OLD.condition <> NEW.condition
    OR (OLD.stage = 'screened_out') <> (NEW.stage = 'screened_out')
BEGIN
    UPDATE assigned_counts SET n = n - 1
    WHERE OLD.stage <> 'screened_out'
      AND study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM assigned_counts WHERE n = 0;
    INSERT INTO assigned_counts (study_version, phase, condition, n)
    SELECT COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1 WHERE NEW.stage <> 'screened_out'
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;
CREATE TRIGGER assigned_counts_on_delete AFTER DELETE ON participants
WHEN OLD.stage <> 'screened_out'
BEGIN
    UPDATE assigned_counts SET n = n - 1
    WHERE study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM assigned_counts WHERE n = 0;
END;
CREATE TRIGGER balance_completed_on_insert AFTER INSERT ON participants
WHEN NEW.completed_at IS NOT NULL
BEGIN
    INSERT INTO balance_completed (study_version, phase, condition, n)
    VALUES (COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1)
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;
CREATE TRIGGER balance_completed_on_update AFTER UPDATE OF study_version, phase, condition, completed_at ON participants
BEGIN
    UPDATE balance_completed SET n = n - 1
    WHERE OLD.completed_at IS NOT NULL
      AND study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM balance_completed WHERE n = 0;
    INSERT INTO balance_completed (study_version, phase, condition, n)
    SELECT COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1 WHERE NEW.completed_at IS NOT NULL
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;
CREATE TRIGGER balance_completed_on_delete AFTER DELETE ON participants
WHEN OLD.completed_at IS NOT NULL
BEGIN
    UPDATE balance_completed SET n = n - 1
    WHERE study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM balance_completed WHERE n = 0;
END;

-- Every answer to the comprehension check: one row per item and attempt.
CREATE TABLE IF NOT EXISTS comprehension_answers (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    attempt         INTEGER NOT NULL CHECK (attempt >= 1),
    item_id         TEXT NOT NULL,
    answer          INTEGER NOT NULL CHECK (answer >= 0),
    correct         INTEGER NOT NULL CHECK (correct IN (0, 1)),
    answered_at     TEXT NOT NULL CHECK (answered_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    -- From the attempt's page to its answer, as the server saw it.
    ms              INTEGER CHECK (ms IS NULL OR ms >= 0),
    PRIMARY KEY (participant_id, attempt, item_id)
) STRICT;

-- A participant excluded by a declared rule: the rule, what was measured and the bound.
CREATE TABLE IF NOT EXISTS rule_exclusions (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    rule            TEXT NOT NULL,
    -- The rule's position in the study file: a participant is counted under the first.
    rank            INTEGER NOT NULL CHECK (rank >= 0),
    value           REAL NOT NULL,
    bound           TEXT NOT NULL,
    applied_at      TEXT NOT NULL CHECK (applied_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    PRIMARY KEY (participant_id, rule)
) STRICT;

-- The contexts drawn for a round of a condition of random demonstrations, in the order shown.
CREATE TABLE IF NOT EXISTS random_draws (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    round           INTEGER NOT NULL CHECK (round >= 0),
    seed            INTEGER NOT NULL,
    contexts        TEXT NOT NULL CHECK (json_valid(contexts) AND json_type(contexts) = 'array'),
    PRIMARY KEY (participant_id, round)
) STRICT;

COMMIT;
PRAGMA foreign_keys = ON;
