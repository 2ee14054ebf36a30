"""What a flight is written as, besides its metrics: one module per format."""
