"""HTTP layer: dependencies, problem details, body-size limit and the routers under /api."""
