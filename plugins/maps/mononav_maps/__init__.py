"""MonoNav first-party maps plugins (registered through entry points in pyproject.toml)."""
