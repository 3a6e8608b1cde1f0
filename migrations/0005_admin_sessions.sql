-- Experimenter sessions: the login cookie holds a random id; only its SHA-256 hash is
-- stored, with a sliding expiry (unix seconds). Logout deletes the row.
CREATE TABLE admin_sessions (
    id_hash    TEXT    NOT NULL PRIMARY KEY CHECK (length(id_hash) = 64),
    created_at TEXT    NOT NULL,
    expires_at INTEGER NOT NULL
) STRICT;

CREATE INDEX admin_sessions_expiry ON admin_sessions (expires_at);
