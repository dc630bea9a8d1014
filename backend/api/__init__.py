"""HTTP layer: routers that validate, authorise and delegate to ``backend.services``."""
