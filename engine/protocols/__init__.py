"""What back-ends implement: the Executor and Scanner protocols, detectors, plugin loading."""
