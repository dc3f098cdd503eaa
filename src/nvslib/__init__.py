"""nvslib: novel view synthesis for visual place recognition, as a reproducible protocol.

Modules, one per stage: :mod:`nvslib.datasets`, :mod:`nvslib.synthesis`,
:mod:`nvslib.descriptors`, :mod:`nvslib.metrics`, :mod:`nvslib.experiment`,
:mod:`nvslib.tables`; :mod:`nvslib.cli` is the ``nvslib`` command.
"""

__version__ = "0.4.0"
