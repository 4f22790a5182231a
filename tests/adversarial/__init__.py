"""The threats pickeval withstands, one module each; every test builds its own hostile input.

- test_lake_partition_values: partition values from logs that would leave their folder; namespaced
  ids; `=`, `%`, newline, NUL, 300 characters.
- test_lake_replacement: the same scene from two sources (two recorders, a truncated copy, a split
  file and later its bag); a replacement interrupted before or after the manifest; a good source
  replaced by a damaged copy; a full disk during ingest (features: tests/features/test_pipeline).
- test_lake_sql: SQL that writes (`COPY ... TO`, `PARTITION_BY ... OVERWRITE`), reads outside the
  lake, `ATTACH`es or `INSTALL`s; views showing part files that no manifest committed.
- test_lake_damage: two writers at once; features rows written twice; a damaged Parquet part file
  (named, listed, set aside, re-ingested); a lake path that is a file or missing; a lake of another
  or a non-numeric format version.
- test_logs_huge_lengths: MCAP and ROS 1 records declaring huge lengths (64 GB .. 2^64).
- test_logs_zstd_bomb: zstd and lz4 bombs in MCAP chunks (a 32 kB frame declaring 1 GiB, in a child
  whose peak RSS is bounded); chunks of zeros where records belong.
- test_logs_ros1_bomb: lz4 and bz2 bombs in ROS 1 chunks, read by rosbags or by the scanner, declared
  honestly or not.
- test_logs_split_bomb: a file-compressed split (`.mcap.zstd`) inflating past its bound or into the
  disk's last free space.
- test_logs_corrupt_chunk: one corrupt chunk among many.
- test_logs_bad_metadata: `metadata.yaml` of wrong types, not text, not a mapping.
- test_logs_yaml_bomb: a 513-byte YAML alias bomb (billion laughs) and 5,000-deep nesting in
  `metadata.yaml`.
- test_logs_not_regular_files: FIFOs, devices, broken links and symlink loops named like logs.
- test_engine_orphans: `kill -9` of the main process while pool workers run.
- test_engine_markup: paths holding rich markup (`[/]`, `[red]`).
- test_stale_predictions: a source re-ingested with other content under the same pick ids (stored
  predictions and features of the old content).
- test_stale_ingest_summary: a damaged copy held back, now and on every later run, in the summary.
- test_stale_diagnosis: a deep checkpoint whose weights give NaN scores; a split with an empty test
  role.
- test_stale_pretraining: `<out>.pretrain` and an ablation's `pretrain-*` pretrained on another split
  whose train role holds this split's test scenes.
- test_config_values, test_config_overrides: config and topic-map values of the wrong type or range.
- test_text_names: model, variant and plan names that are markup (`$\\undefinedcmd$` mathtext,
  `<script>`, `|`, backticks, newlines) in figures, HTML, Markdown (reports, ablations, `sql --format
  markdown`), progress, reeval and command lines.
- test_ckpt_files: `"files": {}` or a weight file left out of it (another `model.json` scored under
  the original id); weight and metadata files that are symbolic links out of the folder.
- test_ckpt_metadata: `pickeval-model.json` nested 100,000 deep, with NaN or Infinity, metrics,
  sources, versions or hashes of the wrong type.
- test_ckpt_xgb_json: an XGBoost `model.json` (hashes recomputed) with cyclic or out-of-range
  children, a bad split index, short arrays, categories past the end, another feature count.
- test_ckpt_child: a checkpoint whose loader kills its process (SIGSEGV, SIGKILL, an exit code, a
  SIGTERM from outside) with one worker or two.
- test_ckpt_one_pass: one reeval pass over every hostile checkpoint kind above and three good ones.
- tests/models/deep/test_hostile_checkpoint: a damaged or lying safetensors header, a config that
  sets the memory (dim 1024, depth 32) or passes the bounds, missing standardisation, `workers = 64`.
- test_text_one_line_errors: `--config` / `--plan` TOML nested 100,000 deep, `--replicates 1`,
  `sql --out x.csv` / `--format csv` of a column CSV or Parquet cannot hold.
"""
