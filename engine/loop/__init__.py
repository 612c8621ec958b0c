"""The closed teardown loop: re-scan, reconcile, recover; the journal of a run and its resume."""
