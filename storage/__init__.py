"""tlog's storage: MCAP recordings (and, with the pass summaries, SQL).

Writers and readers sit behind small interfaces so the recorder receives its
writers and tests can hand it others.
"""
