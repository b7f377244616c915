"""High-level planner: the paper's teleoperator-aware, CBF-based adaptive NMPC (Sec. II-III)."""
