"""Reproductions of the paper's numerical results and demos, one module per study."""
