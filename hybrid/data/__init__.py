"""Sources (synthetic, Argoverse 1/2) → Scene → cache → agent-centric tensors."""
