"""The dual-arm scheduler, in layers: ``state`` (what a run holds), ``reservations`` (the space each
arm owes), ``decisions`` (which arm takes which job), ``endings`` (what an ended job leaves),
``jobs`` (running them on the executor) and ``scheduler``, which composes them into the cycle
decide, reserve, start, on_outcome, release."""
