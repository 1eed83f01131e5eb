"""Analysis of run files: metrics, figures."""
