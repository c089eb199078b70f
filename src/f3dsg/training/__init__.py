"""Training entry points: ``f3dsg train sem-gat`` and ``f3dsg train met-gnn`` reproduce the shipped weights from a seed."""
