-- Who a returning platform id is (issue 31): knowing someone's PROLIFIC_PID was enough to
-- continue as them in a fresh browser. A return now needs the platform session it enrolled
-- with (or the participant's own token), so that session is kept as a SHA-256 hash: the
-- confidential table and its export never hold what proves a return. The raw session ids of
-- earlier participants are hashed, and removed, by the store when it opens the database
-- (SQLite has no SHA-256 of its own).
ALTER TABLE platform_ids ADD COLUMN session_hash TEXT CHECK (session_hash IS NULL OR (length(session_hash) = 64 AND session_hash NOT GLOB '*[^0-9a-f]*'));

-- Platform ids are stored trimmed and case-folded (`abc` and `ABC` are one person). Of the
-- earlier ids that differ only in case or surrounding space, the first participant's takes
-- the folded form; a later one keeps its own (the unique index allows one holder of each).
UPDATE platform_ids SET prolific_pid = lower(trim(prolific_pid))
WHERE prolific_pid IS NOT NULL
  AND prolific_pid <> lower(trim(prolific_pid))
  AND NOT EXISTS (SELECT 1 FROM platform_ids o WHERE o.prolific_pid = lower(trim(platform_ids.prolific_pid)))
  AND participant_id = (SELECT MIN(d.participant_id) FROM platform_ids d WHERE lower(trim(d.prolific_pid)) = lower(trim(platform_ids.prolific_pid)));
