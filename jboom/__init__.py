"""jboom: optimal luffing motion of a crane boom on an elastic base."""

import importlib.metadata

__version__ = importlib.metadata.version("jboom")
