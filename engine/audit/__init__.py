"""The independent audit of a run's records, its workspace check, and the schedule's quality."""
