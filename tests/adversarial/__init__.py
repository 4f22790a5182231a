"""The threats pickeval withstands, one module each; every test builds its own hostile input.

| threat | module |
|---|---|
| partition values from logs that leave their folder, namespaced ids, `=`, `%`, newline, NUL, 300 characters | test_lake_partition_values |
| the same scene from two sources (two recorders, a truncated copy, a split file then its bag) | test_lake_replacement |
| a replacement interrupted before or after the manifest; a good source replaced by a damaged copy | test_lake_replacement |
| a full disk during ingest or features | test_lake_replacement, tests/features/test_pipeline |
| SQL that writes (`COPY ... TO`, `PARTITION_BY ... OVERWRITE`), reads outside the lake, `ATTACH`, `INSTALL` | test_lake_sql |
| SQL views showing part files that no manifest committed | test_lake_sql |
| two writers at once; features rows written twice | test_lake_damage |
| a damaged Parquet part file (named, listed, set aside, re-ingested) | test_lake_damage |
| a lake path that is a file or missing; a lake of another or a non-numeric format version | test_lake_damage |
| MCAP and ROS 1 records declaring huge lengths (64 GB .. 2^64) | test_logs_huge_lengths |
| zstd and lz4 bombs | test_logs_zstd_bomb |
| one corrupt chunk among many | test_logs_corrupt_chunk |
| `metadata.yaml` of wrong types, not text, not a mapping | test_logs_bad_metadata |
| FIFOs, devices, broken links and symlink loops named like logs | test_logs_not_regular_files |
| `kill -9` of the main process with pool workers | test_engine_orphans |
| paths holding rich markup (`[/]`, `[red]`) | test_engine_markup |
| config and topic-map values of the wrong type or range | test_config_values, test_config_overrides |
"""
