"""robotom: a theory of mind for simulated robots (Kim & Lipson)."""

__version__ = "0.1.0"
