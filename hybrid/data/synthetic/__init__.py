"""The embedded default dataset: procedurally generated maps and interactive traffic."""
