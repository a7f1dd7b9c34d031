"""exo command-line interface."""
