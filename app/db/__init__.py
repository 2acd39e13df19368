"""Storage: SQLAlchemy 2 models, the engine and the repository functions."""
