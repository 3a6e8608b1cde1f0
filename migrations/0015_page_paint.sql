-- Issue 30: when the teaching page was first painted in the participant's browser (the page
-- reports it after its first frame): the teaching stage's time starts there, not when the
-- page was sent, which on a slow line is seconds earlier. NULL when no page reported it.
ALTER TABLE stage_pages ADD COLUMN painted_at TEXT;
