-- Study versions, phases and the audit log.

-- One row per study version served on this database: the fingerprint of the parsed study
-- and its teaching bundle (src/study/version.rs) and the summary it was computed from, so
-- that a later start can say what changed.
CREATE TABLE study_versions (
    fingerprint     TEXT PRIMARY KEY CHECK (length(fingerprint) = 64),
    registered_at   TEXT NOT NULL CHECK (registered_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    summary         TEXT NOT NULL CHECK (json_valid(summary))
) STRICT;

-- The version each participant ran. NULL only for participants enrolled before versions were
-- recorded: the first start of this code adopts them into the version it serves.
ALTER TABLE participants ADD COLUMN study_version TEXT REFERENCES study_versions(fingerprint);
-- pilot or live (the study's phase when they enrolled), or simulated (a bot).
ALTER TABLE participants ADD COLUMN phase TEXT NOT NULL DEFAULT 'live' CHECK (phase IN ('pilot', 'live', 'simulated'));
UPDATE participants SET phase = 'simulated' WHERE simulated = 1;
CREATE INDEX participants_version_phase ON participants(study_version, phase, condition);

-- The experimenter's switches between pilot and live; the last row is the current phase
-- (live when there is none, as before phases existed).
CREATE TABLE phase_switches (
    id              INTEGER PRIMARY KEY,
    phase           TEXT NOT NULL CHECK (phase IN ('pilot', 'live')),
    switched_at     TEXT NOT NULL CHECK (switched_at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z')
) STRICT;

-- Who excluded, included or deleted whom, and each phase switch. Never references
-- participants (a deletion's line outlives the participant) and never holds their data:
-- the random participant code, the reason the experimenter gave, the phase.
CREATE TABLE audit_log (
    id              INTEGER PRIMARY KEY,
    at              TEXT NOT NULL CHECK (at GLOB '[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]T[0-9][0-9]:[0-9][0-9]:[0-9][0-9].[0-9][0-9][0-9]Z'),
    action          TEXT NOT NULL CHECK (action IN ('exclude', 'include', 'delete', 'phase')),
    participant     TEXT,
    phase           TEXT CHECK (phase IN ('pilot', 'live', 'simulated')),
    reason          TEXT,
    CHECK ((action = 'phase') = (participant IS NULL))
) STRICT;
