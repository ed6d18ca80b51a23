"""redopt's built-in resolvers, one module each, registered through the ``redopt.resolvers``
entry-point group (see pyproject.toml)."""
