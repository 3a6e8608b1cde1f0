-- The participants not completed, by condition and then by their last request: the balance
-- count at each enrolment reads every entry of the version and phase that is not completed
-- and keeps those seen within the active window. Ordered by last request first (migration
-- 0007), that read came out of the index unsorted by condition and was sorted at every
-- enrolment; by condition first, it is already grouped (77 -> 45 us per count with 500
-- participants in the study at once).
DROP INDEX participants_active;
CREATE INDEX participants_active ON participants(study_version, phase, completed_at, condition, last_seen_at);
