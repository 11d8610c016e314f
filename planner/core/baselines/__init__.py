"""Centralised baselines on the same problem: PSO, the mayfly algorithm, the reference."""
