-- What a participant was shown and when: the demonstrations served and each play of them,
-- every stage entered, and the order the questionnaire's items were shown in.

-- When each demonstration of a round was first sent to the participant (page or API).
CREATE TABLE demonstration_serves (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    round           INTEGER NOT NULL,
    demonstration   INTEGER NOT NULL,
    steps           INTEGER NOT NULL CHECK (steps >= 0),
    served_at       TEXT NOT NULL,
    PRIMARY KEY (participant_id, round, demonstration)
) STRICT;

-- Each play of a demonstration: started by the participant, ended when it reached its last
-- step (`ended_at` stays NULL for a play that was left), `watched_ms` the time it ran
-- (pauses not counted), `speed` the playback speed at its end.
CREATE TABLE demonstration_plays (
    id              INTEGER PRIMARY KEY,
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    round           INTEGER NOT NULL,
    demonstration   INTEGER NOT NULL,
    started_at      TEXT NOT NULL,
    ended_at        TEXT,
    watched_ms      INTEGER CHECK (watched_ms IS NULL OR watched_ms >= 0),
    speed           REAL CHECK (speed IS NULL OR speed > 0),
    complete        INTEGER NOT NULL DEFAULT 0 CHECK (complete IN (0, 1))
) STRICT;
CREATE INDEX demonstration_plays_of ON demonstration_plays(participant_id, round, demonstration);

-- Every stage a participant entered, with the time: the time on each stage is the gap to
-- the next row. Round is 0 outside the rounds' stages.
CREATE TABLE stage_events (
    id              INTEGER PRIMARY KEY,
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    stage           TEXT NOT NULL,
    round           INTEGER NOT NULL,
    entered_at      TEXT NOT NULL
) STRICT;
CREATE INDEX stage_events_of ON stage_events(participant_id, id);

-- The order the questionnaire's items were shown to a participant (position 0 first),
-- fixed the first time the questionnaire was served.
CREATE TABLE survey_item_orders (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    position        INTEGER NOT NULL CHECK (position >= 0),
    item_id         TEXT NOT NULL,
    PRIMARY KEY (participant_id, position),
    UNIQUE (participant_id, item_id)
) STRICT;
