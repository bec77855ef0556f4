"""The service's data: database tables (tables, service, recordings) and API bodies (schemas)."""
