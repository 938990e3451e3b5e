"""Collection defaults the CLI shows in its help before anything heavy is imported."""

DEFAULT_ITERATIONS = 43  # the paper: 6616 iterations over 153 garments
