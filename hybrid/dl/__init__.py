"""The DL stage: a heterogeneous graph Transformer that predicts K modes of key positions."""
