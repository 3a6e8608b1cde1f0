-- Balance counts a person once. Since migration 0012 a platform id is stored
-- normalised and held by one participant, so a person cannot enrol twice under a changed
-- case. Ids stored before it that differ only in case or surrounding space are one person
-- enrolled more than once: after the first participant, the repeats must not steer the
-- assignment. They stay in the data (the experimenter decides on exclusion) but count for
-- balance in neither count, as the screened out do not.
ALTER TABLE participants ADD COLUMN balance_counted INTEGER NOT NULL DEFAULT 1 CHECK (balance_counted IN (0, 1));
UPDATE participants SET balance_counted = 0
WHERE id IN (
    SELECT participant_id FROM (
        SELECT participant_id, ROW_NUMBER() OVER (PARTITION BY lower(trim(prolific_pid)) ORDER BY participant_id) AS k
        FROM platform_ids WHERE prolific_pid IS NOT NULL
    ) WHERE k > 1
);

-- The active count reads the index alone, so the flag joins it.
DROP INDEX participants_active;
CREATE INDEX participants_active ON participants(study_version, phase, completed_at, condition, last_seen_at, stage, balance_counted);

-- The kept counts again, without the repeated.
DELETE FROM assigned_counts;
INSERT INTO assigned_counts (study_version, phase, condition, n)
SELECT COALESCE(study_version, ''), phase, condition, COUNT(*) FROM participants
WHERE stage <> 'screened_out' AND balance_counted = 1 GROUP BY 1, 2, 3;
DELETE FROM balance_completed;
INSERT INTO balance_completed (study_version, phase, condition, n)
SELECT COALESCE(study_version, ''), phase, condition, COUNT(*) FROM participants
WHERE completed_at IS NOT NULL AND balance_counted = 1 GROUP BY 1, 2, 3;

-- The triggers of migration 0011 with the flag: it is set here only, so no update changes it.
DROP TRIGGER assigned_counts_on_insert;
DROP TRIGGER assigned_counts_on_update;
DROP TRIGGER assigned_counts_on_delete;
DROP TRIGGER balance_completed_on_insert;
DROP TRIGGER balance_completed_on_update;
DROP TRIGGER balance_completed_on_delete;

CREATE TRIGGER assigned_counts_on_insert AFTER INSERT ON participants
WHEN NEW.stage <> 'screened_out' AND NEW.balance_counted = 1
BEGIN
    INSERT INTO assigned_counts (study_version, phase, condition, n)
    VALUES (COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1)
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;
CREATE TRIGGER assigned_counts_on_update AFTER UPDATE OF study_version, phase, condition, stage ON participants
WHEN NEW.balance_counted = 1 AND (OLD.study_version IS NOT NEW.study_version OR OLD.phase <> NEW.phase OR OLD.condition <> NEW.condition
    OR (OLD.stage = 'screened_out') <> (NEW.stage = 'screened_out'))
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
WHEN OLD.stage <> 'screened_out' AND OLD.balance_counted = 1
BEGIN
    UPDATE assigned_counts SET n = n - 1
    WHERE study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM assigned_counts WHERE n = 0;
END;
CREATE TRIGGER balance_completed_on_insert AFTER INSERT ON participants
WHEN NEW.completed_at IS NOT NULL AND NEW.balance_counted = 1
BEGIN
    INSERT INTO balance_completed (study_version, phase, condition, n)
    VALUES (COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1)
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;
CREATE TRIGGER balance_completed_on_update AFTER UPDATE OF study_version, phase, condition, completed_at ON participants
WHEN NEW.balance_counted = 1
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
WHEN OLD.completed_at IS NOT NULL AND OLD.balance_counted = 1
BEGIN
    UPDATE balance_completed SET n = n - 1
    WHERE study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM balance_completed WHERE n = 0;
END;
