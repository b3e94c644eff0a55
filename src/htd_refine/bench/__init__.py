"""Benchmark building blocks: retargeted mocap GT, virtual cameras, simulated HMR errors and cues, baseline filters."""
