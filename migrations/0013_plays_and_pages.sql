-- Issue 30: a play of a demonstration as the server recorded it, and when each stage's page
-- was first shown.

-- The player's end event says whether the play reached the demonstration's last step
-- (`reached_end`, NULL while no end event arrived). The player plays one demonstration at a
-- time: a play still open when another starts is replaced (`replaced_at`, the server's time of
-- that start) and can no longer end.
ALTER TABLE demonstration_plays ADD COLUMN reached_end INTEGER CHECK (reached_end IS NULL OR reached_end IN (0, 1));
ALTER TABLE demonstration_plays ADD COLUMN replaced_at TEXT;
-- Before this migration only a play that reached the last step could be complete.
UPDATE demonstration_plays SET reached_end = complete WHERE ended_at IS NOT NULL;

-- The first time the page of a stage was sent to the participant's browser: the stage's time
-- on the page starts there, not when the step before it was answered (a game's last answer
-- moves the participant on while its animation and game-over screen are still shown).
CREATE TABLE stage_pages (
    participant_id  INTEGER NOT NULL REFERENCES participants(id) ON DELETE CASCADE,
    stage           TEXT NOT NULL,
    round           INTEGER NOT NULL,
    shown_at        TEXT NOT NULL,
    PRIMARY KEY (participant_id, stage, round)
) STRICT;
