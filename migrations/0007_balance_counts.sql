-- Balanced assignment counts, at every enrolment inside the writer's transaction: per
-- condition, the participants of a (version, phase) who completed or were seen within the
-- active window. Migration 0006's index made that a read of one index entry per participant
-- of the version and phase, so each enrolment cost more than the one before (0.37 ms at
-- 3,600 participants). Now the completed ones are a count kept by triggers, and only those
-- not completed are read, from an index that starts with them and their last request.

CREATE TABLE balance_completed (
    study_version   TEXT NOT NULL,  -- '' for participants recorded before versions existed
    phase           TEXT NOT NULL,
    condition       TEXT NOT NULL,
    n               INTEGER NOT NULL CHECK (n >= 0),
    PRIMARY KEY (study_version, phase, condition)
) STRICT, WITHOUT ROWID;

INSERT INTO balance_completed (study_version, phase, condition, n)
SELECT COALESCE(study_version, ''), phase, condition, COUNT(*) FROM participants
WHERE completed_at IS NOT NULL GROUP BY 1, 2, 3;

CREATE TRIGGER balance_completed_on_insert AFTER INSERT ON participants
WHEN NEW.completed_at IS NOT NULL
BEGIN
    INSERT INTO balance_completed (study_version, phase, condition, n)
    VALUES (COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1)
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;

-- A count that falls to 0 goes: a deleted participant leaves no row behind.
CREATE TRIGGER balance_completed_on_delete AFTER DELETE ON participants
WHEN OLD.completed_at IS NOT NULL
BEGIN
    UPDATE balance_completed SET n = n - 1
    WHERE study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM balance_completed WHERE n = 0;
END;

-- A turn or a stage move sets none of these columns, so it does not run this trigger.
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

-- The participants not completed, by their last request: the rest of the balance count.
-- It holds last_seen_at, so a turn (whose trigger moves it) updates this index, and only this
-- one: the version/phase/condition counts (the Latin-square row at each enrolment, the
-- dashboards) get an index without the times.
CREATE INDEX participants_active ON participants(study_version, phase, completed_at, last_seen_at, condition);
CREATE INDEX participants_version_phase ON participants(study_version, phase, condition);
DROP INDEX participants_balance;
