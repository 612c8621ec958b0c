"""``egrap bench``: trials of the closed-loop teardown per device family, in worker processes or on
Ray, summed up as the analogues of the paper's tables (every figure simulated).

- ``spec``: what a bench runs (families, trials, seeds, faults, conditions) and its refusals;
- ``trial``: one job of a trial in a worker (a teardown into a scratch folder, or a detection pass);
- ``run_figures``: a run's figures, read back from its run folder, with the bench's own safety check;
- ``detection``: the detector scored on views of a trial's device and seed;
- ``pool``: the jobs on a process pool or on Ray;
- ``tables``: the tables from the trials' figures, as JSON and Markdown; ``paper``: the paper's.
"""
