-- Balanced assignment counts, per condition, the participants of a study version and phase
-- who completed or were seen lately, at every enrolment, inside the writer's transaction.
-- With the two times in the index the count reads the index alone, not every participant's
-- row (3x faster at 3,000 participants). It serves every query the two indexes it replaces
-- served: the version/phase/condition counts, and (condition, completed_at, last_seen_at),
-- which only the balance count of migration 0001 used. One index holding last_seen_at, as
-- before: every turn moves last_seen_at (a trigger), and each such index costs the turn an
-- index update.
CREATE INDEX participants_balance ON participants(study_version, phase, condition, completed_at, last_seen_at);
DROP INDEX participants_version_phase;
DROP INDEX participants_condition;
