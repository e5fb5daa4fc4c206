"""hybrid: a reproducibility study of hierarchical hybrid DL+RL multi-agent trajectory prediction."""

__version__ = "0.1.0"
