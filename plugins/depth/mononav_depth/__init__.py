"""MonoNav first-party depth plugins (registered through entry points in pyproject.toml)."""
