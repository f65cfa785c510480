"""rpfd: robot person-following daemon.

Data flows one way: source -> perception -> tracking -> identification ->
control -> driver.  Each stage is a small package with dataclass inputs and
outputs defined in :mod:`rpfd.types`; no stage imports a later one.
"""

__version__ = "0.1.0"
