"""passive."""
