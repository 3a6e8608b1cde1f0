-- The participants assigned to each condition of a (version, phase): each enrolment's row of
-- the Latin square is this count modulo the square's size. Counted from the
-- version/phase/condition index, it read one entry per participant of the condition at
-- every enrolment, so each enrolment cost more than the one before (42-75 us at 1,070 per
-- condition). Now triggers keep it, as migration 0007 keeps the completed ones.

CREATE TABLE assigned_counts (
    study_version   TEXT NOT NULL,  -- '' for participants recorded before versions existed
    phase           TEXT NOT NULL,
    condition       TEXT NOT NULL,
    n               INTEGER NOT NULL CHECK (n >= 0),
    PRIMARY KEY (study_version, phase, condition)
) STRICT, WITHOUT ROWID;

INSERT INTO assigned_counts (study_version, phase, condition, n)
SELECT COALESCE(study_version, ''), phase, condition, COUNT(*) FROM participants GROUP BY 1, 2, 3;

CREATE TRIGGER assigned_counts_on_insert AFTER INSERT ON participants
BEGIN
    INSERT INTO assigned_counts (study_version, phase, condition, n)
    VALUES (COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1)
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;

-- A count that falls to 0 goes: a deleted participant leaves no row behind.
CREATE TRIGGER assigned_counts_on_delete AFTER DELETE ON participants
BEGIN
    UPDATE assigned_counts SET n = n - 1
    WHERE study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM assigned_counts WHERE n = 0;
END;

-- A turn or a stage move sets none of these columns, so it does not run this trigger.
CREATE TRIGGER assigned_counts_on_update AFTER UPDATE OF study_version, phase, condition ON participants
BEGIN
    UPDATE assigned_counts SET n = n - 1
    WHERE study_version = COALESCE(OLD.study_version, '') AND phase = OLD.phase AND condition = OLD.condition;
    DELETE FROM assigned_counts WHERE n = 0;
    INSERT INTO assigned_counts (study_version, phase, condition, n)
    VALUES (COALESCE(NEW.study_version, ''), NEW.phase, NEW.condition, 1)
    ON CONFLICT (study_version, phase, condition) DO UPDATE SET n = n + 1;
END;
