"""ltdom package."""
