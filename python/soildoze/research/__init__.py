"""Research and benchmark tooling built on the SoilDoze env package.

Install with ``pip install 'soildoze[research]'`` (pyarrow, scipy, tqdm, matplotlib). The
modules import :mod:`soildoze`; the env package never imports them, so a plain
``import soildoze`` stays lean. Each tool is a command, ``python -m soildoze.research.<name>``:

- :mod:`~soildoze.research.dataset`: soil-property datasets (blade rig and grading
  machine), written atomically, resumable; with :mod:`~soildoze.research.soils` (the soil
  draws and their prior), :mod:`~soildoze.research.episode`,
  :mod:`~soildoze.research.rig_source`, :mod:`~soildoze.research.machine_source` and
  :mod:`~soildoze.research.scene` (scenes as the core resolves them);
- :mod:`~soildoze.research.estimate`: the least-squares soil-property estimator;
- :mod:`~soildoze.research.soilmap`: a per-cell Gaussian soil map from the estimates;
- :mod:`~soildoze.research.fidelity`, :mod:`~soildoze.research.scaling`,
  :mod:`~soildoze.research.bench` and :mod:`~soildoze.research.report`: error against run
  time, cost scaling, throughput and the report that runs them all;
- :mod:`~soildoze.research.demo`: the soil model's tables in the terminal.
"""
