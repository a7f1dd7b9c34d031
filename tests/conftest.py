"""Repository-wide pytest configuration (intentionally empty for now)."""
