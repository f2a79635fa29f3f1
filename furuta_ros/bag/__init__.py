"""MCAP bags laid out as rosbag2 (Jazzy, rosbag2_storage_mcap) writes them; no node logic."""
