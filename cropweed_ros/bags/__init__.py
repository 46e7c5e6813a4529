"""bags layer."""
