"""Functions that return components, one module per page; no callbacks here."""
