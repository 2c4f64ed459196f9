"""Service layer: the logic behind the routes, raising `ServiceError`s that become problem details."""
