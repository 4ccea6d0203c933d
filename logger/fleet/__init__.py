"""A fleet of tractors through one Zenoh router into one office (issue 17).

- :mod:`logger.fleet.config`: Zenoh configurations of the fleet's sessions
  (the office router, a tractor, the office's clients), the users file and the
  access-control rules.
- :mod:`logger.fleet.router`: the office's Zenoh router in a tlog process.
- :mod:`logger.fleet.office`: the office node: every tractor's live stream
  into per-tractor MCAP files, and the sync server that puts passes and cells
  into PostgreSQL and takes recording files in checksummed chunks.
- :mod:`logger.fleet.sync`: the tractor's side of store and forward
  (``tlog sync``): passes upserted, files sent in resumable chunks.
- :mod:`logger.fleet.agent`: what a tractor's recorder runs beside itself:
  file announcements, the liveliness token, its status and the sync timer.
- :mod:`logger.fleet.status`: ``tlog fleet status``.

Key space (``X`` a tractor id): the tractor publishes under ``tlog/X/**``;
the office may put only ``tlog/X/control/**``; the fleet's own traffic sits
under ``tlog/X/_fleet/**`` (announcements, liveliness, status) and
``tlog/X/_sync/**`` (queries from tractor X to the office's sync server).
"""
