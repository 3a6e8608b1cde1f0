-- Issue 29: each simulated participant's own parameters, as `coteach simulate` drew them
-- (simulated participants differ from each other). One row per bot; people have none.
CREATE TABLE bot_parameters (
    participant_id   INTEGER PRIMARY KEY REFERENCES participants(id) ON DELETE CASCADE,
    rationality      REAL NOT NULL CHECK (rationality >= 0),
    complexity_noise REAL NOT NULL CHECK (complexity_noise >= 0),
    memory           INTEGER CHECK (memory >= 1),       -- NULL: every demonstration remembered
    plan_depth       INTEGER CHECK (plan_depth >= 1),   -- NULL: the joint game solved exactly
    sheet_errors     REAL NOT NULL CHECK (sheet_errors BETWEEN 0 AND 1),
    decision_ms      REAL NOT NULL CHECK (decision_ms > 0),
    careless         REAL NOT NULL CHECK (careless BETWEEN 0 AND 1)
) STRICT;
