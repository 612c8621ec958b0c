"""Perception: detectors (learned, ONNX, oracle), data sets and training, 3D lifting, tracking,
scans written as scene files, fine alignment on the micro-camera. See docs/perception.md."""
