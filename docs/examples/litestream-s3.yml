# Litestream 0.5: the study's database replicated to an S3 bucket (AWS, or any
# S3-compatible store: set endpoint). Start it beside the server, as the same user:
#   litestream replicate -config docs/examples/litestream-s3.yml
# COTEACH_DB, LITESTREAM_BUCKET and LITESTREAM_REGION are read from the environment
# (Litestream expands $VAR in its config), and so are the keys, which never go into this
# file: LITESTREAM_ACCESS_KEY_ID and LITESTREAM_SECRET_ACCESS_KEY (or AWS_ACCESS_KEY_ID and
# AWS_SECRET_ACCESS_KEY). docs/researcher-guide.md, section 3, says how to restore.
dbs:
  - path: ${COTEACH_DB}
    replica:
      type: s3
      bucket: ${LITESTREAM_BUCKET}
      # A folder of its own for each study and each machine that serves it, so that two
      # servers never write into one replica.
      path: coteach/my-study
      region: ${LITESTREAM_REGION}
      # For an S3-compatible store other than AWS (MinIO, Backblaze B2, Cloudflare R2...):
      # endpoint: https://s3.example.org
      # force-path-style: true
      # Each sync is one upload: 10 s keeps the requests (and their cost) low over a study
      # of weeks, and a lost machine then costs at most the answers of its last seconds.
      sync-interval: 10s
