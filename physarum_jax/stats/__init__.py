"""Statistics: geodesic optimum, blob reading, path metrics (host), and JAX-native metrics."""
