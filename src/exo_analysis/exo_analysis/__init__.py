"""exo_analysis: recorded bags to the paper's metrics, tables and figures (``exo-analyze``).

- :mod:`.analysis`  :func:`analyze_bags`, :func:`load_bag`: align streams, split cycles, metrics
- :mod:`.cli`       the ``exo-analyze`` command
"""
