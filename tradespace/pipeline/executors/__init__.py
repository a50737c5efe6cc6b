"""Executors: serial (in-process), local (a process pool) and dask (a Dask cluster).

Import :mod:`.base` for the interface and the registry (``make_executor``); an
executor's module is imported only when that executor is made.
"""
