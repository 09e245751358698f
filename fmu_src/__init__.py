"""The FMUs' sources, one folder per kind: its C model file(s) and its variable table
(``<kind>/variables.py``); the shared C in ``fmi/``, ``robot/``, ``solver/``. Importable as
``robotfmu._fmu_src`` (a symlink in the source tree, a copy in a wheel); only the .c/.h files
go into an FMU's sources/. The kinds themselves: :mod:`robotfmu.builder.kinds`."""
