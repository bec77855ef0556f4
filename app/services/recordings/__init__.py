"""Force-platform recordings of a clinic's subjects: the table, storing and reading them, their API bodies."""
