"""CLI commands, one module each (see heliflight.cli)."""
