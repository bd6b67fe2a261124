"""All SQL lives here. Every function that reads tenant data takes a :class:`Scope`."""
