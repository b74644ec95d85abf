"""Bluelight's domain, grouped by role so that the folders read as the data flow.

No web framework and no Redis here; every other package imports ``core``, never the reverse. Inside ``core`` the
subpackages import one way only (``tests/test_layering.py`` checks it)::

    base (errors, coords, clock, bundled, arrays)
      <- records <- routing <- io <- dispatch <- simulation <- study <- closed_loop <- live

Importing ``core`` itself loads nothing: callers name the subpackage they use (``core.routing``,
``core.study`` ...), so ``bluelight --help`` and the web app pay only for what they touch.
"""
