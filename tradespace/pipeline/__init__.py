"""The trade-study pipeline."""
