"""The online learner: one module per idea of the cycle (docs/architecture.md §6)."""
