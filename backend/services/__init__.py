"""Service functions: the logic behind the API routes and the worker tasks."""
