"""Domain services: what the API routes, the dashboard and the jobs call. They raise domain errors
(app.core.errors), never HTTP ones."""
