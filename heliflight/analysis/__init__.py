"""Flight-log analysis: readers for heliflight records, MAVLink .tlog, DataFlash .bin and PX4
ULog into one time-series representation (``series.LogData``), metrics, plots, HTML report and
compare mode. Entry points: ``readers.load_log``, ``metrics.compute_metrics``, ``cli.main``."""
