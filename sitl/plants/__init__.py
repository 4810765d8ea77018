"""Plant models: pure dynamics f(t, x, u) -> x_dot, one module per paper model."""
