-- Issue 34: a finished participant who withdraws is deleted with every row of theirs, but the
-- pay they earned is still owed. What paying them needs (the platform id, the approval's facts
-- and the mean performance ratio the bonus is computed from) is copied here in the deletion's
-- transaction, read by the confidential payment exports (prolific_approvals.csv,
-- prolific_bonuses.csv) and removed once the experimenter has paid. No participant code: the
-- line must not lead back to the audit log's line or to anything else of theirs.
CREATE TABLE withdrawn_payments (
    id              INTEGER PRIMARY KEY,
    prolific_pid    TEXT NOT NULL,
    stage           TEXT NOT NULL,
    excluded        INTEGER NOT NULL CHECK (excluded IN (0, 1)),
    exclusion_reason TEXT,
    rule            TEXT,
    rule_value      REAL,
    rule_bound      TEXT,
    completion_code TEXT,
    mean_ratio      REAL,
    withdrawn_at    TEXT NOT NULL CHECK (withdrawn_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z')
) STRICT;
