"""MonoNav first-party vehicles plugins (registered through entry points in pyproject.toml)."""
