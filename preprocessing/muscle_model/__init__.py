"""muscle_model."""
