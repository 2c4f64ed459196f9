"""Jobs: the SQLite run store and the worker processes that compute runs."""
