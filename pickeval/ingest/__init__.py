"""Ingest: read robot logs (ROS 1 bags, ROS 2 bags, MCAP) and turn them into the Parquet lake."""
