"""The clothlayer service: HTTP API, database, services. See docs/api.md."""
