# Litestream 0.5: the study's database replicated to a folder (a disk of its own, or another
# machine's share mounted here). Start it beside the server, as the same user:
#   litestream replicate -config docs/examples/litestream-file.yml
# COTEACH_DB and LITESTREAM_REPLICA_DIR are read from the environment (Litestream expands
# $VAR in its config). docs/researcher-guide.md, section 3, says how to restore.
# tests/api/backup.rs and tests/bench/litestream.sh run this replica.
dbs:
  - path: ${COTEACH_DB}
    replica:
      type: file
      path: ${LITESTREAM_REPLICA_DIR}
      # A lost machine then costs at most the answers of its last two seconds or so
      # (Litestream reads the WAL once a second, then uploads at this interval).
      sync-interval: 1s
