"""Scene files shipped with warpfish (``fukumoto2009.toml``: the paper's fish)."""
