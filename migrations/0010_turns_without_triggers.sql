-- A turn's insert fired two triggers: one refused a turn that was not its game's next, the
-- other moved the game to the state after it and the participant's last request. Inside the
-- writer's batch transaction, a statement that fires triggers makes SQLite copy every page
-- it touches into a statement journal first, in case it has to undo that statement alone:
-- 4 % of the server's CPU at 500 participants at once (docs/benchmarks.md). The writer now
-- stores a turn as one-row statements without triggers (`store_turn` in src/store/mod.rs):
-- the turn row, then the game's move, guarded by the game's turn counter and done flag, so
-- the database still refuses a turn that is not its game's next.
DROP TRIGGER turn_must_be_next;
DROP TRIGGER turn_advances_game;
